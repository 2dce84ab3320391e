"""The live localiser without the network: messages in, publications out.

:class:`Engine` joins the parts: the adapters' :class:`~greenloc.live.adapters.Inbox`
reads each message (topic, payload, the broker's redelivery flag, the time of
arrival); the tracking core checks its time; the journal takes it; the core folds
it in and moves the clock. What the core produces (estimates, plays, a new
device, a new play) goes to the publishers, the logs, the checkpoints and the
journal, here. On start it resumes the state folder: the checkpoints, then the
journal replayed with every output off but the logs. The MQTT glue
(:mod:`greenloc.live.mqtt`) and the service loop (:mod:`greenloc.live.service`)
drive it; tests drive it directly.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numpy.typing import NDArray

from greenloc.controller import ControllerSettings
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.actuators import Booking, Switchboard
from greenloc.live.adapters import Inbox
from greenloc.live.adapters.teach import KIND as TEACH
from greenloc.live.bootstrap import (
    Bootstrap,
    BootstrapPlan,
    BootstrapTrack,
    BootstrapTracking,
    bootstrap_in_progress,
)
from greenloc.live.checkpoint import CheckpointWriter, DeviceLogs, StateDir, resume_devices
from greenloc.live.config import LiveConfig
from greenloc.live.device import DeviceTrack, WindowEstimate
from greenloc.live.journal import HEADER, Dedup, Journal, decode, digest, encode
from greenloc.live.messages import (
    MAX_PAYLOAD_BYTES,
    Correction,
    Ignore,
    Message,
    Reject,
    RssReading,
    span_text,
)
from greenloc.live.publishers import (
    Counters,
    Discovery,
    Estimates,
    Presence,
    Publish,
    Status,
)
from greenloc.live.stats import Stats
from greenloc.live.tracking import Tracking
from greenloc.localiser import AdaptiveLocaliser, ModelFolder, save_model_folder

MAX_NUMBERED_TOPICS = 100_000
"""Most topics whose ``seq`` numbers are followed (a sender inventing topics, with
``--device '*'``, cannot grow the memory without bound)."""


class Engine:
    """The service's logic over a state folder.

    Parameters
    ----------
    deployment : Deployment
        Locations, access points, oracles, timing.
    config : LiveConfig
        Topics, name maps, limits.
    initial : AdaptiveLocaliser or None
        The localiser a new device starts from (copied); None: none yet, the service
        bootstraps (``bootstrap``).
    settings : ControllerSettings
        How a new device's controller is built.
    weak_table : ndarray (N, N) or None
        The weak sensors' evidence model (None: none).
    state_dir : path
        The state folder (created; resumed when it holds a state).
    inbox : Inbox
        Reads the messages (the adapters, the clock, the devices).
    publish : Publish
        Sends to the broker.
    log : callable
        Takes one line of log text.
    bootstrap : BootstrapPlan, optional
        Without ``initial``: how the first model is learned (:mod:`greenloc.live.bootstrap`).
    """

    def __init__(self, deployment: Deployment, config: LiveConfig,
                 initial: AdaptiveLocaliser | None, settings: ControllerSettings,
                 weak_table: NDArray[Any] | None, state_dir: str | Path, inbox: Inbox,
                 publish: Publish, log: Callable[[str], None],
                 bootstrap: BootstrapPlan | None = None) -> None:
        if initial is None and bootstrap is None:
            raise GreenlocError("no model and no bootstrap: give a model folder (greenloc fit) "
                                "or let the service bootstrap one")
        if initial is not None and (initial.n_states != deployment.n_locations or
                                    initial.model.n_aps != len(deployment.ap_names)):
            raise GreenlocError(
                f"the model has {initial.n_states} locations and {initial.model.n_aps} access "
                f"points, the deployment {deployment.n_locations} and "
                f"{len(deployment.ap_names)}: fit the model on this deployment's recordings")
        self.inbox = inbox
        self.log = log
        self.state = StateDir(state_dir)
        self.stats = Stats(log)
        self.journal = Journal(self.state.journal_dir)
        self.writer = CheckpointWriter()
        self.logs = DeviceLogs(self.state)
        self.estimates = Estimates(config, deployment, publish)
        self.discovery = Discovery(config, deployment, publish)
        self.presence = Presence(config, self.discovery, self.estimates, publish, log,
                                 len(deployment.ap_names))
        self.switches = Switchboard(config, deployment, publish, log, self.stats)
        self.status = Status(config, publish)
        self.counters = Counters(config, self.stats, self.state, self.writer, publish, log)
        switched = {o for s in self.switches.switches for o in s.oracles}
        always_on = frozenset(o.name for o in deployment.oracles if o.name not in switched)
        self.bootstrap: Bootstrap | None = None
        self._settings = settings
        if initial is None:
            assert bootstrap is not None
            self.bootstrap = Bootstrap(bootstrap, deployment, self.state.root)
            if self.bootstrap.done:
                raise GreenlocError(f"{self.state.root}: its bootstrap is over (the model is "
                                    f"in {self.bootstrap.model_dir}); serve finds it there")
            self.counters.bootstrap = self.bootstrap.progress
            self.discovery.bootstrap = True
            self.tracking: Tracking = BootstrapTracking(
                self.bootstrap, deployment, None, settings, weak_table, inbox.clock,
                config.max_devices, config.max_clock_jump_seconds, self, always_on)
        else:
            if bootstrap_in_progress(self.state.root):
                raise GreenlocError(f"{self.state.root}: a bootstrap is in progress there; "
                                    "serve it without --model to resume it, or give a new "
                                    "--state folder")
            self.tracking = Tracking(deployment, initial, settings, weak_table, inbox.clock,
                                     config.max_devices, config.max_clock_jump_seconds, self,
                                     always_on)
        self.flush: Callable[[], None] = lambda: None
        """Sends what was published at once (the service sets the MQTT client's)."""
        self._dedup = Dedup()
        self._replaying = False
        self._silence_s = config.silence_warning_seconds
        self._safe_when_away = config.safe_when_away
        self._started_s = time.time()
        self._silent: set[str] = set()
        self._seq: dict[str, int] = {}
        """Topic -> the last ``seq`` a numbering sender (greenloc replay) sent on it."""
        self._lost_in_play = 0
        doc = self.state.open_service(deployment)
        counters = self.state.read_stats()
        if counters is not None:
            self.stats.restore(counters)  # the counters go on from the last stats.json
        self.client_id = str(doc["client_id"])
        resumed = resume_devices(self.state, deployment)
        if self.bootstrap is not None:
            resumed += self.bootstrap.resume_tracks(deployment.timing.play_windows,
                                                    len(deployment.ap_names))
        self.tracking.lag_windows = config.lag_windows
        self.tracking.resume(doc["origin_s"], resumed)
        self._replay_journal()
        self.presence.known.update(self.tracks)  # an earlier run may have announced them
        for track in self.tracks.values():  # present again from its first reading
            track.away = True

    @property
    def tracks(self) -> dict[str, DeviceTrack]:
        """The devices tracked."""
        return self.tracking.tracks

    def _replay_journal(self) -> None:
        """Back to where the journal ends: its messages again, with every output off
        but the logs and the checkpoints."""
        self._replaying = True
        defer, self.tracking.defer_plays = self.tracking.defer_plays, False
        first = True
        try:
            for _, line in self.journal.read():
                if line[0] == HEADER:
                    if first:
                        for device, lost, play in self.tracking.restore(line[1]):
                            self.log(f"device {device}: the journal holds no message of "
                                     f"plays {lost}-{play - 1} (lost); it goes on from "
                                     f"play {play}")
                    first = False
                    continue
                first = False
                key, item = line
                self._dedup.remember(key)
                message = decode(item)
                try:
                    self._check(message)
                except Reject:
                    continue
                self.tracking.clock_to(message)
                self._ingest(message)
                if isinstance(message, RssReading):
                    self.presence.hear(message.device, message.ap, message.t)
        finally:
            self._replaying = False
            self.tracking.defer_plays = defer
        play = self.tracking.open_play
        self.journal.start(play, self.tracking.header())
        self.writer.call(lambda: self.journal.drop_before(play))

    # ------------------------------------------------------------ messages
    def handle(self, topic: str, payload: bytes, dup: bool, now_s: float) -> None:
        """Take one message; a bad one is counted and dropped, never raised."""
        if topic in self.switches.by_state:
            clock = self.tracking.times.clock_s
            self.switches.state(topic, payload, now_s if self.inbox.clock == "wall" else
                                -math.inf if clock is None else clock)
            return
        if b'"seq"' in payload:
            self._count_gap(topic, payload)
        try:
            parsed = self.inbox.parse(topic, payload, now_s)
            if parsed is None:
                return
            kind, message = parsed
            key = digest(topic, payload)
            if dup and key in self._dedup:
                raise Reject("duplicate", "already in the journal")
            self._check(message)
            self.tracking.check_room(message)
        except Ignore as exc:
            self.stats.ignore(exc.reason)
            return
        except Reject as exc:
            self.stats.drop(exc.reason, exc.detail, topic, exc.device)
            return
        self.tracking.clock_to(message)
        self.journal.write([key, encode(message)])
        self._dedup.remember(key)
        self._ingest(message)
        if isinstance(message, RssReading | Correction):
            if isinstance(message, RssReading):
                self.presence.hear(message.device, message.ap, message.t)
            self.stats.accept(kind, message.device)
        else:
            self.stats.accept(kind)

    def _check(self, message: Message) -> None:
        """Refuse a message that breaks a time rule; a correction of a device not
        tracked, or whose span ends before the device's open play (its earlier plays are
        learned), or dated too far ahead of the payload clock."""
        if not isinstance(message, Correction):
            self.tracking.check(message)
            return
        device = message.device
        self.tracking.times.check_jump(message.t, device)
        track = self.tracking.tracks.get(device)
        grid = self.tracking.grid
        if track is None or grid is None:
            raise Reject("teach_unknown_device", f"device {device!r} is not tracked: no "
                         "reading of it yet", device)
        if message.end_s <= grid.play_start(track.open_play):
            raise Reject("teach_applied", f"span {span_text(message.start_s, message.end_s)} "
                         f"ends before play {track.open_play}, the first not yet learned",
                         device)

    def _ingest(self, message: Message) -> None:
        """Fold a message in (checked by :meth:`_check`); a correction's span from the
        device's open play on (the plays before are learned, and the clock may have
        ended a play since the check)."""
        if not isinstance(message, Correction):
            self.tracking.ingest(message)
            return
        track, grid = self.tracking.tracks[message.device], self.tracking.grid
        assert grid is not None
        start = max(message.start_s, grid.play_start(track.open_play))
        if start < message.end_s:
            track.teach(start, message.end_s, message.location)

    def _count_gap(self, topic: str, payload: bytes) -> None:
        """A numbered message (``seq``, per topic): the numbers skipped are messages lost
        on the way (by the broker, say, when its queue for the service overflows). A
        number at or below the last is a redelivery or a sender that started again."""
        if len(payload) > MAX_PAYLOAD_BYTES:
            return  # the inbox drops it (too_large)
        try:
            seq = json.loads(payload).get("seq")
        except (ValueError, AttributeError, UnicodeDecodeError, RecursionError):
            return  # not a numbered JSON object (or nested deeper than the reader goes)
        if isinstance(seq, bool) or not isinstance(seq, int):
            return
        last = self._seq.get(topic)
        if last is None or seq > last:
            if last is not None and seq > last + 1:
                lost = seq - last - 1
                self.stats.lost += lost
                self._lost_in_play += lost
            if last is None and len(self._seq) >= MAX_NUMBERED_TOPICS:
                del self._seq[next(iter(self._seq))]  # the topic numbered longest ago
            self._seq[topic] = seq
        elif seq <= 1:
            self._seq[topic] = seq  # the sender started again (a redelivery is ignored)

    # ------------------------------------------------------------ the core's results
    def grid_started(self, origin_s: float) -> None:
        """Record the play grid."""
        self.state.set_origin(origin_s)

    def device_added(self, device: str, play: int) -> None:
        """Switch the cameras for a new device (it is announced to Home Assistant with its
        first estimate once it has shown enough evidence, ``[live] announce_nodes``)."""
        if not self._replaying:
            self.log(f"new device {device!r} from play {play}")
            self.switch_cameras()

    def device_returned(self, device: str) -> None:
        """A device that was away is heard: the cameras follow its controller again."""
        if not self._replaying:
            self.switch_cameras()

    def estimate(self, track: DeviceTrack, estimates: list[WindowEstimate],
                 end_s: float) -> None:
        """Publish a window's live estimates, while the device is present and announced
        (while it bootstraps, the oracles' or the prior's: :class:`BootstrapTrack`)."""
        if self._replaying:
            return
        if self.presence.update(track.device, end_s):
            if self.presence.shown(track.device):
                for estimate in estimates:
                    self.estimates.window(track.device, estimate, track.upcoming_on)
        elif not track.away:  # silent for away_seconds: no longer asks for the oracles
            track.away = True
            self.switch_cameras()

    def windows_closed(self) -> None:
        """Send the estimates at once."""
        if not self._replaying:
            self.flush()

    def play_started(self, play: int, header: dict[str, Any]) -> None:
        """Journal the messages of ``play`` in its own segment. The earlier segments go
        once their plays are checkpointed (:meth:`plays_closed`); here only when no play
        waits to be processed (a clock that skipped plays with no device)."""
        if not self._replaying:
            self.journal.start(play, header)
            if not self.tracking.due:
                self.writer.call(lambda: self.journal.drop_before(play))

    def play_closed(self, track: DeviceTrack, record: dict[str, Any],
                    rows: list[dict[str, Any]]) -> None:
        """Log the play and checkpoint the device (a bootstrap play: its evidence is
        checkpointed with the bootstrap's)."""
        if not self._replaying:
            self.stats.teach(track.device, record["n_taught"])
        if isinstance(track, BootstrapTrack):
            return
        self.logs.append(track.device, record, rows)
        self.writer.save(self.state.checkpoint(self.state.device_dir(track.device)),
                         track.snapshot())

    def plays_closed(self, play: int, records: list[dict[str, Any]]) -> None:
        """Switch the cameras for the next play, then publish the records (whoever waits
        for a record sees the cameras' new state first); the play's journal segment
        goes once the checkpoints are written."""
        boot = [r for r in records if r.get("bootstrap")]
        if boot:
            self._bootstrap_play(play, boot)
        if not self._replaying:
            self.switch_cameras()
            for record in records:
                if self.presence.present([record["device"]]):  # announced devices only
                    self.estimates.play(record)
            lost = records[0]["lost"] if records else 0
            if lost:
                self.log(f"play {play}: {lost} numbered message(s) never "
                         f"arrived (sequence gaps; {self.stats.lost} in all): the broker "
                         "dropped them (its queue for this client?) or a sender lost them")
            self.writer.call(lambda: self.journal.drop_before(play + 1))

    def _bootstrap_play(self, play: int, records: list[dict[str, Any]]) -> None:
        """A bootstrap play is over: checkpoint the evidence; when the rule says so, fit
        the first model off the loop (:meth:`Bootstrap.start_fit`: the devices go to it,
        :meth:`handed_over`, before the next play is processed)."""
        boot = self.bootstrap
        assert boot is not None
        boot.play_closed(records)
        if boot.fitting is None and boot.ready():
            boot.start_fit(play)
        snapshot = boot.snapshot()
        self.writer.call(lambda: boot.save(snapshot))

    def handed_over(self, result: ModelFolder | GreenlocError) -> None:
        """The bootstrap's devices went to the first model: save it and the bootstrap's
        checkpoint (done); or its fit failed, and the oracles stay on."""
        boot = self.bootstrap
        assert boot is not None
        if isinstance(result, GreenlocError):
            if not self._replaying:
                self.log(f"bootstrap: cannot fit yet ({result}); the oracles stay on")
            return
        def save() -> None:
            save_model_folder(boot.model_dir, result)

        self.writer.call(save)
        snapshot = boot.snapshot()
        self.writer.call(lambda: boot.save(snapshot))
        if not self._replaying:
            progress = boot.progress()
            self.log(f"bootstrap done after play {boot.fit_play}: {progress['plays']} plays, "
                     f"oracles on {progress['oracle_seconds']:.0f} s, "
                     f"{progress['energy_j']:.0f} J; windows per location "
                     f"{progress['windows']}; the first model is in "
                     f"{boot.model_dir}, the controller takes over")

    def book(self, play: int, start_s: float, end_s: float) -> Booking:
        """The oracles' time on in the play from the switches' confirmed states, the
        messages lost and the switches given up since the last play booked."""
        booking = Booking(self.switches.on_seconds(start_s, end_s), self._lost_in_play,
                          self.switches.take_unconfirmed())
        self._lost_in_play = 0
        self.switches.prune(start_s)
        return booking

    # ------------------------------------------------------------ the service
    def switch_cameras(self, force: bool = False) -> None:
        """The home's switches on while any present device's open play is in S1; in
        their safe state while no device is present (``[live] safe_when_away``; else on
        while any device asks, on with no device)."""
        tracks = list(self.tracks.values())
        present = [t for t in tracks if not t.away]
        if self._safe_when_away and not present:
            self.switches.switch(None, time.monotonic(), force)
            return
        asking = present or tracks
        self.switches.switch(not asking or any(t.upcoming_on for t in asking),
                             time.monotonic(), force)

    def check_switches(self) -> None:
        """Send again the commands no state confirmed in time; count those given up."""
        self.switches.check(time.monotonic())

    def on_connect(self) -> None:
        """What a (re)connection publishes: status, discovery, the cameras' state."""
        self.status.online()
        for device in self.presence.present(list(self.tracks)):
            self.discovery.announce(device)
            self.presence.send(device)
        self.switch_cameras(force=True)

    def publish_stats(self) -> None:
        """Publish and store the counters."""
        self.counters.report(self.presence.present(list(self.tracks)))

    def check_silence(self, now_s: float) -> None:
        """Warn, once per silence, of each adapter whose topics brought no message for
        ``[live] silence_warning_seconds`` (a sensor down, a topic misspelt, or a
        subscription the broker's ACL makes deaf: mosquitto grants it and delivers
        nothing)."""
        for adapter in self.inbox.adapters:
            if adapter.kind == TEACH:
                continue  # corrections come when a user gives one
            last = self.inbox.last_message.get(adapter.kind, self._started_s)
            if now_s - last < self._silence_s:
                self._silent.discard(adapter.kind)
            elif adapter.kind not in self._silent:
                self._silent.add(adapter.kind)
                topics = ", ".join(adapter.subscriptions())
                self.log(f"warning: no {adapter.kind} message for {now_s - last:.0f} s on "
                         f"{topics}: check that the sensors publish there and that the "
                         "broker lets this user read it (docs/live.md, the ACL)")

    def close(self) -> None:
        """Finish the disk work, close the journal (the open play stays in it) and let
        the state folder go."""
        try:
            self.writer.close()
            self.journal.close()
        finally:
            self.state.release()
