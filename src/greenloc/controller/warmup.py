"""Compile before serving: the live service's first play end must not stall its loop.

The HMM's kernels are compiled by numba on their first call (seconds to tens of
seconds with an empty cache, a fraction of a second from a warm one). A service that
compiled them at its first play end would hold every message meanwhile: the live
estimates stop and, on the wall clock, the devices seem to leave. :func:`warm_up` runs
the play end's own code (:func:`~greenloc.controller.sensing_step` in S1 and in S2, with
a correction) on a copy of the localiser and a synthetic play before the service
subscribes; nothing it computes is kept.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from greenloc.controller.mdp import S1, S2
from greenloc.controller.step import sensing_step
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import NO_LABEL, weak_evidence


def synthetic_play(localiser: AdaptiveLocaliser, play_windows: int
                   ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A play the model could have made: (T, M) RSS at the means of a walk through the
    locations (the unmodelled and every third reading missing) and its (T,) states."""
    means = localiser.model.means_
    n_states = means.shape[0]
    states = (np.arange(play_windows) * n_states // max(play_windows, 1)).astype(np.int64)
    rss = means[states].copy()
    rss[np.arange(play_windows) % 3 == 2, 0] = np.nan
    return rss, states


def warm_up(localiser: AdaptiveLocaliser, play_windows: int,
            weak_table: NDArray[np.float64] | None) -> float:
    """Run one S1 and one S2 play end on a copy of ``localiser`` (what a play end of the
    service runs: decoding, the update, the weak evidence, a correction); the seconds
    it took (the compilation, the first time in a process with a cold cache)."""
    start = time.perf_counter()
    probe = localiser.copy()
    rss, states = synthetic_play(probe, play_windows)
    labels = np.where(np.arange(states.shape[0]) % 2 == 0, states, NO_LABEL)
    weak = None if weak_table is None else weak_evidence(states, weak_table)
    corrected = np.full(states.shape[0], NO_LABEL, dtype=np.int64)
    corrected[:2] = states[:2]
    sensing_step(probe, rss, state=S1, action=S2, oracle_states=labels, weak_loglik=weak,
                 corrected_states=corrected)
    sensing_step(probe, rss, state=S2, action=S1, corrected_states=corrected)
    sensing_step(probe, rss, state=S2, action=S2)
    return time.perf_counter() - start
