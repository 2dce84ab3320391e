"""Compiled kernels of the HMM engine (numba, cached on disk where it can be: see
:mod:`greenloc.hmm.kernel_cache`).

The inference kernels take a batch of RSS sequences ``x`` (B, T, M) with the
emission parameters and evidence, and run the sequences in parallel (one parallel
region per call); each sequence computes its emission log-likelihoods in the thread
that runs it, so no (B, T, N) temporary is needed.

Forward-backward has three exact schemes, chosen per call from ``transmat``:

* **Scaled** (every transition probability >= ``DENSE_MIN``): probability space,
  each forward and backward vector rescaled to sum 1, with a log-space redo of a
  step whose scaled mass underflows (``_TINY``). Entries that underflow to zero are
  then harmless: every state reaches every other with probability >= ``DENSE_MIN``,
  so the kept entries carry the next step with relative mass >= DENSE_MIN / N while
  a lost one carried < e^-700 / DENSE_MIN, far below rounding.
* **Guarded scaled** (some transition is zero, none positive below ``_SMALLEST_MOVE``),
  tried first: probability space too, the backward pass in the forward's scales,
  with a bound on what underflow can have lost (:func:`_fb_guarded_one`): each
  forward value below ``_LOST`` of a state the model allows counts as lost, and what
  is lost can gain at most 1 / c_t on the kept mass at each later step t, so the pass
  gives up when the lost share could exceed 1e-18 of the sequence's probability, or
  when any step's mass is below ``_TINY`` (an impossible sequence included).
* **Log** (what the guarded pass gives up on, and tiny positive transitions): the
  forward and backward vectors are kept as logarithms (shifted to a maximum of 0), so
  that a state whose mass is e^-5000 relative to the best one is still represented,
  which matters when a later hard label can only be reached through it (with sparse
  transitions the plain scaled scheme would drop such a route and report possible
  evidence as impossible). The matrix-vector product is still done in probability
  space on ``exp(log alpha)``; an entry whose sum falls below ``_THR`` (where terms
  lost to underflow could matter) is recomputed by a log-sum-exp over its column (row
  for the backward pass).

Viterbi runs in log space. A sequence whose evidence is impossible under the model
(no state path has positive probability) is reported through ``status`` (why) and
``fail_step`` (the first step at which no path survives).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import get_num_threads, prange

from greenloc.hmm.kernel_cache import kernel

_LOG_2PI = math.log(2.0 * math.pi)
# Scaled scheme: below this a scaled sum is treated as underflowed and redone in logs.
_TINY = 1e-280
# Log scheme: a probability-space sum below this is recomputed by log-sum-exp. Terms
# lost to underflow are < e^-708 each, so above e^-600 they are below rounding.
_THR = math.exp(-600.0)
# Smallest transition probability for which the scaled scheme is exact.
DENSE_MIN = 1e-30

STATUS_OK = 0
STATUS_NO_STATE = 1  # the evidence rules out every state at fail_step
STATUS_UNREACHABLE = 2  # no path reaches the states allowed at fail_step


@kernel()
def _emission_tables(means, stds, hearprob):  # pragma: no cover - compiled
    """(M, N) tables of means, 1/std and log-normaliser, so that the loop over states is
    contiguous; an unmodelled (NaN) mean gets zeros and so contributes exactly 0.

    With hearing probabilities (``hearprob`` (N, M); zero-size for none, the
    ``missing="ignore"`` model) the normaliser of a heard reading also holds
    ``log p``, and ``miss`` (M, N) holds ``log(1 - p)``, the term of a missing
    reading; without them ``miss`` is zero-size and a missing reading adds nothing.
    """
    n_states, n_aps = means.shape
    mu = np.zeros((n_aps, n_states))
    inv = np.zeros((n_aps, n_states))
    norm = np.zeros((n_aps, n_states))
    hearing = hearprob.shape[0] > 0
    miss = np.zeros((n_aps if hearing else 0, n_states))
    for k in range(n_aps):
        for j in range(n_states):
            m = means[j, k]
            if not math.isnan(m):
                mu[k, j] = m
                inv[k, j] = 1.0 / stds[j, k]
                norm[k, j] = -math.log(stds[j, k]) - 0.5 * _LOG_2PI
                if hearing:
                    p = hearprob[j, k]
                    norm[k, j] += math.log(p)
                    miss[k, j] = math.log1p(-p)
    return mu, inv, norm, miss


@kernel(inline="always")
def _emission_row(x_t, mu, inv, norm, miss, alive, evidence, has_evidence, b, t,
                  row):  # pragma: no cover - compiled
    """row = log-likelihood of the readings x_t plus evidence[b, t]; a NaN reading adds
    ``miss[k]`` (log of the AP's miss probability) with hearing when the AP heard at
    least once in the sequence (``alive[k]``), nothing otherwise.

    (The tables are indexed, not sliced into a row per AP: those slices cost more than
    the arithmetic, 2.5x the whole row's time.)"""
    n_aps, n_states = mu.shape
    hearing = miss.shape[0] > 0
    for j in range(n_states):
        row[j] = 0.0
    for k in range(n_aps):
        xv = x_t[k]
        if math.isnan(xv):
            if hearing and alive[k]:
                for j in range(n_states):
                    row[j] += miss[k, j]
            continue
        for j in range(n_states):
            z = (xv - mu[k, j]) * inv[k, j]
            row[j] += norm[k, j] - 0.5 * z * z
    if has_evidence:
        for j in range(n_states):
            row[j] += evidence[b, t, j]


@kernel()
def _alive(x_b, out):  # pragma: no cover - compiled
    """out[k] = whether AP k heard at least once in the sequence x_b (T, M)."""
    n_steps, n_aps = x_b.shape
    for k in range(n_aps):
        out[k] = False
        for t in range(n_steps):
            if not math.isnan(x_b[t, k]):
                out[k] = True
                break


@kernel()
def _sequence_alive(x_b, miss):  # pragma: no cover - compiled
    """The APs that heard in the sequence (only read with hearing; empty without)."""
    if miss.shape[0] == 0:
        return np.zeros(0, dtype=np.bool_)
    alive = np.zeros(x_b.shape[1], dtype=np.bool_)
    _alive(x_b, alive)
    return alive


@kernel(parallel=True)
def emission_loglik(x, means, stds, hearprob, evidence, out):  # pragma: no cover - compiled
    """Per-step per-state log-likelihood of RSS ``x`` (B, T, M) into ``out`` (B, T, N).

    NaN readings and NaN means are left out of the sum. ``evidence`` (B, T, N) is
    added (pass a zero-size array for none).
    """
    n_batch, n_steps, _ = x.shape
    mu, inv, norm, miss = _emission_tables(means, stds, hearprob)
    has_evidence = evidence.shape[0] > 0
    alive = np.zeros((n_batch, x.shape[2]), dtype=np.bool_)
    if miss.shape[0] > 0:
        for b in range(n_batch):
            _alive(x[b], alive[b])
    for bt in prange(n_batch * n_steps):
        b = bt // n_steps
        t = bt - b * n_steps
        _emission_row(x[b, t], mu, inv, norm, miss, alive[b], evidence, has_evidence, b, t,
                      out[b, t])


# --------------------------------------------------------------------------- helpers
@kernel()
def _logsumexp(v):  # pragma: no cover - compiled
    m = -np.inf
    for i in range(v.shape[0]):
        if v[i] > m:
            m = v[i]
    if m == -np.inf:
        return -np.inf
    s = 0.0
    for i in range(v.shape[0]):
        s += math.exp(v[i] - m)
    return m + math.log(s)


@kernel()
def _logsumexp_sum(a, b):  # pragma: no cover - compiled
    """log(sum_i exp(a[i] + b[i])), skipping -inf terms."""
    m = -np.inf
    for i in range(a.shape[0]):
        v = a[i] + b[i]
        if v > m:
            m = v
    if m == -np.inf:
        return -np.inf
    s = 0.0
    for i in range(a.shape[0]):
        v = a[i] + b[i]
        if v > -np.inf:
            s += math.exp(v - m)
    return m + math.log(s)


@kernel(inline="always")
def _shifted_exp(logv, out):  # pragma: no cover - compiled
    """out = exp(logv - m) with m = max(logv) (in place allowed); returns m (-inf, out
    unset, when every entry is -inf)."""
    m = -np.inf
    for j in range(logv.shape[0]):
        if logv[j] > m:
            m = logv[j]
    if m == -np.inf:
        return m
    for j in range(logv.shape[0]):
        out[j] = math.exp(logv[j] - m)
    return m


@kernel()
def _normalise_from_logs(logv, out):  # pragma: no cover - compiled
    """out = exp(logv) / sum(exp(logv)) (in place allowed); False when all are -inf."""
    if _shifted_exp(logv, out) == -np.inf:
        return False
    s = 0.0
    for i in range(logv.shape[0]):
        s += out[i]
    for i in range(logv.shape[0]):
        out[i] /= s  # a division, so that a single surviving state gets exactly 1
    return True


@kernel(inline="always")
def _safe_log(v):  # pragma: no cover - compiled
    return math.log(v) if v > 0.0 else -np.inf


@kernel(inline="always")
def _all_minus_inf(v):  # pragma: no cover - compiled
    for i in range(v.shape[0]):
        if v[i] > -np.inf:
            return False
    return True


@kernel(inline="always")
def _combine(rows, weights, out):  # pragma: no cover - compiled
    """out = sum_k weights[k] rows[k], summed over k in order (the inner loop contiguous):
    ``prev @ transmat`` from ``transmat``, ``transmat @ v`` from its transpose.

    A zero weight is skipped: its term is +0 (the rows are finite and non-negative),
    so the sum is bit for bit the same, and a pinned step (one non-zero weight) costs
    one row instead of N. The inner loop still vectorises."""
    n_states = out.shape[0]
    for i in range(n_states):
        out[i] = 0.0
    for k in range(n_states):
        w = weights[k]
        if w == 0.0:
            continue
        row = rows[k]
        for i in range(n_states):
            out[i] += row[i] * w


@kernel(inline="always")
def _multiply(a, b, out):  # pragma: no cover - compiled
    """out = a * b elementwise; returns its sum, summed in order."""
    total = 0.0
    for i in range(out.shape[0]):
        v = a[i] * b[i]
        out[i] = v
        total += v
    return total


@kernel(inline="always")
def _backward_product(sb_next, beta, transmat_t, work, out):  # pragma: no cover - compiled
    """out = transmat @ (sb_next * beta)."""
    for j in range(work.shape[0]):
        work[j] = sb_next[j] * beta[j]
    _combine(transmat_t, work, out)


# ------------------------------------------------------------------- scaled scheme
@kernel(inline="always")
def _scaled_forward_step(logb_t, prev, first, startprob, transmat, alpha_t, sb_t, work,
                         work2):  # pragma: no cover - compiled
    """alpha_t (sum 1) from alpha_{t-1}; sb_t = exp(logb_t - max). Returns (log scale, status)."""
    n_states = logb_t.shape[0]
    m = _shifted_exp(logb_t, sb_t)
    if m == -np.inf:
        return -np.inf, STATUS_NO_STATE
    if first:
        for j in range(n_states):
            work[j] = startprob[j]
    else:
        _combine(transmat, prev, work)
    c = _multiply(work, sb_t, alpha_t)
    if c > _TINY:
        inv = 1.0 / c
        for j in range(n_states):
            alpha_t[j] *= inv
        return math.log(c) + m, STATUS_OK
    for j in range(n_states):
        work2[j] = _safe_log(work[j]) + logb_t[j] - m
    lse = _logsumexp(work2)
    if lse == -np.inf:
        return -np.inf, STATUS_UNREACHABLE
    _normalise_from_logs(work2, alpha_t)
    return lse + m, STATUS_OK


@kernel(inline="always")
def _scaled_posterior_row(row, beta, work2):  # pragma: no cover - compiled
    """row (alpha_t) <- alpha_t * beta_t normalised; False when the product is all zero."""
    n_states = row.shape[0]
    s = _multiply(row, beta, work2)
    if s > _TINY:
        for j in range(n_states):
            row[j] = work2[j] / s  # a division: a single surviving state gets exactly 1
        return True
    for j in range(n_states):
        work2[j] = _safe_log(row[j]) + _safe_log(beta[j])
    return _normalise_from_logs(work2, row)


@kernel()
def _fb_scaled_one(logb, startprob, transmat, transmat_t, log_transmat, post, sb, work,
                   work2, beta, beta_new):  # pragma: no cover - compiled
    """Scaled forward-backward on one sequence; returns (log-likelihood, status, step).

    ``post`` holds alpha during the forward pass and is turned into the posteriors
    by the backward pass.
    """
    n_steps, n_states = logb.shape
    loglik = 0.0
    for t in range(n_steps):
        prev = post[t - 1] if t > 0 else post[0]
        inc, st = _scaled_forward_step(logb[t], prev, t == 0, startprob, transmat, post[t],
                                       sb[t], work, work2)
        if st != STATUS_OK:
            return -np.inf, st, t
        loglik += inc
    for j in range(n_states):
        beta[j] = 1.0
    if not _scaled_posterior_row(post[n_steps - 1], beta, work2):
        return -np.inf, STATUS_UNREACHABLE, n_steps - 1
    for t in range(n_steps - 2, -1, -1):
        _backward_product(sb[t + 1], beta, transmat_t, work, beta_new)
        s = 0.0
        for i in range(n_states):
            s += beta_new[i]
        if s > _TINY:
            inv = 1.0 / s
            for i in range(n_states):
                beta_new[i] *= inv
        else:
            lb_next = logb[t + 1]
            m = -np.inf
            for j in range(n_states):
                if lb_next[j] > m:
                    m = lb_next[j]
            for j in range(n_states):
                work[j] = _safe_log(beta[j]) + lb_next[j] - m
            for i in range(n_states):
                beta_new[i] = _logsumexp_sum(log_transmat[i], work)
            if not _normalise_from_logs(beta_new, beta_new):
                return -np.inf, STATUS_UNREACHABLE, t
        if not _scaled_posterior_row(post[t], beta_new, work2):
            return -np.inf, STATUS_UNREACHABLE, t
        for i in range(n_states):
            beta[i] = beta_new[i]
    return loglik, STATUS_OK, -1


# ------------------------------------------------------- guarded scaled scheme
# A forward value below this (of a state the model and evidence allow) may have lost
# accuracy to underflow, at most its own size; the guarded pass counts it as lost.
_LOST = 1e-290
# Largest share of the sequence's probability the guarded pass may lose to underflow.
_LOG_LOSS_TOLERANCE = math.log(1e-18)
# Below this a non-zero transition times a forward entry >= _LOST may leave the normal
# range: the guarded pass is not tried.
_SMALLEST_MOVE = 1e-17
# A backward entry above this may overflow: the pass is redone in the log scheme.
_HUGE = 1e280
_STATUS_REDO = 3  # internal: the guarded pass gave up, run the log scheme


@kernel(inline="always")
def _log_add(a, b):  # pragma: no cover - compiled
    """log(exp(a) + exp(b)), either of them -inf allowed."""
    if a == -np.inf:
        return b
    if b == -np.inf:
        return a
    m = max(a, b)
    return m + math.log(math.exp(a - m) + math.exp(b - m))


@kernel()
def _fb_guarded_one(logb, startprob, transmat, transmat_t, post, sb, scale, work, beta,
                    beta_new):  # pragma: no cover - compiled
    """Scaled forward-backward for sparse transitions; returns (log-likelihood, status,
    step), the status ``_STATUS_REDO`` when the pass may have lost mass that matters
    (then the log scheme runs instead) or when a sequence has no path.

    Forward: alpha_t sums to 1 and ``scale[t]`` holds its normaliser c_t. A value
    ``v_j = (alpha_{t-1} A)_j b_t(j) / max b_t`` of a state the model allows that is
    below ``_LOST`` may have lost accuracy to underflow (its terms ``alpha_{t-1}(i)
    A_ij`` stay normal while alpha_{t-1}(i) >= _LOST, the transitions being >=
    ``_SMALLEST_MOVE``), at most its size. The share of alpha_t that underflow may have
    lost, L_t, is then at most (L_{t-1} + n_t _LOST) / c_t, with n_t such values at step
    t: a lost route gains at most 1 / c_t on the kept mass (its transition and its
    max-shifted emission are <= 1). The pass gives up once L_t could exceed 1e-18. The
    backward pass runs in the forward's scales (beta_t = A (b_{t+1} beta_{t+1}) /
    c_{t+1}, so that sum_i alpha_t(i) beta_t(i) = 1): what underflow loses there is
    weighted by alpha and carried unamplified, below T N 2.3e-308 / 1e-280.
    """
    n_steps, n_states = logb.shape
    loglik = 0.0
    log_lost = -np.inf  # log L_t
    for t in range(n_steps):
        lb = logb[t]
        sb_t = sb[t]
        alpha_t = post[t]
        m = _shifted_exp(lb, sb_t)
        if m == -np.inf:
            return -np.inf, _STATUS_REDO, t
        if t == 0:
            for j in range(n_states):
                work[j] = startprob[j]
        else:
            _combine(transmat, post[t - 1], work)
        c = _multiply(work, sb_t, alpha_t)
        if not c > _TINY:
            return -np.inf, _STATUS_REDO, t
        small = 0
        for j in range(n_states):
            if alpha_t[j] < _LOST and work[j] > 0.0 and lb[j] > -np.inf:
                small += 1
        if small > 0:
            log_lost = _log_add(log_lost, math.log(small * _LOST))
        if log_lost > -np.inf:
            log_lost -= math.log(c)
            if log_lost > _LOG_LOSS_TOLERANCE:
                return -np.inf, _STATUS_REDO, t
        inv = 1.0 / c
        for j in range(n_states):
            alpha_t[j] *= inv
        scale[t] = c
        loglik += math.log(c) + m
    for j in range(n_states):
        beta[j] = 1.0
    for t in range(n_steps - 1, -1, -1):
        if t < n_steps - 1:
            _backward_product(sb[t + 1], beta, transmat_t, work, beta_new)
            inv = 1.0 / scale[t + 1]
            for i in range(n_states):
                b = beta_new[i] * inv
                if b > _HUGE:
                    return -np.inf, _STATUS_REDO, t
                beta[i] = b
        row = post[t]  # alpha_t, becomes the posterior
        p = _multiply(row, beta, work)
        if not p > _TINY:
            return -np.inf, _STATUS_REDO, t
        for i in range(n_states):
            row[i] = work[i] / p  # a division: a single surviving state gets exactly 1
    return loglik, STATUS_OK, -1


# ---------------------------------------------------------------------- log scheme
@kernel(inline="always")
def _log_forward_step(logb_t, prev, first, log_start, transmat, log_transmat_t, la_t, pvec,
                      work):  # pragma: no cover - compiled
    """log alpha_t (max 0) from log alpha_{t-1} (max 0). Returns (log scale, status)."""
    n_states = logb_t.shape[0]
    if _all_minus_inf(logb_t):
        return -np.inf, STATUS_NO_STATE
    if first:
        for j in range(n_states):
            la_t[j] = log_start[j] + logb_t[j]
    else:
        for i in range(n_states):
            pvec[i] = math.exp(prev[i])
        _combine(transmat, pvec, work)
        for j in range(n_states):
            lb = logb_t[j]
            if lb == -np.inf:
                la_t[j] = -np.inf
            elif work[j] >= _THR:
                la_t[j] = math.log(work[j]) + lb
            else:
                la_t[j] = _logsumexp_sum(prev, log_transmat_t[j]) + lb
    m = -np.inf
    for j in range(n_states):
        if la_t[j] > m:
            m = la_t[j]
    if m == -np.inf:
        return -np.inf, STATUS_UNREACHABLE
    for j in range(n_states):
        la_t[j] -= m
    return m, STATUS_OK


@kernel(inline="always")
def _log_posterior_row(row, lbeta):  # pragma: no cover - compiled
    """row (log alpha_t) <- posterior exp(la + lb) normalised; False when all -inf."""
    for j in range(row.shape[0]):
        row[j] = row[j] + lbeta[j]
    return _normalise_from_logs(row, row)


@kernel()
def _fb_log_one(logb, log_start, transmat, transmat_t, log_transmat, log_transmat_t, post,
                vbuf, qbuf, acc, lbeta, lbeta_new):  # pragma: no cover - compiled
    """Log-scheme forward-backward on one sequence; returns (log-likelihood, status, step).

    ``post`` holds log alpha during the forward pass.
    """
    n_steps, n_states = logb.shape
    loglik = 0.0
    for t in range(n_steps):
        prev = post[t - 1] if t > 0 else post[0]
        inc, st = _log_forward_step(logb[t], prev, t == 0, log_start, transmat, log_transmat_t,
                                    post[t], qbuf, acc)
        if st != STATUS_OK:
            return -np.inf, st, t
        loglik += inc
    s = 0.0
    for j in range(n_states):
        s += math.exp(post[n_steps - 1, j])
    loglik += math.log(s)
    for j in range(n_states):
        lbeta[j] = 0.0
    if not _log_posterior_row(post[n_steps - 1], lbeta):
        return -np.inf, STATUS_UNREACHABLE, n_steps - 1
    for t in range(n_steps - 2, -1, -1):
        la = post[t]
        lb_next = logb[t + 1]
        vmax = -np.inf
        for j in range(n_states):
            v = lb_next[j] + lbeta[j]
            vbuf[j] = v
            if v > vmax:
                vmax = v
        if vmax == -np.inf:
            return -np.inf, STATUS_UNREACHABLE, t + 1
        for j in range(n_states):
            vbuf[j] -= vmax
            qbuf[j] = math.exp(vbuf[j])
        _combine(transmat_t, qbuf, acc)
        mx = -np.inf
        for i in range(n_states):
            if la[i] == -np.inf:
                # alpha_t(i) = 0 exactly: the posterior is 0 and no reachable state at
                # t - 1 moves into i, so beta_t(i) is never used.
                lbeta_new[i] = -np.inf
            elif acc[i] >= _THR:
                lbeta_new[i] = math.log(acc[i])
            else:
                lbeta_new[i] = _logsumexp_sum(log_transmat[i], vbuf)
            if lbeta_new[i] > mx:
                mx = lbeta_new[i]
        if mx == -np.inf:
            return -np.inf, STATUS_UNREACHABLE, t
        for i in range(n_states):
            lbeta_new[i] -= mx
        if not _log_posterior_row(la, lbeta_new):
            return -np.inf, STATUS_UNREACHABLE, t
        for i in range(n_states):
            lbeta[i] = lbeta_new[i]
    return loglik, STATUS_OK, -1


# ------------------------------------------------------------------------- entries
# Each entry takes the RSS ``x`` (B, T, M), ``means``/``stds`` (N, M), ``hearprob`` (N, M,
# or zero-size for the model without hearing) and ``evidence`` (B, T, N, or zero-size for
# none) and computes the emission terms of a sequence in the thread that runs it: no
# (B, T, N) temporary. A serial entry loops over the batch, its per-sequence function
# inlined; a parallel entry is one parallel region that runs the serial entry on a
# contiguous run of the batch in each of numba's threads. Every call between compiled
# functions that is not inlined has the callee's code optimised and compiled again in
# the caller's library, so the entries call as few levels as they can: cold,
# ``forward_backward_serial`` compiles in about 11 s, where it took 16 s through two more
# levels.
@kernel()
def _run_bounds(n_batch, n_runs):  # pragma: no cover - compiled
    """Bounds (R + 1,) of R = min(n_runs, n_batch) contiguous runs of a batch, even in size."""
    runs = max(1, min(n_runs, n_batch))
    bounds = np.empty(runs + 1, dtype=np.int64)
    for r in range(runs + 1):
        bounds[r] = (r * n_batch) // runs
    return bounds


@kernel()
def _log_tables(startprob, transmat, now):  # pragma: no cover - compiled
    """``log startprob``, ``log transmat`` and its transpose: computed if ``now``, else
    only allocated, for :func:`_fill_log_tables` (N^2 logarithms, which the guarded
    pass never reads and the scaled forward pass does not either)."""
    n_states = transmat.shape[0]
    log_start = np.empty(n_states)
    log_transmat = np.empty((n_states, n_states))
    log_transmat_t = np.empty((n_states, n_states))
    if now:
        _fill_log_tables(startprob, transmat, log_start, log_transmat, log_transmat_t)
    return log_start, log_transmat, log_transmat_t


@kernel(inline="always")
def _fill_log_tables(startprob, transmat, log_start, log_transmat,
                     log_transmat_t):  # pragma: no cover - compiled
    """Fill the log tables, as numba's ``np.log`` computes them (a probability of 0 has
    -inf), in loops: ``np.log``'s array expressions took 7 s more to compile cold."""
    n_states = transmat.shape[0]
    for i in range(n_states):
        log_start[i] = math.log(startprob[i]) if startprob[i] > 0 else -np.inf
        for j in range(n_states):
            v = transmat[i, j]
            lv = math.log(v) if v > 0 else -np.inf
            log_transmat[i, j] = lv
            log_transmat_t[j, i] = lv


@kernel()
def _transpose(a):  # pragma: no cover - compiled
    return np.ascontiguousarray(a.T)


@kernel()
def _has_tiny_move(transmat):  # pragma: no cover - compiled
    """Whether some transition is positive but below ``_SMALLEST_MOVE``."""
    for v in transmat.ravel():
        if 0.0 < v < _SMALLEST_MOVE:
            return True
    return False


@kernel(inline="always")
def _fb_sequence(x_b, mu, inv, norm, miss, evidence, has_evidence, b, startprob, transmat,
                 transmat_t, log_start, log_transmat, log_transmat_t, logs_ready, dense,
                 tiny_moves, post_b):  # pragma: no cover - compiled
    n_steps = x_b.shape[0]
    n_states = mu.shape[1]
    alive = _sequence_alive(x_b, miss)
    logb = np.empty((n_steps, n_states))
    for t in range(n_steps):
        _emission_row(x_b[t], mu, inv, norm, miss, alive, evidence, has_evidence, b, t,
                      logb[t])
    work = np.empty(n_states)
    work2 = np.empty(n_states)
    work3 = np.empty(n_states)
    beta = np.empty(n_states)
    beta_new = np.empty(n_states)
    if dense:
        sb = np.empty((n_steps, n_states))
        return _fb_scaled_one(logb, startprob, transmat, transmat_t, log_transmat, post_b, sb,
                              work, work2, beta, beta_new)
    if not tiny_moves:
        sb = np.empty((n_steps, n_states))
        scale = np.empty(n_steps)
        ll, st, where = _fb_guarded_one(logb, startprob, transmat, transmat_t, post_b, sb,
                                        scale, work, beta, beta_new)
        if st != _STATUS_REDO:
            return ll, st, where
    if not logs_ready[0]:
        _fill_log_tables(startprob, transmat, log_start, log_transmat, log_transmat_t)
        logs_ready[0] = True
    return _fb_log_one(logb, log_start, transmat, transmat_t, log_transmat, log_transmat_t,
                       post_b, work, work2, work3, beta, beta_new)


@kernel()
def forward_backward_serial(x, means, stds, hearprob, evidence, startprob, transmat, post, loglik,
                            status, fail_step):  # pragma: no cover - compiled
    """Posterior marginals ``post`` (B, T, N), log-likelihoods, status and failing step."""
    mu, inv, norm, miss = _emission_tables(means, stds, hearprob)
    has_evidence = evidence.shape[0] > 0
    transmat_t = _transpose(transmat)
    dense = transmat.min() >= DENSE_MIN
    tiny_moves = _has_tiny_move(transmat)
    # The guarded pass reads no log table: a sequence it gives up on has them computed.
    logs_ready = np.array([dense or tiny_moves])
    log_start, log_transmat, log_transmat_t = _log_tables(startprob, transmat, logs_ready[0])
    for b in range(x.shape[0]):
        ll, st, where = _fb_sequence(x[b], mu, inv, norm, miss, evidence, has_evidence, b,
                                     startprob, transmat, transmat_t, log_start, log_transmat,
                                     log_transmat_t, logs_ready, dense, tiny_moves, post[b])
        loglik[b] = ll
        status[b] = st
        fail_step[b] = where


@kernel(parallel=True)
def _forward_backward_runs(n_runs, x, means, stds, hearprob, evidence, startprob, transmat, post,
                           loglik, status, fail_step):  # pragma: no cover - compiled
    bounds = _run_bounds(x.shape[0], n_runs)
    for r in prange(bounds.shape[0] - 1):
        lo, hi = bounds[r], bounds[r + 1]
        forward_backward_serial(x[lo:hi], means, stds, hearprob, evidence[lo:hi], startprob,
                                transmat, post[lo:hi], loglik[lo:hi], status[lo:hi],
                                fail_step[lo:hi])


@kernel(inline="always")
def _score_sequence(x_b, mu, inv, norm, miss, evidence, has_evidence, b, startprob, transmat,
                    log_start, log_transmat_t, dense):  # pragma: no cover - compiled
    n_steps = x_b.shape[0]
    n_states = mu.shape[1]
    alive = _sequence_alive(x_b, miss)
    rows = np.empty((2, n_states))
    logb_t = np.empty(n_states)
    sb = np.empty(n_states)
    work = np.empty(n_states)
    work2 = np.empty(n_states)
    ll = 0.0
    for t in range(n_steps):
        _emission_row(x_b[t], mu, inv, norm, miss, alive, evidence, has_evidence, b, t,
                      logb_t)
        cur = rows[t & 1]
        prev = rows[(t + 1) & 1]
        if dense:
            inc, st = _scaled_forward_step(logb_t, prev, t == 0, startprob, transmat, cur, sb,
                                           work, work2)
        else:
            inc, st = _log_forward_step(logb_t, prev, t == 0, log_start, transmat,
                                        log_transmat_t, cur, sb, work)
        if st != STATUS_OK:
            return -np.inf, st, t
        ll += inc
    if not dense:
        last = rows[(n_steps - 1) & 1]
        s = 0.0
        for j in range(n_states):
            s += math.exp(last[j])
        ll += math.log(s)
    return ll, STATUS_OK, -1


@kernel()
def forward_loglik_serial(x, means, stds, hearprob, evidence, startprob, transmat, loglik, status,
                          fail_step):  # pragma: no cover - compiled
    """Log-likelihood of each sequence by the forward pass alone (same schemes)."""
    mu, inv, norm, miss = _emission_tables(means, stds, hearprob)
    has_evidence = evidence.shape[0] > 0
    dense = transmat.min() >= DENSE_MIN
    log_start, _, log_transmat_t = _log_tables(startprob, transmat, not dense)  # the log scheme's
    for b in range(x.shape[0]):
        ll, st, where = _score_sequence(x[b], mu, inv, norm, miss, evidence, has_evidence, b,
                                        startprob, transmat, log_start, log_transmat_t, dense)
        loglik[b] = ll
        status[b] = st
        fail_step[b] = where


@kernel(parallel=True)
def _forward_loglik_runs(n_runs, x, means, stds, hearprob, evidence, startprob, transmat, loglik,
                         status, fail_step):  # pragma: no cover - compiled
    bounds = _run_bounds(x.shape[0], n_runs)
    for r in prange(bounds.shape[0] - 1):
        lo, hi = bounds[r], bounds[r + 1]
        forward_loglik_serial(x[lo:hi], means, stds, hearprob, evidence[lo:hi], startprob,
                              transmat, loglik[lo:hi], status[lo:hi], fail_step[lo:hi])


@kernel(inline="always")
def _viterbi_sequence(x_b, mu, inv, norm, miss, evidence, has_evidence, b, log_startprob,
                      log_transmat_t, path):  # pragma: no cover - compiled
    n_steps = x_b.shape[0]
    n_states = mu.shape[1]
    alive = _sequence_alive(x_b, miss)
    logb_t = np.empty(n_states)
    delta = np.empty(n_states)
    new_delta = np.empty(n_states)
    back = np.empty((n_steps, n_states), dtype=np.int64)
    for t in range(n_steps):
        _emission_row(x_b[t], mu, inv, norm, miss, alive, evidence, has_evidence, b, t,
                      logb_t)
        if t == 0:
            for j in range(n_states):
                delta[j] = log_startprob[j] + logb_t[j]
        else:
            for j in range(n_states):
                col = log_transmat_t[j]
                best = -np.inf
                arg = 0
                for i in range(n_states):
                    v = delta[i] + col[i]
                    if v > best:
                        best = v
                        arg = i
                new_delta[j] = best + logb_t[j]
                back[t, j] = arg
            for j in range(n_states):
                delta[j] = new_delta[j]
        if _all_minus_inf(delta):
            for s in range(n_steps):
                path[s] = -1
            st = STATUS_NO_STATE if _all_minus_inf(logb_t) else STATUS_UNREACHABLE
            return -np.inf, st, t
    best = -np.inf
    arg = 0
    for j in range(n_states):
        if delta[j] > best:
            best = delta[j]
            arg = j
    path[n_steps - 1] = arg
    for t in range(n_steps - 1, 0, -1):
        arg = back[t, arg]
        path[t - 1] = arg
    return best, STATUS_OK, -1


@kernel()
def viterbi_serial(x, means, stds, hearprob, evidence, log_startprob, log_transmat, paths,
                   logprob, status, fail_step):  # pragma: no cover - compiled
    """Most likely state path per sequence (log space), its log-probability, status.

    Ties go to the lowest state index.
    """
    mu, inv, norm, miss = _emission_tables(means, stds, hearprob)
    has_evidence = evidence.shape[0] > 0
    log_transmat_t = _transpose(log_transmat)
    for b in range(x.shape[0]):
        lp, st, where = _viterbi_sequence(x[b], mu, inv, norm, miss, evidence, has_evidence, b,
                                          log_startprob, log_transmat_t, paths[b])
        logprob[b] = lp
        status[b] = st
        fail_step[b] = where


@kernel(parallel=True)
def _viterbi_runs(n_runs, x, means, stds, hearprob, evidence, log_startprob, log_transmat, paths,
                  logprob, status, fail_step):  # pragma: no cover - compiled
    bounds = _run_bounds(x.shape[0], n_runs)
    for r in prange(bounds.shape[0] - 1):
        lo, hi = bounds[r], bounds[r + 1]
        viterbi_serial(x[lo:hi], means, stds, hearprob, evidence[lo:hi], log_startprob,
                       log_transmat, paths[lo:hi], logprob[lo:hi], status[lo:hi],
                       fail_step[lo:hi])


def _on_threads(runs: Any, name: str, doc: str) -> Callable[..., None]:
    """The parallel entry ``name``: ``runs`` given numba's number of threads, so that
    each thread runs one contiguous run of the batch (its tables once)."""

    def entry(*args: Any) -> None:
        runs(get_num_threads(), *args)

    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = doc
    return entry


forward_backward = _on_threads(
    _forward_backward_runs, "forward_backward",
    ":func:`forward_backward_serial` on numba's threads, a run of the batch each.")
forward_loglik = _on_threads(
    _forward_loglik_runs, "forward_loglik",
    ":func:`forward_loglik_serial` on numba's threads, a run of the batch each.")
viterbi = _on_threads(
    _viterbi_runs, "viterbi", ":func:`viterbi_serial` on numba's threads, a run of the batch each.")


# A parallel region costs tens of microseconds to start (much more on a loaded machine):
# below this much work (B T N^2 multiply-adds) a batch runs in the calling thread.
PARALLEL_MIN_WORK = 2_000_000


def use_parallel(n_batch: int, n_steps: int, n_states: int) -> bool:
    """Whether a batch is worth a parallel region: more than one sequence, enough work,
    and more than one numba thread (a study's worker runs one: there the parallel
    kernels would only cost their start and, cold, their compile)."""
    return (n_batch > 1 and n_batch * n_steps * n_states * n_states >= PARALLEL_MIN_WORK
            and get_num_threads() > 1)
