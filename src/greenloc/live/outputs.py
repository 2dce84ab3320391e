"""The tracking core's results out: publications, switches, logs, checkpoints, journal.

:class:`Outputs` is the core's :class:`~greenloc.live.sink.Sink`: each result
(an estimate, a play processed, a new device, a new play) goes to the publishers,
the switches, the device logs, the checkpoint writer and the journal, and, while the
service bootstraps, to the bootstrap. While the journal is replayed on start
(``replaying``) only the logs and the checkpoints are written.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.actuators import Booking, Switchboard
from greenloc.live.bootstrap import Bootstrap, BootstrapTrack
from greenloc.live.checkpoint import CheckpointWriter, DeviceLogs, StateDir
from greenloc.live.config import LiveConfig
from greenloc.live.device import DeviceTrack
from greenloc.live.estimate import WindowEstimate
from greenloc.live.intake import SequenceGaps
from greenloc.live.journal import Journal
from greenloc.live.publishers import Counters, Discovery, Estimates, Presence, Publish, Status
from greenloc.live.stats import Stats
from greenloc.live.tracking import Tracking
from greenloc.localiser import ModelFolder, save_model_folder

_log = logging.getLogger(__name__)


class Outputs:
    """Where the tracking core's results go (its sink), and the publishers.

    Parameters
    ----------
    config : LiveConfig
        Topics, limits, ``safe_when_away``.
    deployment : Deployment
        Locations, access points, oracles.
    state : StateDir
        The state folder (device logs, checkpoints, the play grid).
    stats : Stats
        The service's counters.
    journal : Journal
        The journal (a segment per play).
    writer : CheckpointWriter
        Writes the checkpoints and drops the journal's segments, off the loop.
    gaps : SequenceGaps
        The numbered messages lost, booked with each play.
    publish : Publish
        Sends to the broker.

    Attributes
    ----------
    tracking : Tracking
        The tracking core whose results these are (set once it is built).
    bootstrap : Bootstrap or None
        The bootstrap of a service without a model.
    """

    tracking: Tracking

    def __init__(self, config: LiveConfig, deployment: Deployment, state: StateDir,
                 stats: Stats, journal: Journal, writer: CheckpointWriter, gaps: SequenceGaps,
                 publish: Publish) -> None:
        self.state = state
        self.stats = stats
        self.journal = journal
        self.writer = writer
        self.gaps = gaps
        self.logs = DeviceLogs(state)
        self.estimates = Estimates(config, deployment, publish)
        self.discovery = Discovery(config, deployment, publish)
        self.presence = Presence(config, self.discovery, self.estimates, publish,
                                 len(deployment.ap_names))
        self.switches = Switchboard(config, deployment, publish,
                                    logging.getLogger(Switchboard.__module__).info, stats)
        self.status = Status(config, publish)
        self.counters = Counters(config, stats, state, writer, publish)
        self.bootstrap: Bootstrap | None = None
        self.replaying = False
        """The journal is being replayed: every output off but the logs and checkpoints."""
        self._safe_when_away = config.safety.safe_when_away

    def grid_started(self, origin_s: float) -> None:
        """Record the play grid."""
        self.state.set_origin(origin_s)

    def device_added(self, device: str, play: int) -> None:
        """Switch the cameras for a new device (it is announced to Home Assistant with its
        first estimate once it has shown enough evidence, ``[live] announce_nodes``)."""
        if not self.replaying:
            _log.info(f"new device {device!r} from play {play}")
            self.switch_cameras()

    def device_returned(self, device: str) -> None:
        """A device that was away is heard: the cameras follow its controller again."""
        if not self.replaying:
            self.switch_cameras()

    def estimate(self, track: DeviceTrack, estimates: list[WindowEstimate],
                 end_s: float) -> None:
        """Publish a window's live estimates, while the device is present and announced
        (while it bootstraps, the oracles' or the prior's: :class:`BootstrapTrack`)."""
        if self.replaying:
            return
        if self.presence.update(track.device, end_s):
            if self.presence.shown(track.device):
                for estimate in estimates:
                    self.estimates.window(track.device, estimate, track.upcoming_on)
        elif not track.away:  # silent for away_seconds: no longer asks for the oracles
            track.away = True
            self.switch_cameras()

    def play_started(self, play: int, header: dict[str, Any]) -> None:
        """Journal the messages of ``play`` in its own segment. The earlier segments go
        once their plays are checkpointed (:meth:`plays_closed`); here only when no play
        waits to be processed (a clock that skipped plays with no device)."""
        if not self.replaying:
            self.journal.start(play, header)
            if not self.tracking.due:
                self.writer.call(lambda: self.journal.drop_before(play))

    def play_closed(self, track: DeviceTrack, record: dict[str, Any],
                    rows: list[dict[str, Any]]) -> None:
        """Log the play and checkpoint the device (a bootstrap play: its evidence is
        checkpointed with the bootstrap's)."""
        if not self.replaying:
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
        if not self.replaying:
            self.switch_cameras()
            for record in records:
                if self.presence.present([record["device"]]):  # announced devices only
                    self.estimates.play(record)
            lost = records[0]["lost"] if records else 0
            if lost:
                _log.info(f"play {play}: {lost} numbered message(s) never "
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
            if not self.replaying:
                _log.info(f"bootstrap: cannot fit yet ({result}); the oracles stay on")
            return
        def save() -> None:
            save_model_folder(boot.model_dir, result)

        self.writer.call(save)
        snapshot = boot.snapshot()
        self.writer.call(lambda: boot.save(snapshot))
        if not self.replaying:
            progress = boot.progress()
            _log.info(f"bootstrap done after play {boot.fit_play}: {progress['plays']} "
                      f"plays, oracles on {progress['oracle_seconds']:.0f} s, "
                      f"{progress['energy_j']:.0f} J; windows per location "
                      f"{progress['windows']}; the first model is in "
                      f"{boot.model_dir}, the controller takes over")

    def book(self, play: int, start_s: float, end_s: float) -> Booking:
        """The oracles' time on in the play from the switches' confirmed states, the
        messages lost and the switches given up since the last play booked."""
        booking = Booking(self.switches.on_seconds(start_s, end_s), self.gaps.take(),
                          self.switches.take_unconfirmed())
        self.switches.prune(start_s)
        return booking

    def switch_cameras(self, force: bool = False) -> None:
        """The home's switches on while any present device's open play is in S1; in
        their safe state while no device is present (``[live] safe_when_away``; else on
        while any device asks, on with no device)."""
        tracks = list(self.tracking.tracks.values())
        present = [t for t in tracks if not t.away]
        if self._safe_when_away and not present:
            self.switches.switch(None, time.monotonic(), force)
            return
        asking = present or tracks
        self.switches.switch(not asking or any(t.upcoming_on for t in asking),
                             time.monotonic(), force)
