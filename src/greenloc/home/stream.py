"""A test stream of recorded sequences, cut into plays: a :class:`PlaySource`.

The validation protocol (paper section 5) runs the sensing controller over test
sequences laid end to end in some order. Each sequence is cut into plays of
``play_windows`` windows on its own and the play lists are concatenated, so that
**no play spans two sequences**: every play is one forward-backward pass of the
HMM, and the model never chains the last window of one recording to the first
window of the next (two recordings are two separate visits to the house).

The rest of a sequence after its last full play becomes a play of its own when it
holds at least half a play; a shorter rest is appended to the sequence's last
play (so plays are between ``play_windows`` and ``1.5 * play_windows`` windows
long, and a sequence shorter than a play is one play).

:class:`StreamSequence` keeps only what the stream needs from a
:class:`~greenloc.home.recording.Recording` (RSS, ground truth, combined camera and
weak-sensor locations, the user's corrections), small enough to send to worker
processes with every task. The corrections travel apart from the cameras' labels:
each play hands them to the localiser as their own input
(:attr:`greenloc.observations.Play.corrected_states`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.home.recording import Recording
from greenloc.observations import NO_LABEL, Play, weak_evidence

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class StreamSequence:
    """One recorded sequence as the stream uses it (plain arrays).

    Attributes
    ----------
    name : str
        Sequence name (``"00006"``).
    rss_dbm : ndarray (W, M)
        RSS per window and AP, NaN where not heard.
    labels : ndarray (W,)
        Ground truth per window (scoring only), -1 where unlabelled.
    oracle_states : ndarray (W,)
        Room seen by a hard oracle (camera) per window, -1 where none.
    weak_states : ndarray (W,)
        Location of the weak sensor active longest per window, -1 where silent.
    window_s : float
        Window length in seconds.
    corrections : ndarray (W,) or None
        Location a user's correction gives each window (``corrections.csv``), -1
        where none; None: no correction.
    """

    name: str
    rss_dbm: FloatArray
    labels: IntArray
    oracle_states: IntArray
    weak_states: IntArray
    window_s: float = 1.0
    corrections: IntArray | None = None

    def __post_init__(self) -> None:
        w = self.rss_dbm.shape[0]
        if self.rss_dbm.ndim != 2 or w < 1:
            raise GreenlocError(f"sequence {self.name!r}: rss_dbm must be (W, M) with W >= 1")
        for what in ("labels", "oracle_states", "weak_states", "corrections"):
            arr = getattr(self, what)
            if arr is not None and arr.shape != (w,):
                raise GreenlocError(f"sequence {self.name!r}: {what} must have shape ({w},)")

    @classmethod
    def from_recording(cls, recording: Recording) -> StreamSequence:
        """The stream's view of a recording (hard and weak oracles combined per window,
        the corrections apart, None when it has none)."""
        corrected = recording.corrections
        return cls(name=recording.name, rss_dbm=recording.rss_dbm.copy(),
                   labels=recording.labels.copy(), oracle_states=recording.oracle_states(),
                   weak_states=recording.weak_states(), window_s=recording.window_s,
                   corrections=corrected.copy() if (corrected != NO_LABEL).any() else None)

    @property
    def n_windows(self) -> int:
        """Number of windows W."""
        return int(self.rss_dbm.shape[0])


def cut_plays(n_windows: int, play_windows: int) -> list[tuple[int, int]]:
    """Window ranges ``(start, stop)`` of the plays of one sequence (see the module doc)."""
    if n_windows < 1:
        raise GreenlocError(f"a sequence needs at least one window, got {n_windows}")
    if play_windows < 1:
        raise GreenlocError(f"a play needs at least one window, got {play_windows}")
    starts = list(range(0, n_windows, play_windows))
    spans = [(s, min(s + play_windows, n_windows)) for s in starts]
    if len(spans) > 1 and 2 * (spans[-1][1] - spans[-1][0]) < play_windows:
        last = spans.pop()
        spans[-1] = (spans[-1][0], last[1])
    return spans


@dataclass(frozen=True)
class PlayInfo:
    """Where a play of the stream comes from."""

    sequence: str
    start: int
    stop: int
    fraction: float
    """Share of the stream's windows processed once this play is done, in (0, 1]."""
    position: int = 0
    """Place of the play's sequence in the stream (0: the first sequence)."""


