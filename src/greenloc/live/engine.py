"""The live localiser without the network: messages in, publications out.

:class:`Engine` joins the parts over a state folder: the messages come in through
:class:`~greenloc.live.intake.Intake` (read by the adapters, checked, journaled,
folded into the tracking core, which moves the clock); what the core produces
(estimates, plays, a new device, a new play) goes out through
:class:`~greenloc.live.outputs.Outputs` (the publishers, the switches, the logs,
the checkpoints and the journal). On start it resumes the state folder: the
checkpoints, then the journal replayed with every output off but the logs. The
MQTT glue (:mod:`greenloc.live.mqtt`) and the service loop
(:mod:`greenloc.live.service`) drive it; tests drive it directly.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from numpy.typing import NDArray

from greenloc.controller import ControllerSettings
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.adapters import Inbox
from greenloc.live.adapters.teach import KIND as TEACH
from greenloc.live.bootstrap import (
    Bootstrap,
    BootstrapPlan,
    BootstrapTracking,
    bootstrap_in_progress,
)
from greenloc.live.checkpoint import CheckpointWriter, StateDir, resume_devices
from greenloc.live.config import LiveConfig
from greenloc.live.device import DeviceTrack
from greenloc.live.intake import Intake, SequenceGaps
from greenloc.live.journal import Journal
from greenloc.live.outputs import Outputs
from greenloc.live.publishers import Publish
from greenloc.live.stats import Stats
from greenloc.live.tracking import Tracking
from greenloc.localiser import AdaptiveLocaliser

_log = logging.getLogger(__name__)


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
    bootstrap : BootstrapPlan, optional
        Without ``initial``: how the first model is learned (:mod:`greenloc.live.bootstrap`).
    """

    def __init__(self, deployment: Deployment, config: LiveConfig,
                 initial: AdaptiveLocaliser | None, settings: ControllerSettings,
                 weak_table: NDArray[Any] | None, state_dir: str | Path, inbox: Inbox,
                 publish: Publish, bootstrap: BootstrapPlan | None = None) -> None:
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
        self.state = StateDir(state_dir)
        self.stats = Stats()
        self.journal = Journal(self.state.journal_dir)
        self.writer = CheckpointWriter()
        gaps = SequenceGaps(self.stats)
        self.outputs = Outputs(config, deployment, self.state, self.stats, self.journal,
                               self.writer, gaps, publish)
        self.switches, self.presence = self.outputs.switches, self.outputs.presence
        self.status = self.outputs.status
        self.tracking = self._tracking(deployment, config, initial, settings, weak_table,
                                       bootstrap)
        self.outputs.tracking = self.tracking
        self.intake = Intake(inbox, self.tracking, self.journal, self.switches, self.presence,
                             self.stats, gaps, config.names.max_devices)
        self._silence_s = config.readings.silence_warning_seconds
        self._started_s = time.time()
        self._silent: set[str] = set()
        doc = self.state.open_service(deployment)
        counters = self.state.read_stats()
        if counters is not None:
            self.stats.restore(counters)  # the counters go on from the last stats.json
        self.client_id = str(doc["client_id"])
        resumed = resume_devices(self.state, deployment)
        if self.bootstrap is not None:
            resumed += self.bootstrap.resume_tracks(deployment.timing.play_windows,
                                                    len(deployment.ap_names))
        self.tracking.lag_windows = config.presence.lag_windows
        self.tracking.resume(doc["origin_s"], resumed)
        self._replay_journal()
        self.presence.known.update(self.tracks)  # an earlier run may have announced them
        for track in self.tracks.values():  # present again from its first reading
            track.away = True

    def _tracking(self, deployment: Deployment, config: LiveConfig,
                  initial: AdaptiveLocaliser | None, settings: ControllerSettings,
                  weak_table: NDArray[Any] | None, plan: BootstrapPlan | None) -> Tracking:
        """The tracking core: from the model, or the bootstrap's while there is none."""
        switched = {o for s in self.switches.switches for o in s.oracles}
        always_on = frozenset(o.name for o in deployment.oracles if o.name not in switched)
        limits = (config.readings.max_clock_jump_seconds, self.outputs, always_on)
        if initial is not None:
            if bootstrap_in_progress(self.state.root):
                raise GreenlocError(f"{self.state.root}: a bootstrap is in progress there; "
                                    "serve it without --model to resume it, or give a new "
                                    "--state folder")
            return Tracking(deployment, initial, settings, weak_table, self.inbox.clock,
                            *limits)
        assert plan is not None
        boot = Bootstrap(plan, deployment, self.state.root)
        if boot.done:
            raise GreenlocError(f"{self.state.root}: its bootstrap is over (the model is "
                                f"in {boot.model_dir}); serve finds it there")
        self.outputs.bootstrap = boot
        self.outputs.counters.bootstrap = boot.progress
        self.outputs.discovery.bootstrap = True
        return BootstrapTracking(boot, deployment, None, settings, weak_table,
                                 self.inbox.clock, *limits)

    @property
    def bootstrap(self) -> Bootstrap | None:
        """The bootstrap of a service started without a model (None: it has one)."""
        return self.outputs.bootstrap

    @property
    def tracks(self) -> dict[str, DeviceTrack]:
        """The devices tracked."""
        return self.tracking.tracks

    def _replay_journal(self) -> None:
        """Back to where the journal ends: its messages again, with every output off
        but the logs and the checkpoints; then a new segment from the open play."""
        self.outputs.replaying = True
        defer, self.tracking.defer_plays = self.tracking.defer_plays, False
        try:
            self.intake.replay()
        finally:
            self.outputs.replaying = False
            self.tracking.defer_plays = defer
        play = self.tracking.open_play
        self.journal.start(play, self.tracking.header())
        self.writer.call(lambda: self.journal.drop_before(play))

    def handle(self, topic: str, payload: bytes, dup: bool, now_s: float) -> None:
        """Take one message; a bad one is counted and dropped, never raised
        (:meth:`Intake.handle`)."""
        self.intake.handle(topic, payload, dup, now_s)

    def switch_cameras(self, force: bool = False) -> None:
        """The home's switches as the devices ask (:meth:`Outputs.switch_cameras`)."""
        self.outputs.switch_cameras(force)

    def check_switches(self) -> None:
        """Send again the commands no state confirmed in time; count those given up."""
        self.switches.check(time.monotonic())

    def on_connect(self) -> None:
        """What a (re)connection publishes: status, discovery, the cameras' state."""
        self.status.online()
        for device in self.presence.present(list(self.tracks)):
            self.outputs.discovery.announce(device)
            self.presence.send(device)
        self.switch_cameras(force=True)

    def publish_stats(self) -> None:
        """Publish and store the counters."""
        self.outputs.counters.report(self.presence.present(list(self.tracks)))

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
                _log.warning(f"no {adapter.kind} message for {now_s - last:.0f} s on "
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
