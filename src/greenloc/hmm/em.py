"""The re-estimation seam: one E-step and the M-step's estimators, with their priors.

Every way the model is (re-)estimated goes through here, in the shape of hmmlearn's
EM (accumulate the weighted sufficient statistics, then the M-step): the fit from
labels (:meth:`GaussianHMM.fit <greenloc.hmm.GaussianHMM.fit>`), the fit from the
oracles' evidence (:func:`greenloc.localiser.fit_starting_model`) and the update
methods (:mod:`greenloc.reestimate`). What tells them apart is the weights they give
the windows (labels, or the posterior of :func:`e_step`) and the prior each
parameter is shrunk towards:

* :func:`e_step`: the posterior weights of a sequence under a model, given
  evidence (the oracles' log-likelihoods), zero where no oracle speaks.
* :func:`blend`: a parameter's prior and the data's estimate, weighed by a share.
* :func:`gaussian_update`: per (state, AP), the prior Gaussian and the data's
  (weighted moments) blended by a weight in [0, 1], by moment matching (the
  conjugate update): weight 1 is the data's maximum-likelihood Gaussian, 0 the
  prior. :func:`fitted_gaussians` is the fit's use of it: the data's where a pair
  holds ``min_samples`` readings, a fallback prior elsewhere.
* :func:`transition_rows`: rows of moves plus a prior's pseudo-moves (Dirichlet),
  normalised; or the paper's blend, each row's moves scaled to a share first.
* :func:`start_probabilities`: the first steps plus a pseudo-count.
* :func:`~greenloc.hmm.stats.shrunk_mean` (hearing probabilities) and the
  statistics themselves, :class:`~greenloc.hmm.stats.SufficientStats`, are in
  :mod:`greenloc.hmm.stats`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from greenloc.hmm.kernel_cache import kernel
from greenloc.hmm.stats import GaussianStats, shrunk_variances

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MIN_SAMPLES = 2
"""Readings a (state, AP) pair needs for a Gaussian of its own in a fit (the
estimator's default ``min_samples``)."""

Fallback = Callable[[FloatArray, FloatArray, BoolArray], tuple[FloatArray, FloatArray]]
"""The prior of a fit's pairs without enough readings: from the data's means, standard
deviations and which pairs have enough (all (N, M)), the prior's means and standard
deviations (N, M)."""


class Posterior(Protocol):
    """What the E-step needs of a model (:class:`~greenloc.hmm.GaussianHMM` has it)."""

    @property
    def n_states(self) -> int: ...

    def predict_proba(self, X: FloatArray, evidence: FloatArray | None = None
                      ) -> FloatArray: ...


def e_step(model: Posterior, rss_dbm: FloatArray, evidence: FloatArray | None,
           speaks: BoolArray | None = None) -> FloatArray:
    """The posterior weights (T, N) of one sequence under ``model`` with ``evidence``
    (T, N) log-likelihoods added (a hard oracle's ``-inf`` elsewhere, a weak sensor's
    scaled table), rows of zeros where ``speaks`` (T,) is False (the windows no oracle
    speaks about teach nothing); ``speaks`` None weighs every window."""
    if speaks is None:
        return model.predict_proba(rss_dbm, evidence)
    if not speaks.any():
        return np.zeros((rss_dbm.shape[0], model.n_states))
    return np.asarray(model.predict_proba(rss_dbm, evidence) * speaks[:, None],
                      dtype=np.float64)


def blend(prior: FloatArray, data: FloatArray, weight: FloatArray) -> FloatArray:
    """``(1 - w) prior + w data`` where the weight ``w`` is positive, the prior where it
    is 0 (whatever the data: NaN where there is none): a parameter's conjugate update
    with the data worth the share ``w`` (a Gaussian's mean, a hearing rate)."""
    return np.asarray(np.where(weight > 0, (1 - weight) * prior + weight * data, prior),
                      dtype=np.float64)


def gaussian_update(mean: FloatArray, var: FloatArray, weight: FloatArray,
                    prior_mean: FloatArray, prior_var: FloatArray,
                    var_floor: float) -> tuple[FloatArray, FloatArray]:
    """Means and standard deviations (N, M): the prior Gaussian and the data's blended.

    ``mu' = (1 - w) mu0 + w m`` and ``var' = (1 - w) var0 + w s2 + w (1 - w) (mu0 -
    m)^2`` (the moment-matched mixture; with ``w = n / (n + kappa)`` the conjugate
    posterior of a prior worth ``kappa`` readings), ``var'`` floored at
    ``var_floor``. A pair with ``w = 0`` is the prior's, whatever the data (NaN where
    it has none); a pair whose mean stays NaN (an AP left out) keeps the prior's
    standard deviation. All five arrays have one shape (N, M).
    """
    arrays = [np.ascontiguousarray(a, dtype=np.float64)
              for a in (mean, var, weight, prior_mean, prior_var)]
    if any(a.shape != arrays[0].shape or a.ndim != 2 for a in arrays):
        raise ValueError(f"gaussian_update needs five (N, M) arrays of one shape, got "
                         f"{[a.shape for a in arrays]}")
    new_mean, new_std = _gaussian_pairs(*arrays, float(var_floor))
    return new_mean, new_std


@kernel()
def _gaussian_pairs(mean, var, weight, prior_mean, prior_var,
                    var_floor):  # pragma: no cover - compiled
    """:func:`gaussian_update` pair by pair, each operation as numpy's array expression
    of it did (the same order, so the same bits): one pass instead of a dozen array
    calls on arrays of a few hundred values."""
    n_states, n_aps = mean.shape
    new_mean = np.empty((n_states, n_aps))
    new_std = np.empty((n_states, n_aps))
    for j in range(n_states):
        for k in range(n_aps):
            w = weight[j, k]
            mu0 = prior_mean[j, k]
            var0 = prior_var[j, k]
            if w > 0:
                mu = (1 - w) * mu0 + w * mean[j, k]
                d = mu0 - mean[j, k]
                v = (1 - w) * var0 + w * var[j, k] + w * (1 - w) * (d * d)
            else:
                mu = mu0
                v = var0
            new_mean[j, k] = mu
            if math.isnan(mu):
                new_std[j, k] = math.sqrt(var0)
            else:  # np.maximum: NaN stays NaN
                new_std[j, k] = math.sqrt(v if (v >= var_floor or math.isnan(v)) else var_floor)
    return new_mean, new_std


def fitted_gaussians(stats: GaussianStats, fallback: Fallback, *, min_samples: int,
                     std_prior: float, min_std_db: float) -> tuple[FloatArray, FloatArray]:
    """A fit's emissions: per (state, AP) the data's Gaussian where it holds at least
    ``min_samples`` readings (its variance shrunk towards the AP's pooled one by
    ``std_prior`` readings, :func:`~greenloc.hmm.stats.shrunk_variances`), the
    ``fallback`` prior's elsewhere; standard deviations floored at ``min_std_db``
    (:func:`gaussian_update` with weights of one and zero)."""
    ok = stats.mass >= min_samples
    mean, var = stats.moments()
    var = shrunk_variances(var, stats.mass, ok, std_prior)
    prior_means, prior_stds = fallback(mean, np.sqrt(var), ok)
    return gaussian_update(mean, var, ok.astype(np.float64), prior_means, prior_stds**2,
                           min_std_db**2)


def transition_rows(moves: FloatArray, prior: FloatArray | float, *,
                    blend: FloatArray | None = None,
                    zeros_of: FloatArray | None = None,
                    otherwise: FloatArray | None = None) -> FloatArray:
    """Row-stochastic transitions (N, N) from weighted ``moves`` and a ``prior``.

    Without ``blend``, ``prior`` is pseudo-moves (a Dirichlet prior, (N, N) or one
    number for every cell): row ``i`` is ``moves_i + prior_i``, normalised. With
    ``blend`` (N,) the moves of each row that has some are first scaled to a total
    of ``blend[i]``: with ``prior = (1 - blend) T`` that is the paper's blend of the
    row ``T_i`` with the moves' shares. ``zeros_of`` (N, N): the moves where it is
    zero are dropped (an impossible move stays impossible). A row with nothing,
    neither moves nor prior, is ``otherwise``'s (N, N) row, or stays put.
    """
    counts = np.ascontiguousarray(moves, dtype=np.float64)
    n = counts.shape[0]
    if counts.shape != (n, n):
        raise ValueError(f"moves must be (N, N), got {counts.shape}")
    rows_prior = (prior if isinstance(prior, np.ndarray) and prior.shape == (n, n)
                  and prior.dtype == np.float64 and prior.flags.c_contiguous
                  else np.ascontiguousarray(np.broadcast_to(np.asarray(prior, dtype=np.float64),
                                                            (n, n))))
    shares = (np.zeros(0) if blend is None
              else np.ascontiguousarray(blend, dtype=np.float64).reshape(n))
    keep = (np.zeros((0, 0)) if zeros_of is None
            else np.ascontiguousarray(zeros_of, dtype=np.float64).reshape(n, n))
    fill = (np.zeros((0, 0)) if otherwise is None
            else np.ascontiguousarray(otherwise, dtype=np.float64).reshape(n, n))
    rows: FloatArray = _transition_rows(counts, rows_prior, shares, keep, fill)
    return rows


_PAIRWISE_BLOCK = 128
"""Values numpy adds with eight running sums before it halves a row."""


@kernel()
def numpy_sum(row):  # pragma: no cover - compiled
    """``row.sum()`` as numpy adds a contiguous row, bit for bit (for the kernels whose
    sums must be numpy's): pairwise, eight running sums in a block of at most 128
    values, a longer row halved (the halves' lengths multiples of 8) until its parts are
    blocks. (The halving runs on a stack of its own: numba's cache mishandles recursive
    functions.)"""
    n = row.shape[0]
    if n <= _PAIRWISE_BLOCK:
        return _block_sum(row, 0, n)
    part_lo = np.empty(64, dtype=np.int64)
    part_n = np.empty(64, dtype=np.int64)
    stage = np.empty(64, dtype=np.int64)   # 0: to split, 1: left half summed, 2: both
    left = np.empty(64)
    depth = 0
    part_lo[0], part_n[0], stage[0] = 0, n, 0
    value = 0.0
    while depth >= 0:
        m = part_n[depth]
        if m <= _PAIRWISE_BLOCK:
            value = _block_sum(row, part_lo[depth], m)
            depth -= 1
            continue
        half = m // 2
        half -= half % 8
        if stage[depth] == 0:
            stage[depth] = 1
            part_lo[depth + 1], part_n[depth + 1] = part_lo[depth], half
        elif stage[depth] == 1:
            stage[depth] = 2
            left[depth] = value
            part_lo[depth + 1], part_n[depth + 1] = part_lo[depth] + half, m - half
        else:
            value = left[depth] + value
            depth -= 1
            continue
        depth += 1
        stage[depth] = 0
    return value


@kernel(inline="always")
def _block_sum(a, lo, n):  # pragma: no cover - compiled
    """numpy's sum of ``a[lo:lo + n]``, ``n <= 128``: in order below 8 values, else eight
    running sums added in a tree, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = lo + 8
    end = lo + n - (n % 8)
    while i < end:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < lo + n:
        res += a[i]
        i += 1
    return res


@kernel()
def _transition_rows(moves, prior, blend, zeros_of, otherwise):  # pragma: no cover - compiled
    """:func:`transition_rows` row by row, each operation as numpy's array expressions
    of it did (``blend``, ``zeros_of``, ``otherwise`` zero-size when not given: an
    empty row then stays put, as numpy's copy of the identity's row did)."""
    n = moves.shape[0]
    rows = np.empty((n, n))
    counts = np.empty(n)
    for i in range(n):
        for j in range(n):
            counts[j] = 0.0 if (zeros_of.shape[0] > 0 and zeros_of[i, j] == 0.0) \
                else moves[i, j]
        if blend.shape[0] == 0:
            for j in range(n):
                rows[i, j] = counts[j] + prior[i, j]
        else:
            total_moves = numpy_sum(counts)
            for j in range(n):
                share = blend[i] * counts[j] / total_moves if total_moves > 0 else 0.0
                rows[i, j] = prior[i, j] + share
        total = numpy_sum(rows[i])
        if total == 0:
            for j in range(n):
                rows[i, j] = otherwise[i, j] if otherwise.shape[0] > 0 else (1.0 if i == j else 0.0)
            total = numpy_sum(rows[i])
        for j in range(n):
            rows[i, j] = rows[i, j] / total
    return rows


def start_probabilities(first: FloatArray, smoothing: float) -> FloatArray:
    """The start distribution: each state's weight at the sequences' first steps plus
    ``smoothing`` (at least 1e-12, so that no state is ruled out), normalised."""
    counts = first + max(smoothing, 1e-12)
    return np.asarray(counts / counts.sum(), dtype=np.float64)
