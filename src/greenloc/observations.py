"""The observation structures that every data source produces.

A simulator (:mod:`greenloc.sim`) and recorded data (:mod:`greenloc.home`, the SPHERE
data of :mod:`greenloc.datasets`) both hand out :class:`Play` objects through a
:class:`PlaySource`, so that the localiser, the controller and the experiments never
know where the data came from. Sources yield plays and geometry only: the models a
deployment starts from are passed where they are used. The weak-sensor observation model lives here
too: a table of log-likelihoods of each location given the location a weak
sensor (a motion sensor, a door contact, ...) reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.geometry import NO_LABEL


@dataclass(frozen=True)
class Play:
    """One play of Algorithm 1: a stretch of T steps of observations.

    Attributes
    ----------
    rss_dbm : ndarray (T, M)
        RSS per step and AP in dBm, NaN where the AP heard nothing.
    true_states : ndarray (T,) of int
        Ground-truth state per step (for scoring only, never for learning),
        ``NO_LABEL`` where unknown.
    oracle_states : ndarray (T,) of int
        State reported by a reliable oracle (camera, oracle cell) at each step,
        ``NO_LABEL`` where no oracle saw the person. Available only in S1.
    weak_loglik : ndarray (T, N) or None
        Log-likelihood of each state from the weak sensors, 0 where silent; used
        for re-estimation only, never for inference.
    step_s : float
        Duration of one step in seconds (energy accounting).
    corrected_states : ndarray (T,) of int or None
        Location a user's correction gives each step, ``NO_LABEL`` where none
        (learned in S1 and in S2: :meth:`greenloc.localiser.AdaptiveLocaliser.process`);
        None: no correction.
    """

    rss_dbm: NDArray[np.float64]
    true_states: NDArray[np.int64]
    oracle_states: NDArray[np.int64]
    weak_loglik: NDArray[np.float64] | None = None
    step_s: float = 1.0
    corrected_states: NDArray[np.int64] | None = None

    def __post_init__(self) -> None:
        t = self.rss_dbm.shape[0]
        if self.rss_dbm.ndim != 2 or t < 1:
            raise GreenlocError(
                f"Play.rss_dbm must be (T, M) with T >= 1, got {self.rss_dbm.shape}")
        for name in ("true_states", "oracle_states", "corrected_states"):
            arr = getattr(self, name)
            if arr is not None and arr.shape != (t,):
                raise GreenlocError(f"Play.{name} must have shape ({t},), got {arr.shape}")
        if self.weak_loglik is not None and self.weak_loglik.shape[0] != t:
            raise GreenlocError(
                f"Play.weak_loglik must have {t} rows, got shape {self.weak_loglik.shape}")

    @property
    def n_steps(self) -> int:
        """Number of steps T."""
        return int(self.rss_dbm.shape[0])

    @property
    def has_oracle(self) -> bool:
        """Whether any step carries a hard oracle label."""
        return bool((self.oracle_states != NO_LABEL).any())


def with_corrections(oracle_states: ArrayLike, corrected_states: ArrayLike
                     ) -> NDArray[np.int64]:
    """(T,) the hard labels of each step: a user's correction where it gives one (it wins
    over the cameras), else the hard oracles' label; ``NO_LABEL`` where neither."""
    corrected = np.asarray(corrected_states, dtype=np.int64)
    return np.where(corrected != NO_LABEL, corrected,
                    np.asarray(oracle_states, dtype=np.int64)).astype(np.int64)


def hard_evidence(oracle_states: NDArray[np.int64], n_states: int) -> NDArray[np.float64]:
    """Evidence (T, N) that pins each labelled step to its state (0 there, -inf elsewhere).

    Unlabelled steps carry no evidence (a row of zeros).
    """
    t = oracle_states.shape[0]
    ev = np.zeros((t, n_states))
    labelled = oracle_states != NO_LABEL
    ev[labelled] = -np.inf
    ev[np.flatnonzero(labelled), oracle_states[labelled]] = 0.0
    return ev


class PlaySource(Protocol):
    """A deployment that hands out plays: a simulator or a recorded dataset.

    ``play(index)`` must be deterministic (the same play for the same index), so
    that runs with different controllers see the same data (common random numbers).
    """

    @property
    def state_coords_m(self) -> NDArray[np.float64]:
        """Coordinates of each state's centre in metres, shape (N, D)."""
        ...

    @property
    def n_plays(self) -> int | None:
        """How many plays there are (None: as many as asked for)."""
        ...

    def play(self, index: int) -> Play:
        """The play number ``index`` (0-based)."""
        ...


# ------------------------------------------------------------------ weak sensors


def symmetric_weak_table(n_states: int, hit_prob: float) -> NDArray[np.float64]:
    """(N, N) weak log-likelihoods of a symmetric sensor: row r (the sensor reports r)
    is log p for state r and log((1 - p) / (N - 1)) for every other state."""
    if not 0.0 < hit_prob < 1.0 or n_states < 2:
        raise GreenlocError(f"the weak sensor's hit probability must be in (0, 1), "
                            f"got {hit_prob!r}")
    table = np.full((n_states, n_states), np.log((1.0 - hit_prob) / (n_states - 1)))
    np.fill_diagonal(table, np.log(hit_prob))
    return table


def fit_weak_table(weak_states: Sequence[NDArray[np.int64]],
                   labels: Sequence[NDArray[np.int64]], n_states: int,
                   smoothing: float = 1.0) -> NDArray[np.float64]:
    """(N, N) log P(weak sensor reports r | person in j), row r, from labelled data.

    Counts of (reported location, labelled location) over the steps where a weak
    sensor fired and a label exists, plus ``smoothing`` per cell, normalised over r
    for each j. A location never visited gets a uniform column.
    """
    if not smoothing > 0:
        raise GreenlocError(f"smoothing must be positive, got {smoothing!r}")
    counts = np.full((n_states, n_states), float(smoothing))
    for reported, truth in zip(weak_states, labels, strict=True):
        ok = (reported != NO_LABEL) & (truth != NO_LABEL)
        np.add.at(counts, (reported[ok], truth[ok]), 1.0)
    return np.log(counts / counts.sum(axis=0, keepdims=True))


def weak_evidence(weak_states: NDArray[np.int64], table: NDArray[np.float64]
                  ) -> NDArray[np.float64]:
    """(T, N) evidence of a weak sensor's reports (T,): row ``table[r]`` where it
    reports r, zeros where it is silent."""
    evidence = np.zeros((weak_states.shape[0], table.shape[1]))
    on = weak_states != NO_LABEL
    evidence[on] = table[weak_states[on]]
    return evidence
