"""The adaptive update's state: the reference, the statistics accumulated from the
oracle evidence and the gate's score, as the named arrays of the localiser's state
file (:meth:`~greenloc.reestimate.AdaptiveUpdate.get_state`), read back exactly."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM

FloatArray = NDArray[np.float64]

_STAT_KEYS = ("mass", "sum", "sumsq", "moves")
_REF_KEYS = ("ref_startprob", "ref_transmat", "ref_means", "ref_stds", "ref_options")
_STATE_KEYS = frozenset(_STAT_KEYS + _REF_KEYS)
_HEAR_KEY = "ref_hearprob"
"""The reference's hearing probabilities: in the state when it has them
(``missing="hear"``), ``ref_options`` then holding its ``hear_prior`` too."""
_GATE_KEY = "gate_score"
"""The gate's summed score difference, in the state (a state written before the gate
existed loads with 0)."""
HEAR_STATS = ("heard", "listened")
"""The hearing counts, in the state beside ``ref_hearprob``; a state written before
they were kept loads with zero counts (the hearing probabilities were not learned
then: the reference's, as zero counts give)."""


def empty_stats(ref: GaussianHMM) -> dict[str, FloatArray]:
    """Zero statistics for the reference (the hearing counts if it has hearing)."""
    n_states, n_aps = ref.n_states, ref.n_aps
    keys = ("mass", "sum", "sumsq") + (HEAR_STATS if ref.hearing is not None else ())
    stats = {key: np.zeros((n_states, n_aps)) for key in keys}
    stats["moves"] = np.zeros((n_states, n_states))
    return stats


def state_arrays(ref: GaussianHMM, stats: Mapping[str, FloatArray],
                 gate_score: float) -> dict[str, NDArray[Any]]:
    """The state file's arrays: copies of ``stats`` (zeros when empty), the reference
    and the gate's score."""
    state = {k: v.copy() for k, v in stats.items()} if stats else empty_stats(ref)
    state.update({
        "ref_startprob": ref.startprob_.copy(), "ref_transmat": ref.transmat_.copy(),
        "ref_means": ref.means_.copy(), "ref_stds": ref.stds_.copy(),
        "ref_options": np.array([ref.min_std_db, ref.smoothing, ref.min_samples],
                                dtype=np.float64)})
    if ref.hearing is not None:
        state[_HEAR_KEY] = ref.hearing.copy()
        state["ref_options"] = np.append(state["ref_options"], ref.hear_prior)
    state[_GATE_KEY] = np.array([gate_score])
    return state


def read_state(state: Mapping[str, NDArray[Any]]
               ) -> tuple[GaussianHMM, dict[str, FloatArray], float]:
    """The reference, the statistics and the gate's score of a non-empty state written
    by :func:`state_arrays` (or before the gate and the hearing counts existed)."""
    gate = np.asarray(state.get(_GATE_KEY, np.zeros(1)), dtype=np.float64)
    if gate.shape != (1,) or not np.isfinite(gate).all():
        raise GreenlocError(f"state[{_GATE_KEY!r}] must be one finite number")
    state = {k: v for k, v in state.items() if k != _GATE_KEY}
    hearing = _HEAR_KEY in state
    counts = [k for k in HEAR_STATS if k in state]
    if set(state) - {_HEAR_KEY, *HEAR_STATS} != _STATE_KEYS or \
            (counts and (not hearing or len(counts) != len(HEAR_STATS))):
        raise GreenlocError(
            f"an adaptive-update state holds {sorted(_STATE_KEYS)} (and {_HEAR_KEY} for a "
            f"reference with hearing, with {' and '.join(HEAR_STATS)} once it is "
            f"learned), got {sorted(state)}")
    ref = _reference(state, hearing)
    return ref, _statistics(state, ref, hearing, bool(counts)), float(gate[0])


def _reference(state: Mapping[str, NDArray[Any]], hearing: bool) -> GaussianHMM:
    """The reference model of a state."""
    opts = np.asarray(state["ref_options"], dtype=np.float64)
    n_opts = 4 if hearing else 3
    if opts.shape != (n_opts,):
        raise GreenlocError(f"ref_options must hold {n_opts} numbers, got shape "
                            f"{opts.shape}")
    extra = {"hear_prior": float(opts[3])} if hearing else {}
    return GaussianHMM.from_params(state["ref_startprob"], state["ref_transmat"],
                                   state["ref_means"], state["ref_stds"],
                                   hearprob=state.get(_HEAR_KEY),
                                   min_std_db=float(opts[0]), smoothing=float(opts[1]),
                                   min_samples=int(opts[2]), **extra)


def _statistics(state: Mapping[str, NDArray[Any]], ref: GaussianHMM, hearing: bool,
                counts: bool) -> dict[str, FloatArray]:
    """The accumulated statistics of a state, checked against its reference (zero
    hearing counts for a state written before they were kept)."""
    n, m = ref.n_states, ref.n_aps
    shapes = {"mass": (n, m), "sum": (n, m), "sumsq": (n, m), "moves": (n, n)}
    if counts:
        shapes.update({key: (n, m) for key in HEAR_STATS})
    stats = {}
    for key, shape in shapes.items():
        value = np.array(state[key], dtype=np.float64)
        if value.shape != shape or not np.all(np.isfinite(value)):
            raise GreenlocError(f"state[{key!r}] must be a finite {shape} array")
        stats[key] = value
    if hearing and not counts:
        stats.update({key: np.zeros((n, m)) for key in HEAR_STATS})
    if any((stats[key] < 0).any() for key in ("mass", "moves", *HEAR_STATS)
           if key in stats):
        raise GreenlocError("state['mass'], state['moves'] and the hearing counts must be "
                            ">= 0")
    if hearing and (stats["heard"] > stats["listened"] * (1 + 1e-9) + 1e-12).any():
        raise GreenlocError("state['heard'] must not exceed state['listened']")
    return stats
