"""A location before any model: the deployment's geometry, the weak sensors and the
oracles, one window at a time.

:class:`PriorFilter` is the bootstrap's live estimate (``greenloc serve`` without
``--model``). A window in which a hard oracle or a user's correction places the person
is that location (``"oracle"``) and the filter restarts from it; any other window is
the forward filter of an HMM built from the deployment alone (``"prior"``):

* **Moves**: the person stays with probability ``exp(-w / STAY_SECONDS)`` per window
  of ``w`` seconds, else moves to another location with a weight ``1 / (1 + d)``, ``d``
  the distance in metres between the locations' coordinates (a floor apart is metres
  apart in ``z``).
* **RSS**, for the access points with a position: the log-distance path loss
  ``rss = P - 10 n log10(max(d, 1 m))`` with ``n = PATH_LOSS_EXPONENT`` and the same
  unknown ``P`` for every AP (it cancels: the window's RSS and the prediction are
  compared about their means over the APs heard), Gaussian with ``SPREAD_DB``. An AP
  without a position, or a window with fewer than two of them heard, says nothing.
* **Weak sensors**: a motion sensor's or a door's report weighs each location by the
  weak sensors' table (the symmetric sensor of :data:`WEAK_HIT_PROB`, or ``[live]
  pir_hit_prob``'s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.localiser.fitting import log_distances
from greenloc.observations import NO_LABEL

FloatArray = NDArray[np.float64]

PATH_LOSS_EXPONENT = 3.0
"""``n`` of the log-distance path loss (indoor figures are 1.6 to 3.5)."""
SPREAD_DB = 3.0
"""Standard deviation of a window's mean RSS about the path loss, dB."""
STAY_SECONDS = 20.0
"""Expected stay at one location, seconds."""
WEAK_HIT_PROB = 0.95
"""The weak sensors' hit probability of the prior's table (``[live] pir_hit_prob``
overrides it). The four figures are the best of those ``benchmarks/bench_prior.py``
measures (``docs/live.md``): on SPHERE 88.1 % of the labelled windows right, against
88.2 % for the last room a camera or a motion sensor reported; on the example, whose
APs have positions, 67.6 % against 47.1 %, and 50.1 % for the room nearest the
loudest AP."""

ORACLE, PRIOR = "oracle", "prior"
"""Where an estimate comes from (the location message's ``source``)."""


def move_matrix(coords_m: ArrayLike, window_s: float,
                stay_s: float = STAY_SECONDS) -> FloatArray:
    """(N, N) row-stochastic transitions: stay ``exp(-window_s / stay_s)``, the rest
    spread over the other locations by ``1 / (1 + distance)``."""
    coords = np.asarray(coords_m, dtype=np.float64)
    n = coords.shape[0]
    if n == 1:
        return np.ones((1, 1))
    stay = math.exp(-window_s / stay_s)
    dist = np.linalg.norm(coords[:, None, :] - coords[None, :, :], axis=2)
    weight = 1.0 / (1.0 + dist)
    np.fill_diagonal(weight, 0.0)
    moves = (1.0 - stay) * weight / weight.sum(axis=1, keepdims=True)
    np.fill_diagonal(moves, stay)
    return moves


class PriorFilter:
    """The forward filter of the geometry's HMM, reset to an oracle's location where one
    reports the person.

    Parameters
    ----------
    coords_m : array (N, 3)
        The locations' coordinates.
    ap_positions_m : sequence of (3 floats or None)
        Each AP's position (None: unknown).
    window_s : float
        Window length.
    weak_table : ndarray (N, N) or None
        Weak sensors' log-likelihoods, row r where a sensor reports r (None: not used).
    """

    def __init__(self, coords_m: ArrayLike, ap_positions_m: Sequence[Sequence[float] | None],
                 window_s: float, weak_table: FloatArray | None = None) -> None:
        coords = np.asarray(coords_m, dtype=np.float64)
        self.n_states = coords.shape[0]
        self.transmat = move_matrix(coords, window_s)
        self.predicted_dbm = -PATH_LOSS_EXPONENT * log_distances(coords, ap_positions_m)
        """(N, M) the path loss without its constant (NaN for an AP without position)."""
        self.weak_table = weak_table
        self.alpha = np.full(self.n_states, 1.0 / self.n_states)

    def reset(self) -> None:
        """Back to no knowledge (every location alike)."""
        self.alpha = np.full(self.n_states, 1.0 / self.n_states)

    def rss_loglik(self, rss_dbm: FloatArray) -> FloatArray:
        """(N,) log-likelihood of a window's mean RSS (M,) per location (zeros where it
        says nothing)."""
        use = ~np.isnan(rss_dbm) & ~np.isnan(self.predicted_dbm[0])
        if use.sum() < 2:
            return np.zeros(self.n_states)
        seen = rss_dbm[use] - rss_dbm[use].mean()
        pred = self.predicted_dbm[:, use]
        pred = pred - pred.mean(axis=1, keepdims=True)
        return np.asarray(-0.5 * (((seen[None, :] - pred) / SPREAD_DB) ** 2).sum(axis=1))

    def step(self, rss_dbm: FloatArray, weak_state: int, known: int
             ) -> tuple[int, float, FloatArray, str]:
        """One window: its mean RSS (M,), its weak sensors' state and the location an
        oracle or a correction gives (``NO_LABEL``: none). Returns the most probable
        location, its probability, the distribution and the source (:data:`ORACLE` or
        :data:`PRIOR`)."""
        if known != NO_LABEL:
            self.alpha = np.zeros(self.n_states)
            self.alpha[known] = 1.0
            return known, 1.0, self.alpha.copy(), ORACLE
        loglik = self.rss_loglik(rss_dbm)
        if self.weak_table is not None and weak_state != NO_LABEL:
            loglik = loglik + self.weak_table[weak_state]
        post = (self.alpha @ self.transmat) * np.exp(loglik - loglik.max())
        total = post.sum()
        self.alpha = post / total if total > 0 and np.isfinite(total) else \
            np.full(self.n_states, 1.0 / self.n_states)
        best = int(np.argmax(self.alpha))
        return best, float(self.alpha[best]), self.alpha.copy(), PRIOR
