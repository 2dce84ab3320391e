"""Fixed windows over time: the one windowing code of every recorded-data reader.

A recording is cut into ``n`` windows of ``width_s`` seconds from ``t0_s``:
window ``i`` is the half-open interval ``[t0_s + i width_s, t0_s + (i + 1) width_s)``.
The functions here turn packet readings and time intervals into per-window
arrays; the rules are those of ``docs/format.md`` (section "Windowing").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.observations import NO_LABEL

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SPAN_TOL = 1e-9
"""Relative slack (in windows) when an explicit end falls on a window edge."""


@dataclass(frozen=True)
class Windows:
    """``n`` windows of ``width_s`` seconds from ``t0_s``."""

    t0_s: float
    width_s: float
    n: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t0_s) and math.isfinite(self.width_s) and self.width_s > 0
                and self.n >= 1):
            raise GreenlocError(
                f"windows need a finite start, a width > 0 and n >= 1, got t0 = {self.t0_s}, "
                f"width = {self.width_s}, n = {self.n}")

    @classmethod
    def until(cls, t0_s: float, end_s: float, width_s: float) -> Windows:
        """The windows from ``t0_s`` that start before ``end_s`` (at least one)."""
        n = max(1, math.ceil((end_s - t0_s) / width_s - SPAN_TOL))
        return cls(t0_s=float(t0_s), width_s=float(width_s), n=int(n))

    @classmethod
    def holding(cls, t0_s: float, last_s: float, width_s: float) -> Windows:
        """The windows from ``t0_s`` up to the one holding the time ``last_s``."""
        n = max(1, math.floor((last_s - t0_s) / width_s) + 1)
        return cls(t0_s=float(t0_s), width_s=float(width_s), n=int(n))

    @property
    def starts(self) -> FloatArray:
        """(W,) start time of each window in seconds."""
        return self.t0_s + self.width_s * np.arange(self.n, dtype=np.float64)

    @property
    def centres(self) -> FloatArray:
        """(W,) centre time of each window in seconds."""
        return self.t0_s + self.width_s * (np.arange(self.n, dtype=np.float64) + 0.5)

    @property
    def end_s(self) -> float:
        """End of the last window in seconds."""
        return self.t0_s + self.width_s * self.n

    def index(self, t: FloatArray) -> tuple[IntArray, NDArray[np.bool_]]:
        """Window of each time and whether it falls in ``[t0_s, t0_s + n width_s)``."""
        k = np.floor((t - self.t0_s) / self.width_s)
        inside = (k >= 0) & (k < self.n)
        return np.where(inside, k, 0).astype(np.int64), inside


def window_means(win: Windows, t: FloatArray, values: FloatArray) -> FloatArray:
    """(W, M) mean of ``values`` (P, M) per window, NaN where a column has none.

    NaN values (not heard) are left out of the means; readings outside the
    windows are dropped.
    """
    k, inside = win.index(t)
    out = np.full((win.n, values.shape[1]), np.nan)
    for j in range(values.shape[1]):
        m = inside & ~np.isnan(values[:, j])
        if not m.any():
            continue
        count = np.bincount(k[m], minlength=win.n)
        total = np.bincount(k[m], weights=values[m, j], minlength=win.n)
        seen = count > 0
        out[seen, j] = total[seen] / count[seen]
    return out


def _interval_windows(win: Windows, start: FloatArray, end: FloatArray
                      ) -> tuple[NDArray[np.bool_], IntArray, IntArray]:
    """Which intervals touch the windows, and their first and last window (times far
    outside the windows are clipped before the cast, so none overflows)."""
    bound = float(win.n + 1)
    first = np.clip(np.floor((start - win.t0_s) / win.width_s), -1.0, bound).astype(np.int64)
    last = np.maximum(
        np.clip(np.ceil((end - win.t0_s) / win.width_s), -1.0, bound).astype(np.int64) - 1,
        first)
    keep = (last >= 0) & (first < win.n)
    return keep, np.clip(first[keep], 0, win.n - 1), np.clip(last[keep], 0, win.n - 1)


def interval_counts(win: Windows, start: FloatArray, end: FloatArray) -> IntArray:
    """(W,) number of the intervals ``[start, end]`` that overlap each window.

    An interval overlaps windows ``floor((start - t0) / width)`` to
    ``ceil((end - t0) / width) - 1``; a zero-length interval overlaps the window
    that holds it.
    """
    _, first, last = _interval_windows(win, start, end)
    diff = np.zeros(win.n + 1, dtype=np.int64)
    np.add.at(diff, first, 1)
    np.add.at(diff, last + 1, -1)
    return np.cumsum(diff[:win.n]).astype(np.int64)


def interval_seconds(win: Windows, start: FloatArray, end: FloatArray) -> FloatArray:
    """(W,) seconds of each window covered by the intervals ``[start, end]``.

    The cumulative covered time up to each window edge, summed over the
    intervals in their given order, then differenced between edges (so the
    result depends on the order only through rounding).
    """
    keep, _, _ = _interval_windows(win, start, end)
    edges = win.t0_s + win.width_s * np.arange(win.n + 1, dtype=np.float64)
    cum = np.zeros(win.n + 1)
    for s, e in zip(start[keep].tolist(), end[keep].tolist(), strict=True):
        cum += np.clip(edges - s, 0.0, e - s)
    return np.diff(cum)


def centre_labels(win: Windows, start: FloatArray, end: FloatArray,
                  locations: IntArray) -> IntArray:
    """(W,) location of the interval holding each window's centre, ``-1`` where none.

    Intervals are half-open ``[start, end)``, sorted by start; where they touch
    or overlap, the one that starts last holds the centre.
    """
    labels = np.full(win.n, NO_LABEL, dtype=np.int64)
    if start.size == 0:
        return labels
    c = win.centres
    k = np.searchsorted(start, c, side="right") - 1
    kk = np.maximum(k, 0)
    covered = (k >= 0) & (c < end[kk])
    labels[covered] = locations[kk[covered]]
    return labels


def weak_windows(win: Windows, start: FloatArray, end: FloatArray, locations: IntArray,
                 covers: Sequence[int]) -> tuple[IntArray, FloatArray]:
    """Label and active seconds per window of a weak sensor covering the location
    indices ``covers``, from its intervals ``[start, end]`` (each reporting
    ``locations[i]``): the covered location active longest in the window (the first
    of ``covers`` on a tie), ``-1`` where silent; the seconds summed over them."""
    if len(covers) == 1:
        counts, seconds = interval_counts(win, start, end), interval_seconds(win, start, end)
        return np.where(counts > 0, covers[0], NO_LABEL).astype(np.int64), seconds
    best = np.full(win.n, NO_LABEL, dtype=np.int64)
    best_s = np.full(win.n, -np.inf)
    total = np.zeros(win.n)
    for idx in covers:
        sel = locations == idx
        counts = interval_counts(win, start[sel], end[sel])
        seconds = interval_seconds(win, start[sel], end[sel])
        better = (counts > 0) & (seconds > best_s)
        best[better] = idx
        best_s[better] = seconds[better]
        total += seconds
    return best, total