class SequenceStream:
    """Test sequences in a given order, cut into plays: a :class:`PlaySource`.

    Parameters
    ----------
    sequences : sequence of StreamSequence
        The test sequences in stream order.
    play_windows : int
        Windows per play (60 = 60 s at 1 s windows).
    state_coords_m : ndarray (N, D)
        Coordinates of each state (the house's room centroids).
    weak_table : ndarray (N, N), optional
        Weak evidence of the weak sensors: row r is the log-likelihood of each
        true state when a weak sensor reports location r
        (:func:`greenloc.observations.symmetric_weak_table`, or
        :func:`greenloc.observations.fit_weak_table` on training data). None: no weak
        evidence in the plays.

    ``play(i)`` is deterministic and cached: every policy sees the same plays.
    """

    def __init__(self, sequences: Sequence[StreamSequence], play_windows: int,
                 state_coords_m: FloatArray, weak_table: FloatArray | None = None) -> None:
        if not sequences:
            raise GreenlocError("the test stream needs at least one sequence")
        coords = np.asarray(state_coords_m, dtype=np.float64)
        if coords.ndim != 2 or coords.shape[0] < 1:
            raise GreenlocError(f"state_coords_m must be (N, D), got {coords.shape}")
        n = coords.shape[0]
        if weak_table is not None:
            weak_table = np.asarray(weak_table, dtype=np.float64)
            if weak_table.shape != (n, n) or np.isnan(weak_table).any():
                raise GreenlocError(f"weak_table must be an ({n}, {n}) array of log-likelihoods")
        n_aps = sequences[0].rss_dbm.shape[1]
        for s in sequences:
            if s.rss_dbm.shape[1] != n_aps:
                raise GreenlocError(f"sequence {s.name!r} has {s.rss_dbm.shape[1]} APs, "
                                    f"sequence {sequences[0].name!r} {n_aps}")
        self.sequences = tuple(sequences)
        self.play_windows = int(play_windows)
        self._coords = coords
        self._weak = weak_table
        spans = [(i, a, b) for i, s in enumerate(self.sequences)
                 for a, b in cut_plays(s.n_windows, self.play_windows)]
        total = sum(s.n_windows for s in self.sequences)
        done = np.cumsum([b - a for _, a, b in spans])
        self._spans = spans
        self.infos = tuple(PlayInfo(self.sequences[i].name, a, b, float(d / total), i)
                           for (i, a, b), d in zip(spans, done, strict=True))
        self._cache: dict[int, Play] = {}

    # ------------------------------------------------------------ PlaySource
    @property
    def state_coords_m(self) -> FloatArray:
        """Room centroids (N, D) in metres."""
        return self._coords

    @property
    def n_plays(self) -> int:
        """Number of plays in the stream."""
        return len(self._spans)

    def play(self, index: int) -> Play:
        """Play ``index`` of the stream (0-based)."""
        if not 0 <= index < len(self._spans):
            raise GreenlocError(f"play {index} is outside the stream (0..{len(self._spans) - 1})")
        cached = self._cache.get(index)
        if cached is None:
            i, a, b = self._spans[index]
            s = self.sequences[i]
            weak = None if self._weak is None else weak_evidence(s.weak_states[a:b], self._weak)
            fixes = None if s.corrections is None else s.corrections[a:b]
            cached = Play(rss_dbm=s.rss_dbm[a:b], true_states=s.labels[a:b],
                          oracle_states=s.oracle_states[a:b], weak_loglik=weak,
                          step_s=s.window_s, corrected_states=fixes)
            self._cache[index] = cached
        return cached
