"""The tracking core: devices, windows and plays, online, over the generic messages.

:class:`Tracking` takes each checked message, folds it into the open windows and
plays of its devices, and moves time: when the clock passes a window's end every
device's live estimate is made, when it passes a play's end every device's play
is processed (localiser, reward, controller: :class:`~greenloc.live.playends.PlayEnds`).
It knows no topic, no payload and no file: what it produces goes to a
:class:`~greenloc.live.sink.Sink` (the engine's publishers, logs, checkpoints and
journal).
"""

from __future__ import annotations

from typing import Any

from numpy.typing import NDArray

from greenloc.controller import ControllerSettings
from greenloc.home.deployment import Deployment
from greenloc.live.device import DeviceTrack
from greenloc.live.messages import (
    Clock,
    ClockTick,
    HardDetection,
    Message,
    Reject,
    RssReading,
    WeakState,
)
from greenloc.live.playends import PlayEnds
from greenloc.live.sink import Sink
from greenloc.live.windowing import OracleTracker, PlayGrid, grid_origin
from greenloc.localiser import AdaptiveLocaliser


def _source(message: Message) -> str:
    """The source whose messages must come in time order."""
    if isinstance(message, RssReading):
        return f"r/{message.device}/{message.node}"
    if isinstance(message, HardDetection | WeakState):
        return f"o/{message.oracle}"
    return "t"


class TimeRules:
    """The rules on the messages' time: each source's in order, no jump of the payload
    clock, none in a play already applied; and the service's clock.

    Parameters
    ----------
    clock : {"wall", "payload"}
        Where the messages' time comes from.
    max_jump_s : float
        Payload clock: the largest step ahead accepted.
    """

    def __init__(self, clock: Clock, max_jump_s: float) -> None:
        self.clock: Clock = clock
        self.max_jump_s = max_jump_s
        self.clock_s: float | None = None
        self.last_t: dict[str, float] = {}

    def check(self, message: Message, play: int | None, applied: int | None) -> None:
        """Refuse ``message`` (of play ``play``, when it has one, where plays before
        ``applied`` are applied) if it breaks a rule; its source's time moves on."""
        t = message.t
        source = _source(message)
        device = message.device if isinstance(message, RssReading) else None
        last = self.last_t.get(source)
        if last is not None and t < last:
            raise Reject("time_backwards", f"{t} after {last} from {source}", device)
        self.check_jump(t, device)
        if play is not None and applied is not None and play < applied:
            raise Reject("already_applied", f"time {t} is in play {play}, which is applied",
                         device)
        self.last_t[source] = t

    def check_jump(self, t: float, device: str | None) -> None:
        """Refuse a time too far ahead of the payload clock (``max_jump_s``)."""
        if self.clock == "payload" and self.clock_s is not None \
                and t > self.clock_s + self.max_jump_s:
            raise Reject("time_jump", f"{t} is {t - self.clock_s:.0f} s ahead of the clock "
                         f"(max_clock_jump_seconds {self.max_jump_s:g})", device)

    def move(self, now_s: float) -> None:
        """The clock is at ``now_s`` (it never goes back)."""
        if self.clock_s is None or now_s > self.clock_s:
            self.clock_s = now_s

    def snapshot(self) -> dict[str, Any]:
        """The clock and the sources' times as JSON-ready data."""
        return {"clock": self.clock_s, "last_t": self.last_t}

    def restore(self, doc: dict[str, Any]) -> None:
        """Back to a :meth:`snapshot` (the sources of the version before generic oracles,
        ``c/`` and ``p/``, read as ``o/``)."""
        self.clock_s = doc["clock"]
        self.last_t = {("o/" + k[2:] if k[:2] in ("c/", "p/") else str(k)): float(v)
                       for k, v in doc["last_t"].items()}


