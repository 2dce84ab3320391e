"""Compiled kernels of the HMM engine (numba, cached on disk).

All kernels work on a batch ``(B, T, ...)`` and run the sequences in parallel.
Forward-backward uses per-step scaling in probability space, with a log-space
fallback for a step whose scaled mass underflows, so that extreme inputs (very
small standard deviations, RSS far from every mean, sparse transitions) give exact
posteriors instead of NaN. A sequence whose evidence is impossible under the model
(every state has zero probability at some step) is reported through ``status``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_LOG_2PI = math.log(2.0 * math.pi)
# Below this a scaled sum is treated as underflowed and the step is redone in logs.
_TINY = 1e-280

STATUS_OK = 0
STATUS_IMPOSSIBLE = 1


@njit(cache=True, parallel=True, fastmath=False)
def emission_loglik(x, means, stds, evidence, out):  # pragma: no cover - compiled
    """Per-step per-state log-likelihood of RSS ``x`` (B, T, M) into ``out`` (B, T, N).

    NaN readings and NaN means are left out of the sum. ``evidence`` (B, T, N) is
    added (pass a zero-size array for none).
    """
    n_batch, n_steps, n_aps = x.shape
    n_states = means.shape[0]
    inv_std = 1.0 / stds
    log_norm = -np.log(stds) - 0.5 * _LOG_2PI
    has_evidence = evidence.shape[0] > 0
    for b in prange(n_batch):
        for t in range(n_steps):
            for j in range(n_states):
                acc = 0.0
                for k in range(n_aps):
                    xv = x[b, t, k]
                    mu = means[j, k]
                    if math.isnan(xv) or math.isnan(mu):
                        continue
                    z = (xv - mu) * inv_std[j, k]
                    acc += log_norm[j, k] - 0.5 * z * z
                if has_evidence:
                    acc += evidence[b, t, j]
                out[b, t, j] = acc


@njit(cache=True)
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


@njit(cache=True)
def _normalise_from_logs(logv, out):  # pragma: no cover - compiled
    """out = exp(logv) / sum(exp(logv)); returns False when every entry is -inf."""
    m = -np.inf
    for i in range(logv.shape[0]):
        if logv[i] > m:
            m = logv[i]
    if m == -np.inf:
        return False
    s = 0.0
    for i in range(logv.shape[0]):
        out[i] = math.exp(logv[i] - m)
        s += out[i]
    for i in range(logv.shape[0]):
        out[i] /= s
    return True


@njit(cache=True)
def _forward_backward_one(logb, startprob, transmat, log_transmat, post, scaled_b, alpha, beta,
                          step_max, work, work2):  # pragma: no cover - compiled
    """Forward-backward on one sequence; returns (log-likelihood, status)."""
    n_steps, n_states = logb.shape
    loglik = 0.0
    # scaled emissions exp(logb - max_t)
    for t in range(n_steps):
        m = -np.inf
        for j in range(n_states):
            if logb[t, j] > m:
                m = logb[t, j]
        if m == -np.inf:
            return -np.inf, STATUS_IMPOSSIBLE
        step_max[t] = m
        for j in range(n_states):
            scaled_b[t, j] = math.exp(logb[t, j] - m)
    # forward
    for t in range(n_steps):
        if t == 0:
            for j in range(n_states):
                work[j] = startprob[j]
        else:
            for j in range(n_states):
                acc = 0.0
                for i in range(n_states):
                    acc += alpha[t - 1, i] * transmat[i, j]
                work[j] = acc
        c = 0.0
        for j in range(n_states):
            alpha[t, j] = work[j] * scaled_b[t, j]
            c += alpha[t, j]
        if c > _TINY:
            for j in range(n_states):
                alpha[t, j] /= c
            loglik += math.log(c) + step_max[t]
        else:
            for j in range(n_states):
                pred = work[j]
                work2[j] = (math.log(pred) if pred > 0.0 else -np.inf) + logb[t, j] - step_max[t]
            lse = _logsumexp(work2)
            if lse == -np.inf:
                return -np.inf, STATUS_IMPOSSIBLE
            _normalise_from_logs(work2, alpha[t])
            loglik += lse + step_max[t]
    # backward (each beta_t rescaled to sum 1; the scale cancels in the posterior)
    for j in range(n_states):
        beta[n_steps - 1, j] = 1.0 / n_states
    for t in range(n_steps - 2, -1, -1):
        for j in range(n_states):
            work[j] = scaled_b[t + 1, j] * beta[t + 1, j]
        s = 0.0
        for i in range(n_states):
            acc = 0.0
            for j in range(n_states):
                acc += transmat[i, j] * work[j]
            beta[t, i] = acc
            s += acc
        if s > _TINY:
            for i in range(n_states):
                beta[t, i] /= s
        else:
            for j in range(n_states):
                bj = beta[t + 1, j]
                work[j] = (math.log(bj) if bj > 0.0 else -np.inf) + logb[t + 1, j] - step_max[t + 1]
            for i in range(n_states):
                for j in range(n_states):
                    work2[j] = log_transmat[i, j] + work[j]
                beta[t, i] = _logsumexp(work2)
            if not _normalise_from_logs(beta[t].copy(), beta[t]):
                return -np.inf, STATUS_IMPOSSIBLE
    # posterior
    for t in range(n_steps):
        s = 0.0
        for j in range(n_states):
            post[t, j] = alpha[t, j] * beta[t, j]
            s += post[t, j]
        if s > _TINY:
            for j in range(n_states):
                post[t, j] /= s
        else:
            for j in range(n_states):
                a = alpha[t, j]
                bb = beta[t, j]
                work2[j] = (math.log(a) if a > 0.0 else -np.inf) + (
                    math.log(bb) if bb > 0.0 else -np.inf)
            if not _normalise_from_logs(work2, post[t]):
                return -np.inf, STATUS_IMPOSSIBLE
    return loglik, STATUS_OK


@njit(cache=True, parallel=True)
def forward_backward(logb, startprob, transmat, post, loglik, status):  # pragma: no cover
    """Posterior marginals ``post`` (B, T, N), log-likelihoods and status per sequence."""
    n_batch, n_steps, n_states = logb.shape
    log_transmat = np.log(transmat)
    for b in prange(n_batch):
        scaled_b = np.empty((n_steps, n_states))
        alpha = np.empty((n_steps, n_states))
        beta = np.empty((n_steps, n_states))
        step_max = np.empty(n_steps)
        work = np.empty(n_states)
        work2 = np.empty(n_states)
        ll, st = _forward_backward_one(logb[b], startprob, transmat, log_transmat, post[b],
                                       scaled_b, alpha, beta, step_max, work, work2)
        loglik[b] = ll
        status[b] = st


@njit(cache=True, parallel=True)
def forward_loglik(logb, startprob, transmat, loglik, status):  # pragma: no cover - compiled
    """Log-likelihood of each sequence by the scaled forward pass alone."""
    n_batch, n_steps, n_states = logb.shape
    for b in prange(n_batch):
        alpha = np.empty(n_states)
        work = np.empty(n_states)
        work2 = np.empty(n_states)
        ll = 0.0
        ok = True
        for t in range(n_steps):
            m = -np.inf
            for j in range(n_states):
                if logb[b, t, j] > m:
                    m = logb[b, t, j]
            if m == -np.inf:
                ok = False
                break
            for j in range(n_states):
                if t == 0:
                    work[j] = startprob[j]
                else:
                    acc = 0.0
                    for i in range(n_states):
                        acc += alpha[i] * transmat[i, j]
                    work[j] = acc
            c = 0.0
            for j in range(n_states):
                work2[j] = work[j] * math.exp(logb[b, t, j] - m)
                c += work2[j]
            if c > _TINY:
                for j in range(n_states):
                    alpha[j] = work2[j] / c
                ll += math.log(c) + m
            else:
                for j in range(n_states):
                    pred = work[j]
                    work2[j] = (math.log(pred) if pred > 0.0 else -np.inf) + logb[b, t, j] - m
                lse = _logsumexp(work2)
                if lse == -np.inf:
                    ok = False
                    break
                _normalise_from_logs(work2, alpha)
                ll += lse + m
        if ok:
            loglik[b] = ll
            status[b] = STATUS_OK
        else:
            loglik[b] = -np.inf
            status[b] = STATUS_IMPOSSIBLE


@njit(cache=True, parallel=True)
def viterbi(logb, log_startprob, log_transmat, paths, logprob, status):  # pragma: no cover
    """Most likely state path per sequence (log space), its log-probability, status."""
    n_batch, n_steps, n_states = logb.shape
    for b in prange(n_batch):
        delta = np.empty(n_states)
        new_delta = np.empty(n_states)
        back = np.empty((n_steps, n_states), dtype=np.int64)
        for j in range(n_states):
            delta[j] = log_startprob[j] + logb[b, 0, j]
        for t in range(1, n_steps):
            for j in range(n_states):
                best = -np.inf
                arg = 0
                for i in range(n_states):
                    v = delta[i] + log_transmat[i, j]
                    if v > best:
                        best = v
                        arg = i
                new_delta[j] = best + logb[b, t, j]
                back[t, j] = arg
            for j in range(n_states):
                delta[j] = new_delta[j]
        best = -np.inf
        arg = 0
        for j in range(n_states):
            if delta[j] > best:
                best = delta[j]
                arg = j
        if best == -np.inf:
            status[b] = STATUS_IMPOSSIBLE
            logprob[b] = -np.inf
            for t in range(n_steps):
                paths[b, t] = -1
            continue
        status[b] = STATUS_OK
        logprob[b] = best
        paths[b, n_steps - 1] = arg
        for t in range(n_steps - 1, 0, -1):
            arg = back[t, arg]
            paths[b, t - 1] = arg
