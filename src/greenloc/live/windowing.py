"""From packets to windows and plays, online, with the recording format's rules.

The service cuts time into the windows a recording's reader would use: windows
of ``window_seconds`` from an origin on the window grid (the first reading's time
floored to a multiple of the window length), window ``k`` the half-open interval
``[origin + k w, origin + (k + 1) w)``, plays of ``play_windows`` windows. Per
window and access point the RSS is the mean of the readings; a hard oracle
labels every window one of its detections overlaps; a weak oracle the windows it
is active in, the location active longest winning (``docs/format.md``,
"Windowing"). The play's RSS sums are kept per window as the readings come, in
arrival order, so a play replayed in its recording's order gives the reader's
means exactly.

The live estimate is the localiser's :class:`~greenloc.localiser.OnlineEstimate` over
these windows (``[live] lag_windows``; lag 0: the filtering distribution ``P(state_t | RSS
of the play up to t)``), one window at a time (:class:`~greenloc.live.device.DeviceTrack`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.home.recording import combine_sensors
from greenloc.home.windows import Windows, interval_counts, weak_windows
from greenloc.live.messages import HardDetection, WeakState
from greenloc.observations import NO_LABEL, weak_evidence

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MERGE_TOL_S = 1e-6
"""Detections of one sensor that overlap by more than this are merged into one."""


def grid_origin(t_s: float, window_s: float) -> float:
    """The first window's start: ``t_s`` floored to a multiple of ``window_s``."""
    t0 = math.floor(t_s / window_s) * window_s
    if t0 > t_s:  # rounding of the division put t0 past t_s
        t0 -= window_s
    return float(t0)


@dataclass(frozen=True)
class PlayGrid:
    """Windows of ``window_s`` seconds from ``origin_s``, ``play_windows`` to a play."""

    origin_s: float
    window_s: float
    play_windows: int

    def window_of(self, t_s: float) -> int:
        """Global index of the window holding ``t_s``."""
        return math.floor((t_s - self.origin_s) / self.window_s)

    def window_start(self, k: int) -> float:
        """Start of global window ``k`` in seconds."""
        return self.origin_s + self.window_s * k

    def play_start(self, p: int) -> float:
        """Start of play ``p`` in seconds."""
        return self.window_start(p * self.play_windows)

    def play_windows_of(self, p: int) -> Windows:
        """The windows of play ``p``."""
        return Windows(t0_s=self.play_start(p), width_s=self.window_s, n=self.play_windows)


class RssSums:
    """Per-window RSS sums and counts of one device's open play."""

    def __init__(self, n_windows: int, n_aps: int) -> None:
        self.total = np.zeros((n_windows, n_aps))
        self.count = np.zeros((n_windows, n_aps), dtype=np.int64)
        self.n_packets = 0

    def add(self, window: int, ap: int, rss_dbm: float) -> None:
        """One reading in window ``window`` (of the play) at access point ``ap``."""
        self.total[window, ap] += rss_dbm
        self.count[window, ap] += 1
        self.n_packets += 1

    def window_mean(self, window: int) -> FloatArray:
        """(M,) mean RSS of one window, NaN where an AP heard nothing."""
        n = self.count[window]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, self.total[window] / n, np.nan)

    def means(self) -> FloatArray:
        """(W, M) mean RSS per window of the play, NaN where an AP heard nothing."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.count > 0, self.total / self.count, np.nan)

    def clear(self) -> None:
        """Empty for the next play."""
        self.total.fill(0.0)
        self.count.fill(0)
        self.n_packets = 0


WEAK_KEY = "weak"
"""The key of a level weak sensor's open interval (it has at most one)."""


@dataclass
class _Sensor:
    open: dict[str, tuple[float, int]] = field(default_factory=dict)
    closed: list[tuple[float, float, int]] = field(default_factory=list)
    level: bool | None = None
    """A momentary weak sensor's last state (None before its first)."""


