"""Boundary checks for HMM parameters, observations and evidence."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm.kernel_cache import kernel

_ROW_TOL = 1e-8


# Codes of the value rules (compiled: the model is checked each time an update builds one).
_OK = 0
_START_RANGE = 1
_TRANS_RANGE = 2
_START_SUM = 3
_ROW_SUM = 4
_MEANS_INF = 5
_MEANS_PARTIAL = 6
_STDS_RANGE = 7


@kernel()
def _param_problem(startprob, transmat, means, stds):  # pragma: no cover - compiled
    """(rule code, index) of the first rule the values break, (``_OK``, -1) if none.

    A NaN fails every comparison, so each range rule catches it with the bounds.
    """
    for v in startprob:
        if not (v >= 0.0 and v < np.inf):
            return _START_RANGE, -1
    for v in transmat.ravel():
        if not (v >= 0.0 and v < np.inf):
            return _TRANS_RANGE, -1
    if abs(startprob.sum() - 1.0) > _ROW_TOL:
        return _START_SUM, -1
    worst, bad = 0.0, -1
    for i in range(transmat.shape[0]):
        err = abs(transmat[i].sum() - 1.0)
        if err > worst:
            worst, bad = err, i
    if worst > _ROW_TOL:
        return _ROW_SUM, bad
    n_states, n_aps = means.shape
    for i in range(n_states):
        for k in range(n_aps):
            if math.isinf(means[i, k]):
                return _MEANS_INF, -1
    for k in range(n_aps):
        left_out = math.isnan(means[0, k])
        for i in range(1, n_states):
            if math.isnan(means[i, k]) != left_out:
                return _MEANS_PARTIAL, k
    for v in stds.ravel():
        if not (v > 0.0 and v < np.inf):
            return _STDS_RANGE, -1
    return _OK, -1


@kernel()
def _hearprob_in_range(hearprob, means):  # pragma: no cover - compiled
    """Whether ``hearprob`` is in (0, 1) in every column ``means`` models."""
    n_states, n_aps = means.shape
    for k in range(n_aps if n_states > 0 else 0):
        if math.isnan(means[0, k]):
            continue
        for i in range(n_states):
            p = hearprob[i, k]
            if not (p > 0.0 and p < 1.0):  # NaN fails both
                return False
    return True


def check_params(startprob: NDArray[np.float64], transmat: NDArray[np.float64],
                 means: NDArray[np.float64], stds: NDArray[np.float64]) -> None:
    """Raise :class:`GreenlocError` unless the four parameters (C-contiguous float64
    arrays) form a valid model."""
    if startprob.ndim != 1 or startprob.shape[0] < 1:
        raise GreenlocError(f"startprob_ must be a non-empty vector, got shape {startprob.shape}")
    n = startprob.shape[0]
    if transmat.shape != (n, n):
        raise GreenlocError(f"transmat_ must be ({n}, {n}) for {n} states, got {transmat.shape}")
    if means.ndim != 2 or means.shape[0] != n or means.shape[1] < 1:
        raise GreenlocError(f"means_ must be ({n}, n_aps), got {means.shape}")
    if stds.shape != means.shape:
        raise GreenlocError(f"stds_ must have the shape of means_ {means.shape}, got {stds.shape}")
    code, where = _param_problem(startprob, transmat, means, stds)
    if code == _OK:
        return
    if code in (_START_RANGE, _TRANS_RANGE):
        name = "startprob_" if code == _START_RANGE else "transmat_"
        raise GreenlocError(f"{name} must hold finite non-negative probabilities")
    if code == _START_SUM:
        raise GreenlocError(f"startprob_ must sum to 1, sums to {startprob.sum():.12g}")
    if code == _ROW_SUM:
        raise GreenlocError(
            f"transmat_ rows must sum to 1; row {where} sums to {transmat[where].sum():.12g}")
    if code == _MEANS_INF:
        raise GreenlocError("means_ must be finite (NaN marks an AP left out everywhere)")
    if code == _MEANS_PARTIAL:
        raise GreenlocError(
            f"means_ column {where} is NaN for some states only; an AP must be modelled in "
            "every state or in none (give the others a house-wide default)")
    raise GreenlocError("stds_ must be finite and positive")


def check_hearprob(hearprob: NDArray[np.float64], means: NDArray[np.float64]) -> None:
    """Raise unless ``hearprob`` has the shape of ``means`` and holds probabilities in
    (0, 1) in every modelled column (the columns ``means`` leaves out are not read)."""
    if hearprob.shape != means.shape:
        raise GreenlocError(
            f"hearprob_ must have the shape of means_ {means.shape}, got {hearprob.shape}")
    if not _hearprob_in_range(hearprob, means):
        raise GreenlocError("hearprob_ must hold probabilities strictly between 0 and 1 "
                            "(a reading heard or missed must not rule a state out)")


@kernel()
def _holds(x, plus_inf, minus_inf, nan):  # pragma: no cover - compiled
    """Whether the C-contiguous array ``x`` holds any of the values asked about."""
    for v in x.ravel():
        if (plus_inf and v == np.inf) or (minus_inf and v == -np.inf) or (nan and v != v):
            return True
    return False


def as_batch(X: ArrayLike, n_aps: int) -> tuple[NDArray[np.float64], bool]:
    """Return ``X`` as a C-contiguous (B, T, M) float array and whether it was one sequence."""
    x = np.asarray(X, dtype=np.float64)
    single = x.ndim == 2
    if single:
        x = x[np.newaxis]
    if x.ndim != 3:
        raise GreenlocError(f"X must be (T, M) or (B, T, M), got shape {np.shape(X)}")
    if x.shape[2] != n_aps:
        raise GreenlocError(f"X has {x.shape[2]} APs per step but the model has {n_aps}")
    if x.shape[1] < 1 or x.shape[0] < 1:
        raise GreenlocError(f"X must hold at least one step, got shape {x.shape}")
    x = np.ascontiguousarray(x)
    if _holds(x, True, True, False):
        raise GreenlocError("X holds inf; use NaN for a reading that is missing")
    return x, single


def check_evidence(evidence: ArrayLike, n_batch: int, n_steps: int,
                   n_states: int) -> NDArray[np.float64]:
    """Return evidence as a (B, T, N) float array; -inf allowed, NaN and +inf not."""
    ev = np.asarray(evidence, dtype=np.float64)
    if ev.ndim == 2:
        ev = ev[np.newaxis]
    if ev.shape != (n_batch, n_steps, n_states):
        raise GreenlocError(
            f"evidence must have the posteriors' shape, (T, N) or (B, T, N) = "
            f"{(n_batch, n_steps, n_states)}, got {np.shape(evidence)}")
    ev = np.ascontiguousarray(ev)
    if _holds(ev, True, False, True):
        raise GreenlocError("evidence must be log-likelihoods: finite or -inf, never NaN or +inf")
    return ev
