"""Distances between locations: the one metric every score and every model uses.

A location (simulated cell or room) is a point in metres; the distance between
two locations is the Euclidean distance between their points (0 when the
location is right).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError

NO_LABEL = -1
"""State index meaning "no label at this step"."""

FloatArray = NDArray[np.float64]


def pairwise_distances_m(points_a: ArrayLike, points_b: ArrayLike) -> FloatArray:
    """Euclidean distance matrix (A, B) between points (A, D) and points (B, D), in metres."""
    a = np.asarray(points_a, dtype=np.float64)
    b = np.asarray(points_b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise GreenlocError(
            f"points must be (A, D) and (B, D) arrays, got {a.shape} and {b.shape}")
    diff = a[:, np.newaxis, :] - b[np.newaxis, :, :]
    return np.asarray(np.sqrt((diff * diff).sum(axis=2)), dtype=np.float64)


def distance_matrix_m(coords_m: ArrayLike) -> FloatArray:
    """Euclidean distances (N, N) between the locations' points (N, D)."""
    return pairwise_distances_m(coords_m, coords_m)


def mean_distance_m(distances_m: FloatArray, predicted: NDArray[np.int64],
                    reference: NDArray[np.int64]) -> float:
    """Mean distance between predicted and reference states over the referenced steps.

    ``distances_m`` is the (N, N) matrix of :func:`distance_matrix_m`; steps whose
    reference is ``NO_LABEL`` are skipped; NaN when none is left.
    """
    ok = reference != NO_LABEL
    n = int(np.count_nonzero(ok))
    if n == 0:
        return math.nan
    return float(distances_m[predicted[ok], reference[ok]].sum() / n)


def mean_distances_m(distances_m: FloatArray, predicted: Sequence[NDArray[np.int64]],
                     reference: Sequence[NDArray[np.int64]]) -> FloatArray:
    """:func:`mean_distance_m` of each pair ``(predicted[i], reference[i])``, the same
    values bit for bit; the pairs of one length with every step referenced (a
    simulation's plays) in one pass."""
    out = np.empty(len(predicted))
    lengths = {len(r) for r in reference}
    if len(lengths) == 1 and lengths != {0}:
        ref = np.asarray(reference, dtype=np.int64)
        full = (ref != NO_LABEL).all(axis=1)
        pred = np.asarray(predicted, dtype=np.int64)
        out[full] = distances_m[pred[full], ref[full]].sum(axis=1) / ref.shape[1]
    else:
        full = np.zeros(len(predicted), dtype=bool)
    for i in np.flatnonzero(~full).tolist():
        out[i] = mean_distance_m(distances_m, predicted[i], reference[i])
    return out