class OracleTracker:
    """The detections of every oracle: open ones and those that may still matter.

    A hard oracle's detection runs from its start to its end (open until the end
    is known). A weak oracle's interval runs from ``on`` to ``off`` (or to an ``on``
    at another location); a momentary weak oracle's every change of state is an
    interval of its ``hold_s``. A detection still open when a play closes counts up
    to the play's end.

    Parameters
    ----------
    deployment : Deployment
        The oracles (and the location each hard oracle covers).
    """

    def __init__(self, deployment: Deployment) -> None:
        self.deployment = deployment
        self.sensors = [_Sensor() for _ in deployment.oracles]
        self._room = [deployment.locations.index(o.covers[0]) for o in deployment.oracles]
        self._hard = [k for k, o in enumerate(deployment.oracles) if o.is_hard]

    def hard(self, message: HardDetection) -> None:
        """Fold a hard oracle's detection in. A detection open in another hard oracle
        (an object that went from one camera zone to another) is closed there at the
        message's time (its end, for an end) and, still going, opened here from then."""
        key, moved = message.event_id, False
        for k in self._hard:
            if k != message.oracle and key in self.sensors[k].open:
                start, loc = self.sensors[k].open.pop(key)
                until = message.t if message.end_s is None else message.end_s
                self.sensors[k].closed.append((start, max(until, start), loc))
                moved = True
        if message.oracle is None:
            return
        room = self._room[message.oracle]
        if message.end_s is None:
            start = max(message.start_s, message.t) if moved else message.start_s
            self.open(message.oracle, key, start, room)
        else:
            self.close(message.oracle, key, message.start_s, message.end_s, room)

    def weak(self, message: WeakState) -> None:
        """Fold a weak oracle's state in."""
        sensor = self.sensors[message.oracle]
        if message.hold_s is not None:
            changed = sensor.level is not None and sensor.level != message.on
            sensor.level = message.on
            if changed:
                sensor.closed.append((message.t, message.t + message.hold_s,
                                      message.location))
            return
        current = sensor.open.get(WEAK_KEY)
        if current is not None and (not message.on or current[1] != message.location):
            self.close(message.oracle, WEAK_KEY, current[0], message.t, current[1])
            current = None
        if message.on and current is None:
            self.open(message.oracle, WEAK_KEY, message.t, message.location)

    def open(self, oracle: int, key: str, start_s: float, location: int) -> None:
        """A detection ``key`` of ``oracle`` running from ``start_s`` (kept if open)."""
        self.sensors[oracle].open.setdefault(key, (start_s, location))

    def close(self, oracle: int, key: str, start_s: float, end_s: float,
              location: int) -> None:
        """Detection ``key`` ended at ``end_s`` (started at ``start_s`` if never opened)."""
        sensor = self.sensors[oracle]
        start, loc = sensor.open.pop(key, (start_s, location))
        sensor.closed.append((start, max(end_s, start), loc))

    def intervals(self, oracle: int, end_s: float) -> tuple[FloatArray, FloatArray, IntArray]:
        """Start, end and location of the detections of ``oracle`` (open ones ending at
        ``end_s``), overlapping ones of one location merged, sorted by start."""
        sensor = self.sensors[oracle]
        rows = [*sensor.closed,
                *((s, max(end_s, s), loc) for s, loc in sensor.open.values())]
        merged: list[list[float]] = []
        for where in sorted({r[2] for r in rows}):
            current: list[float] | None = None
            for s, e, _ in sorted(r for r in rows if r[2] == where):
                if current is not None and s < current[1] - MERGE_TOL_S:
                    current[1] = max(current[1], e)
                    continue
                if current is not None:
                    merged.append(current)
                current = [s, e, where]
            if current is not None:
                merged.append(current)
        merged.sort()
        if not merged:
            return np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64)
        arr = np.array(merged, dtype=np.float64)
        return arr[:, 0], arr[:, 1], arr[:, 2].astype(np.int64)

    def prune(self, before_s: float) -> None:
        """Forget closed detections that ended before ``before_s``."""
        for sensor in self.sensors:
            sensor.closed = [r for r in sensor.closed if r[1] >= before_s]

    def snapshot(self) -> list[Any]:
        """The tracker as JSON-ready data."""
        return [[[[k, s, loc] for k, (s, loc) in sensor.open.items()],
                 [list(r) for r in sensor.closed], sensor.level] for sensor in self.sensors]

    def restore(self, data: list[Any]) -> None:
        """Back to a :meth:`snapshot` (or to one of the version before momentary
        sensors, whose level weak sensors were keyed ``pir``)."""
        if len(data) != len(self.sensors):
            raise GreenlocError("journal: the oracle snapshot does not match the deployment's "
                                "oracles; was the deployment changed? start with a new state "
                                "folder")
        for sensor, (opened, closed, *level) in zip(self.sensors, data, strict=True):
            sensor.open = {WEAK_KEY if k == "pir" else str(k): (float(s), int(loc))
                           for k, s, loc in opened}
            sensor.closed = [(float(s), float(e), int(loc)) for s, e, loc in closed]
            sensor.level = None if not level or level[0] is None else bool(level[0])


@dataclass(frozen=True)
class PlayData:
    """One play as the localiser takes it."""

    start_s: float
    end_s: float
    window_starts: FloatArray
    rss_dbm: FloatArray
    oracle_states: IntArray
    weak_states: IntArray
    weak_loglik: FloatArray | None
    n_packets: int


def assemble_play(deployment: Deployment, grid: PlayGrid, play: int, sums: RssSums,
                  tracker: OracleTracker, weak_table: FloatArray | None) -> PlayData:
    """Play ``play`` from the RSS sums and the detections, by the recording reader's rules.

    Hard oracles: each labels with its location every window one of its
    detections overlaps; cameras disagreeing in a window are settled by their
    number of detections there. Weak oracles: the location active longest in the
    window. Both combined by :func:`greenloc.home.recording.combine_sensors`, the
    rule a recording's reader uses.
    """
    win = grid.play_windows_of(play)
    oracle_labels: dict[str, IntArray] = {}
    oracle_frames: dict[str, IntArray] = {}
    weak_labels: dict[str, IntArray] = {}
    weak_active: dict[str, FloatArray] = {}
    for k, o in enumerate(deployment.oracles):
        start, end, loc = tracker.intervals(k, win.end_s)
        if o.is_hard:
            counts = interval_counts(win, start, end)
            room = deployment.locations.index(o.covers[0])
            oracle_labels[o.name] = np.where(counts > 0, room, NO_LABEL).astype(np.int64)
            oracle_frames[o.name] = counts
        else:
            weak_labels[o.name], weak_active[o.name] = weak_windows(
                win, start, end, loc, [deployment.locations.index(c) for c in o.covers])
    rss = sums.means()
    weak_states = combine_sensors(weak_labels, weak_active, win.n)
    weak = None if weak_table is None else weak_evidence(weak_states, weak_table)
    return PlayData(start_s=win.t0_s, end_s=win.end_s, window_starts=win.starts, rss_dbm=rss,
                    oracle_states=combine_sensors(oracle_labels, oracle_frames, win.n),
                    weak_states=weak_states, weak_loglik=weak, n_packets=sums.n_packets)