class Tracking:
    """Every device's open windows and plays, and the oracles' detections.

    Parameters
    ----------
    deployment : Deployment
        Locations, access points, oracles, timing.
    initial : AdaptiveLocaliser
        The localiser a new device starts from (copied).
    settings : ControllerSettings
        How a new device's controller is built.
    weak_table : ndarray (N, N) or None
        The weak sensors' evidence model; None: no weak evidence.
    clock : {"wall", "payload"}
        Where the messages' time comes from.
    max_jump_s : float
        Payload clock: the largest step ahead accepted.
    sink : Sink
        Takes the results.
    always_on : set of str
        Oracles that are never switched (``[live] exclude``): their energy is booked as
        always on.
    """

    def __init__(self, deployment: Deployment, initial: AdaptiveLocaliser,
                 settings: ControllerSettings, weak_table: NDArray[Any] | None, clock: Clock,
                 max_jump_s: float, sink: Sink,
                 always_on: frozenset[str] = frozenset()) -> None:
        self.deployment = deployment
        self.initial = initial
        self.settings = settings
        self.weak_table = weak_table
        self.times = TimeRules(clock, max_jump_s)
        self.sink = sink
        self.ends = PlayEnds(deployment, sink, always_on)
        self.window_s = deployment.timing.window_seconds
        self.play_windows = deployment.timing.play_windows
        self.oracles = OracleTracker(deployment)
        self.tracks: dict[str, DeviceTrack] = {}
        self.grid: PlayGrid | None = None
        self.next_window = 0
        self.defer_plays = False
        """Leave the processing of ended plays to :meth:`process_due` (the service loop
        calls it outside the network's callbacks, so the estimates go out first)."""
        self.lag_windows = 0
        """The live estimates' fixed lag (``[live] lag_windows``)."""

    # ------------------------------------------------------------ state
    def header(self) -> dict[str, Any]:
        """The state a journal segment starts from."""
        return {"window": self.next_window, **self.times.snapshot(),
                "tracker": self.oracles.snapshot()}

    def restore(self, header: dict[str, Any]) -> list[tuple[str, int, int]]:
        """Back to a :meth:`header`; the devices whose checkpoint is older than it go on
        from its play (the messages of the plays between are gone): (device, first play
        lost, play it goes on from) for each."""
        self.next_window = max(self.next_window, int(header["window"]))
        self.times.restore(header)
        self.oracles.restore(header["tracker"])
        play, skipped = self.open_play, []
        for track in self.tracks.values():
            if track.open_play < play:
                skipped.append((track.device, track.open_play, play))
                track.skip_to(play)
        return skipped

    def resume(self, origin_s: float | None, tracks: list[DeviceTrack]) -> None:
        """The grid and the devices of a state folder."""
        if origin_s is not None:
            self.grid = PlayGrid(origin_s, self.window_s, self.play_windows)
        self.tracks = {t.device: t for t in tracks}
        if tracks:
            self.next_window = min(t.next_play for t in tracks) * self.play_windows

    @property
    def open_play(self) -> int:
        """The play the clock is in."""
        return self.next_window // self.play_windows

    # ------------------------------------------------------------ messages
    def clock_to(self, message: Message) -> None:
        """Time passes up to the message: windows and plays that ended close first, so a
        message that opens a play is journaled in that play's segment."""
        if self.grid is None and isinstance(message, RssReading | ClockTick):
            origin = grid_origin(message.t, self.window_s)
            self.grid = PlayGrid(origin, self.window_s, self.play_windows)
            self.next_window = 0
            self.sink.grid_started(origin)
        self.advance(message.t)

    def ingest(self, message: Message) -> None:
        """Fold the message into the open play of its device, or the oracles'."""
        if isinstance(message, RssReading):
            track = self.tracks.get(message.device)
            if track is None:
                track = self._new_track(message.device)
            elif track.away:
                track.away = False
                self.sink.device_returned(message.device)
            assert self.grid is not None
            window = self.grid.window_of(message.t) - track.open_play * self.play_windows
            track.sums.add(window, message.ap, message.rss_dbm)
        elif isinstance(message, HardDetection):
            self.oracles.hard(message)
        elif isinstance(message, WeakState):
            self.oracles.weak(message)

    def _new_track(self, device: str) -> DeviceTrack:
        play = self.open_play
        track = DeviceTrack.new(device, self.initial, self.settings, play, self.play_windows,
                                len(self.deployment.ap_names))
        self.tracks[device] = track
        self.sink.device_added(device, play)
        return track

    # ------------------------------------------------------------ the clock
    def advance(self, now_s: float) -> None:
        """Move the clock to ``now_s``: close every window (and play) that ended."""
        self.times.move(now_s)
        if self.grid is None:
            return
        current = self.grid.window_of(now_s)
        if self.tracks and current >= (self.open_play + 2) * self.play_windows:
            self._jump(current)
        while self.next_window < current:
            if not self.tracks:  # nothing to close: straight to the window of now
                self._skip_to(current)
                return
            self._close_window(self.next_window)
            self.next_window += 1

    def _jump(self, current: int) -> None:
        """The clock jumped over one whole play or more with no message at all (the
        service was down, or its clock stopped): the open play is closed as usual, the
        plays in between are a gap, logged once per device and never processed (no
        controller step, no switch), and every device is away until heard."""
        assert self.grid is not None
        for track in self.tracks.values():  # not heard for a play and more
            track.away = True
        gap_start = (self.open_play + 1) * self.play_windows
        while self.next_window < gap_start:
            self._close_window(self.next_window)
            self.next_window += 1
        self.process_due()
        first, play = gap_start // self.play_windows, current // self.play_windows
        records = self.ends.gap(first, play, self.tracks, self.grid)
        self._skip_to(play * self.play_windows)
        self.sink.plays_closed(play - 1, records)

    def _skip_to(self, window: int) -> None:
        old_play = self.open_play
        self.next_window = window
        if self.open_play != old_play:
            assert self.grid is not None
            self.oracles.prune(self.grid.play_start(self.open_play))
            self.sink.play_started(self.open_play, self.header())

    def next_deadline(self) -> float | None:
        """When the open window ends (None before the first reading)."""
        return None if self.grid is None else self.grid.window_start(self.next_window + 1)

    def _close_window(self, window: int) -> None:
        assert self.grid is not None
        play, local = divmod(window, self.play_windows)
        if local == 0 and self.ends.due:
            self.process_due()
        start, end = self.grid.window_start(window), self.grid.window_start(window + 1)
        for track in self.tracks.values():
            if track.open_play == play:
                self.sink.estimate(track, track.close_window(local, start, end,
                                                             self.lag_windows), end)
        if local == self.play_windows - 1:
            for track in self.tracks.values():
                if track.open_play == play:
                    track.end_play()
            self.ends.queue(play)
            self.sink.play_started(play + 1, {**self.header(), "window": window + 1})
            if not self.defer_plays:
                self.process_due()

    @property
    def due(self) -> bool:
        """Whether ended plays wait for :meth:`process_due`."""
        return self.ends.due

    def process_due(self, budget_s: float | None = None) -> bool:
        """Process the plays that are over: localise, reward, learn, choose
        (:meth:`PlayEnds.process <greenloc.live.playends.PlayEnds.process>`, in slices
        of ``budget_s``)."""
        return self.ends.process(self._close_play, budget_s)

    def _close_play(self, play: int, deadline: float | None) -> bool:
        assert self.grid is not None
        return self.ends.close(play, self.tracks, self.grid, self.oracles, self.weak_table,
                               deadline)
