"""``greenloc serve`` without ``--model``: the bootstrap.

Until the first model exists every device is a :class:`BootstrapTrack`: the
oracles stay on, each of its plays is assembled by the recording reader's rules
(as a localised play would be) and its RSS, hard oracles' states (a user's
correction winning in its windows) and weak oracles' states go to the
:class:`~greenloc.localiser.bootstrap.BootstrapEvidence`. Every window's estimate is
published meanwhile: the location a hard oracle or a correction gives in it
(``"source": "oracle"``), else the geometry's prior
(:class:`~greenloc.localiser.prior.PriorFilter`, ``"source": "prior"``). After each
play :class:`Bootstrap` asks the :class:`~greenloc.localiser.bootstrap.BootstrapRule`
whether every oracle-covered location has enough evidence (or the time limit
passed); then it fits the first model
(:meth:`~greenloc.localiser.bootstrap.BootstrapEvidence.fit`, the project's one fit)
off the message loop, in a thread, and as soon as it is done (at the latest when the
next play ends, which it then waits for) writes it as a model folder ``STATE/model``
and hands every device to a :class:`~greenloc.live.device.DeviceTrack` built from it,
from the play after the one the rule ended: the controller takes over as for a
device first seen then. The evidence, the plays and the bootstrap's oracle time and
joules are checkpointed after each play in ``STATE/bootstrap.npz`` (a restart
mid-bootstrap resumes it; the journal replays the
rest) and kept there once it is done.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from greenloc.controller import S1, Settings, warm_up
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.bootstrap_checkpoint import BOOTSTRAP_FILE as BOOTSTRAP_FILE  # re-exported
from greenloc.live.bootstrap_checkpoint import (
    bootstrap_in_progress as bootstrap_in_progress,  # re-exported
)
from greenloc.live.bootstrap_checkpoint import checkpoint_arrays, load_checkpoint, save_checkpoint
from greenloc.live.corrections import Corrections
from greenloc.live.device import DeviceTrack
from greenloc.live.estimate import WindowEstimate
from greenloc.live.sink import Sink
from greenloc.live.tracking import Tracking
from greenloc.live.windowing import OracleTracker, PlayData, PlayGrid, RssSums, assemble_play
from greenloc.localiser import AdaptiveLocaliser, ModelFolder
from greenloc.localiser.bootstrap import (
    BootstrapEvidence,
    BootstrapRule,
    covered_locations,
    fit_sequences,
)
from greenloc.localiser.folder import evidence_info, fit_info, oracles_info, timing_info
from greenloc.localiser.prior import WEAK_HIT_PROB, PriorFilter
from greenloc.observations import NO_LABEL, symmetric_weak_table, with_corrections

MODEL_DIR = "model"
"""The model folder the bootstrap writes, in the state folder (its checkpoint is
:data:`~greenloc.live.bootstrap_checkpoint.BOOTSTRAP_FILE`)."""


@dataclass(frozen=True, eq=False)
class BootstrapPlan:
    """How a service without a model starts.

    Attributes
    ----------
    rule : BootstrapRule
        When the bootstrap ends.
    settings : Settings
        The deployment's ``[controller]`` and ``[method]`` settings: the fit's and the
        update method the first model learns with.
    pir_table : ndarray (N, N) or None
        ``[live] pir_hit_prob``'s table, which overrides the fitted weak sensors' table.
    """

    rule: BootstrapRule
    settings: Settings
    pir_table: NDArray[np.float64] | None = None


class BootstrapTrack(DeviceTrack):
    """A device while the bootstrap runs: its plays' windows, no localiser yet.

    Parameters
    ----------
    device : str
        The device id.
    play : int
        Its open play on the service's grid.
    play_windows, n_aps : int
        Shape of a play.
    evidence : BootstrapEvidence
        Where its plays go (shared by every device).
    """

    def __init__(self, device: str, play: int, play_windows: int, n_aps: int,
                 evidence: BootstrapEvidence, prior: PriorFilter) -> None:
        # no localiser and no controller until the first model exists: the parts of a
        # DeviceTrack that the tracking core and the corrections use
        self.device = device
        self.mode = S1
        self.next_play = self.open_play = play
        self.played = evidence.plays > 0
        """A bootstrap play was booked (by any device: the home's energy is booked once)."""
        self.sums = RssSums(play_windows, n_aps)
        self.closing: RssSums | None = None
        self.corrections = Corrections()
        self.evidence = evidence
        self.prior = prior
        self.assemble: Callable[[int], PlayData] | None = None
        """One window (by its global index) as the recording reader's rules assemble it
        (:meth:`BootstrapTracking.window_data`, which sets it)."""

    @property
    def plays_done(self) -> int:
        """No play localised yet."""
        return 0

    def skip_to(self, play: int) -> None:
        """Go on from ``play`` (no live estimate of a model to forget)."""
        self.next_play = self.open_play = play
        self.sums = RssSums(*self.sums.total.shape)
        self.closing = None

    def gap_record(self, start_s: float, end_s: float,
                   booking: dict[str, Any]) -> dict[str, Any]:
        """The record of plays the service missed while the bootstrap ran (it was down):
        nothing of them is known and nothing goes into the evidence; the device counts as
        away until heard again."""
        self.away = True
        return {"device": self.device, "play": self.next_play, "start_s": start_s,
                "end_s": end_s, "mode": "gap", "oracles_on": False, "oracle_seconds": 0.0,
                "play_seconds": end_s - start_s, "n_oracle_labels": 0, "n_packets": 0,
                "n_taught": 0, **booking}

    def close_window(self, window: int, start_s: float, end_s: float,
                     lag_windows: int = 0) -> list[WindowEstimate]:
        """The window's estimate without a model: the location a hard oracle or a
        correction gives in it, else the prior's (:class:`PriorFilter`, which carries
        on from play to play)."""
        hard, weak = NO_LABEL, NO_LABEL
        if self.assemble is not None:
            data = self.assemble(self.open_play * self.sums.total.shape[0] + window)
            taught = int(self.corrections.of_play(data)[0])
            hard = taught if taught != NO_LABEL else int(data.oracle_states[0])
            weak = int(data.weak_states[0])
        loc, prob, probs, source = self.prior.step(self.sums.window_mean(window), weak, hard)
        return [WindowEstimate(self.open_play, window, start_s, loc, prob, probs, source)]

    def close_play(self, data: PlayData, booking: dict[str, Any],
                   locations: tuple[str, ...]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """The waiting play into the evidence; its record (with ``booking``, the device's
        share of the home's energy; no per-window rows)."""
        taught = self.corrections.take(data)
        hard = with_corrections(data.oracle_states, taught)
        before = self.evidence.counts.copy()
        self.evidence.add(self.device, data.rss_dbm, hard, data.weak_states)
        play_s = data.end_s - data.start_s
        gained = self.evidence.counts - before
        record = {"device": self.device, "bootstrap": True, "play": self.next_play,
                  "start_s": data.start_s, "end_s": data.end_s, "mode": "bootstrap",
                  "oracles_on": True, "oracle_seconds": play_s, "play_seconds": play_s,
                  "n_oracle_labels": int((hard != NO_LABEL).sum()),
                  "n_packets": data.n_packets, "n_taught": int((taught != NO_LABEL).sum()),
                  "evidence": {name: int(n) for name, n in zip(locations, gained,
                                                                strict=True)}, **booking}
        self.next_play += 1
        self.played = True
        self.closing = None
        return record, []


class BootstrapSink(Sink, Protocol):
    """The engine, as the bootstrap's tracking core tells it of the hand-over."""

    def handed_over(self, result: ModelFolder | GreenlocError) -> None:
        """The devices went to the first model (``result``), or its fit failed."""
        ...


class BootstrapTracking(Tracking):
    """The tracking core whose new devices are :class:`BootstrapTrack` until the
    bootstrap hands over (``bootstrap.done``), then ordinary ones from its model.

    Parameters
    ----------
    bootstrap : Bootstrap
        The bootstrap.
    *args
        As :class:`~greenloc.live.tracking.Tracking` (its ``initial`` is None until the
        first model is fitted).
    """

    def __init__(self, bootstrap: Bootstrap, deployment: Deployment,
                 initial: AdaptiveLocaliser | None, *args: Any, **kwargs: Any) -> None:
        super().__init__(deployment, initial, *args, **kwargs)  # type: ignore[arg-type]
        self.bootstrap = bootstrap
        self._window_view = OracleTracker(deployment)
        """The detections that reach one window (:meth:`window_data`)."""
        self._no_rss = RssSums(1, len(deployment.ap_names))

    def _close_window(self, window: int) -> None:
        if self.bootstrap.fitting is not None and self.bootstrap.fitting.done() \
                and not self.due:
            self._hand_over(window, wait=False)
        super()._close_window(window)

    def _close_play(self, play: int, deadline: float | None) -> bool:
        boot = self.bootstrap
        if boot.fitting is not None and boot.fit_play is not None and play > boot.fit_play:
            self._hand_over(self.next_window, wait=True)
        return super()._close_play(play, deadline)

    def _hand_over(self, window: int, wait: bool) -> None:
        """The devices to the first model if its fit is done (``wait``: once it is); the
        engine is told (:meth:`BootstrapSink.handed_over`), or of the fit's error."""
        sink = cast(BootstrapSink, self.sink)
        try:
            model = self.bootstrap.take(wait)
        except GreenlocError as exc:
            sink.handed_over(exc)
            return
        if model is not None:
            self.bootstrap.hand_over(self, model, window)
            sink.handed_over(model)

    def _new_track(self, device: str) -> DeviceTrack:
        if self.bootstrap.done:
            return super()._new_track(device)
        play = self.open_play
        track = BootstrapTrack(device, play, self.play_windows, len(self.deployment.ap_names),
                               self.bootstrap.evidence, self.bootstrap.prior())
        track.assemble = self.window_data
        self.tracks[device] = track
        self.sink.device_added(device, play)
        return track

    def resume(self, origin_s: float | None, tracks: list[DeviceTrack]) -> None:
        """As :meth:`Tracking.resume`; the bootstrap's devices read the oracles here."""
        super().resume(origin_s, tracks)
        for track in tracks:
            if isinstance(track, BootstrapTrack):
                track.assemble = self.window_data

    def window_data(self, window: int) -> PlayData:
        """Window ``window`` alone as a play of one window by
        :func:`~greenloc.live.windowing.assemble_play` (its oracles' states as the play's
        assembly gives them there), from the detections that reach it."""
        assert self.grid is not None
        start = self.grid.window_start(window)
        end = start + self.window_s
        for sensor, part in zip(self.oracles.sensors, self._window_view.sensors, strict=True):
            part.closed = [r for r in sensor.closed if r[0] <= end and r[1] >= start]
            part.open = {k: v for k, v in sensor.open.items() if v[0] <= end}
        return assemble_play(self.deployment, PlayGrid(start, self.window_s, 1), 0,
                             self._no_rss, self._window_view, None)


class Bootstrap:
    """The bootstrap of a state folder: its rule, its evidence, its cost, its end.

    Parameters
    ----------
    plan : BootstrapPlan
        The rule and the settings.
    deployment : Deployment
        Locations, oracles, timing.
    root : path
        The state folder.
    """

    def __init__(self, plan: BootstrapPlan, deployment: Deployment, root: Path) -> None:
        self.plan = plan
        self.rule = plan.rule
        fit = plan.settings.fit
        self.deployment = deployment
        self.path = root / BOOTSTRAP_FILE
        self.model_dir = root / MODEL_DIR
        self.covered = covered_locations(deployment.oracle_info, deployment.locations, fit)
        self.evidence = BootstrapEvidence(deployment.n_locations, fit)
        self.energy_j = 0.0
        self.done = False
        self.next_play: dict[str, int] = {}
        """Device -> its next play, as of the last checkpoint."""
        self.fitting: Future[ModelFolder] | None = None
        """The first model's fit, running (:meth:`start_fit`)."""
        self.fit_play: int | None = None
        """The play after which it started: the model takes the next one."""
        if self.path.is_file():
            meta = load_checkpoint(self.path, self.evidence)
            self.energy_j, self.done = float(meta["energy_j"]), bool(meta["done"])
            self.next_play = {str(d): int(p) for d, p in meta["next_play"].items()}
            if not self.done and self.next_play and self.ready():
                # the rule ended the bootstrap at its last checkpointed play: fit again
                self.start_fit(max(self.next_play.values()) - 1)

    # ------------------------------------------------------------ progress
    def play_closed(self, records: list[dict[str, Any]]) -> None:
        """Every bootstrap device's play is in: the play's time and the home's joules as
        booked from the switches' confirmed states (``home_energy_j``)."""
        play_s = float(records[0]["play_seconds"])
        self.energy_j += float(records[0]["home_energy_j"])
        self.evidence.play_done(play_s)
        for record in records:
            self.next_play[record["device"]] = int(record["play"]) + 1

    def ready(self) -> bool:
        """Whether the rule says the bootstrap is over."""
        return self.rule.done(self.evidence.counts, self.covered, self.evidence.seconds)

    def missing(self) -> list[str]:
        """The oracle-covered locations still short of their windows (``min_windows``, or
        the weak-only locations' ``weak_windows``)."""
        short = self.rule.short(self.evidence.counts, self.covered)
        return [name for name, s in zip(self.deployment.locations, short, strict=True) if s]

    def progress(self) -> dict[str, Any]:
        """What ``<base>/<device>/stats`` shows of it (``bootstrap``; ``needs``: the
        windows each covered location needs, ``min_windows`` or ``weak_windows``)."""
        ev = self.evidence
        return {"done": self.done, "plays": ev.plays, "seconds": ev.seconds,
                "oracle_seconds": ev.seconds, "energy_j": self.energy_j,
                "min_windows": self.rule.min_windows, "weak_windows": self.rule.weak_windows,
                "max_seconds": self.rule.max_seconds,
                "windows": ev.windows(self.deployment.locations, self.covered),
                "needs": {name: int(n) for name, n, c in zip(
                    self.deployment.locations, self.rule.required(self.covered),
                    self.covered, strict=True) if c},
                "missing": [] if self.done else self.missing()}

    # ------------------------------------------------------------ the hand-over
    def start_fit(self, play: int) -> None:
        """Fit the first model from the evidence as it is after play ``play``, in a thread
        (``fitting``); the devices go to it before play ``play + 1`` is processed."""
        sequences = self.evidence.sequences()
        progress = self.progress() | {"done": True}
        future: Future[ModelFolder] = Future()

        def work() -> None:
            try:
                future.set_result(self._fit(sequences, progress))
            except BaseException as exc:  # handed to the loop by take()
                future.set_exception(exc)

        self.fitting, self.fit_play = future, play
        threading.Thread(target=work, name="greenloc-bootstrap-fit", daemon=True).start()

    def take(self, wait: bool) -> ModelFolder | None:
        """The fitted model once the fit is done (``wait``: once it is), else None; the
        fit's :class:`GreenlocError` is raised (the bootstrap goes on)."""
        future = self.fitting
        if future is None or not (wait or future.done()):
            return None
        self.fitting = None
        return future.result()

    def _fit(self, sequences: list[tuple[NDArray[np.float64], NDArray[np.int64],
                                         NDArray[np.int64]]],
             progress: dict[str, Any]) -> ModelFolder:
        """The first model as a model folder (the localiser with the settings' update
        method, the weak sensors' table: the fitted one unless ``[live] pir_hit_prob``
        overrides it), its evidence and the bootstrap's ``progress`` in ``model.toml``."""
        start = fit_sequences(sequences, self.deployment.n_locations, self.plan.settings.fit,
                              self.deployment.coords_m, self.deployment.ap_positions_m)
        localiser = AdaptiveLocaliser(start.model, self.deployment.coords_m,
                                      method=self.plan.settings.method.build())
        dep = self.deployment
        table = start.weak_table if self.plan.pir_table is None else self.plan.pir_table
        warm_up(localiser, dep.timing.play_windows, table)  # compiled here, not in the loop
        info = {"model": {"deployment": dep.name, "locations": list(dep.locations),
                          **timing_info(dep.timing.window_seconds, dep.timing.play_seconds),
                          "access_points": list(dep.ap_names),
                          "oracles": oracles_info(dep.oracle_info),
                          "bootstrap": progress,
                          "prior": start.prior,
                          "evidence": evidence_info(dep.locations, start.evidence),
                          "fit": fit_info(start.model)}}
        return ModelFolder(localiser, table, info)

    def hand_over(self, tracking: Tracking, model: ModelFolder, window: int) -> None:
        """Every device to a track of the first model, from its play waiting to be
        processed, else its open play on; ``window``: the tracking core's next window to
        close (the open play's windows before it are run through the new track's filter,
        so that its live estimates are those of a track that had the whole play)."""
        self.done = True
        tracking.initial = model.localiser
        tracking.weak_table = model.weak_table
        pw, grid = tracking.play_windows, tracking.grid
        for device, old in list(tracking.tracks.items()):
            if not isinstance(old, BootstrapTrack):
                continue
            track = DeviceTrack.new(device, model.localiser, tracking.settings, old.next_play,
                                    pw, len(self.deployment.ap_names))
            track.open_play, track.closing = old.open_play, old.closing
            track.sums, track.corrections = old.sums, old.corrections
            track.played, track.away = old.played, old.away
            tracking.tracks[device] = track
            if old.closing is None and grid is not None:
                first = old.open_play * pw
                for k in range(window - first):
                    track.close_window(k, grid.window_start(first + k),
                                       grid.window_start(first + k + 1), tracking.lag_windows)

    # ------------------------------------------------------------ checkpoint
    def snapshot(self) -> dict[str, Any]:
        """What :meth:`save` writes, copied (for the writer thread)."""
        return checkpoint_arrays(self.evidence, self.done, self.energy_j, self.next_play,
                                 self.rule)

    def save(self, arrays: dict[str, Any]) -> None:
        """Write a :meth:`snapshot` atomically."""
        save_checkpoint(self.path, arrays)

    def resume_tracks(self, play_windows: int, n_aps: int) -> list[DeviceTrack]:
        """The devices of a bootstrap in progress, each from its next play."""
        if self.done:
            return []
        return [BootstrapTrack(d, p, play_windows, n_aps, self.evidence, self.prior())
                for d, p in sorted(self.next_play.items())]

    def prior(self) -> PriorFilter:
        """A device's estimate until the first model (:mod:`greenloc.localiser.prior`),
        the weak sensors weighed by ``[live] pir_hit_prob``'s table, else the prior's
        (:data:`~greenloc.localiser.prior.WEAK_HIT_PROB`; none with ``weak_model =
        "none"``)."""
        dep, fit = self.deployment, self.plan.settings.fit
        table = self.plan.pir_table
        if table is None and fit.weak_model != "none" and dep.n_locations > 1:
            table = symmetric_weak_table(dep.n_locations, WEAK_HIT_PROB)
        return PriorFilter(dep.coords_m, dep.ap_positions_m, dep.timing.window_seconds, table)
