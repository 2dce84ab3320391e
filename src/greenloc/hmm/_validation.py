"""Boundary checks for HMM parameters, observations and evidence."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError

_ROW_TOL = 1e-8


def check_params(startprob: NDArray[np.float64], transmat: NDArray[np.float64],
                 means: NDArray[np.float64], stds: NDArray[np.float64]) -> None:
    """Raise :class:`GreenlocError` unless the four parameters form a valid model."""
    if startprob.ndim != 1 or startprob.shape[0] < 1:
        raise GreenlocError(f"startprob_ must be a non-empty vector, got shape {startprob.shape}")
    n = startprob.shape[0]
    if transmat.shape != (n, n):
        raise GreenlocError(f"transmat_ must be ({n}, {n}) for {n} states, got {transmat.shape}")
    if means.ndim != 2 or means.shape[0] != n or means.shape[1] < 1:
        raise GreenlocError(f"means_ must be ({n}, n_aps), got {means.shape}")
    if stds.shape != means.shape:
        raise GreenlocError(f"stds_ must have the shape of means_ {means.shape}, got {stds.shape}")
    # (a NaN fails every comparison below, so min/max catch it with the bounds)
    for name, p in (("startprob_", startprob), ("transmat_", transmat)):
        if not (p.min() >= 0.0 and p.max() < np.inf):
            raise GreenlocError(f"{name} must hold finite non-negative probabilities")
    if abs(startprob.sum() - 1.0) > _ROW_TOL:
        raise GreenlocError(f"startprob_ must sum to 1, sums to {startprob.sum():.12g}")
    row_err = np.abs(transmat.sum(axis=1) - 1.0)
    if row_err.max() > _ROW_TOL:
        bad = int(np.argmax(row_err))
        raise GreenlocError(
            f"transmat_ rows must sum to 1; row {bad} sums to {transmat[bad].sum():.12g}")
    if np.isinf(means).any():
        raise GreenlocError("means_ must be finite (NaN marks an AP left out everywhere)")
    nan = np.isnan(means)
    partial = nan != nan[0]  # a column NaN in some states and not in the first, or back
    if partial.any():
        k = int(np.flatnonzero(partial.any(axis=0))[0])
        raise GreenlocError(
            f"means_ column {k} is NaN for some states only; an AP must be modelled in every "
            "state or in none (give the others a house-wide default)")
    if not (stds.min() > 0.0 and stds.max() < np.inf):
        raise GreenlocError("stds_ must be finite and positive")


def check_hearprob(hearprob: NDArray[np.float64], means: NDArray[np.float64]) -> None:
    """Raise unless ``hearprob`` has the shape of ``means`` and holds probabilities in
    (0, 1) in every modelled column (the columns ``means`` leaves out are not read)."""
    if hearprob.shape != means.shape:
        raise GreenlocError(
            f"hearprob_ must have the shape of means_ {means.shape}, got {hearprob.shape}")
    used = hearprob[:, ~np.isnan(means[0])] if means.shape[0] else hearprob
    if used.size and not (used.min() > 0.0 and used.max() < 1.0):  # NaN fails both
        raise GreenlocError("hearprob_ must hold probabilities strictly between 0 and 1 "
                            "(a reading heard or missed must not rule a state out)")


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
    if np.isinf(x).any():
        raise GreenlocError("X holds inf; use NaN for a reading that is missing")
    return np.ascontiguousarray(x), single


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
    if np.isnan(ev).any() or np.isposinf(ev).any():
        raise GreenlocError("evidence must be log-likelihoods: finite or -inf, never NaN or +inf")
    return np.ascontiguousarray(ev)
