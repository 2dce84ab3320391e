"""``greenloc serve``: the live localiser on an MQTT broker.

One thread runs the service: paho's network thread (which connects again by itself
when the broker goes away) hands each message over (:class:`~greenloc.live.mqtt.Link`)
to the :class:`~greenloc.live.engine.Engine`, which journals it before the broker is
acknowledged and publishes the live estimates as windows end; between messages the
loop processes the plays that ended (a slice at a time, so the estimates are out
before a play's work starts), moves the wall clock (``--clock wall``) and publishes
the counters.
Checkpoints are written by the engine's writer thread. SIGTERM or SIGINT stops
the service cleanly (``offline`` published, checkpoints flushed); a ``kill -9``
loses nothing either (see :mod:`greenloc.live.journal`).

The deployment is read once: its ``[controller]`` and ``[method]`` tables by
:func:`greenloc.controller.read_settings` (the parser ``greenloc run`` uses), the
model folder by :func:`greenloc.localiser.load_model_folder` (its localiser and
its weak sensors' table; ``[live] pir_hit_prob`` overrides the table). Without a
model folder the service bootstraps one (:mod:`greenloc.live.bootstrap`); once
that is done, the state folder's ``model`` is the model folder of a restart.
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.controller import Settings, read_settings, start_from, warm_up
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment, read_deployment
from greenloc.live.actuators import build_switches, check_own_topics
from greenloc.live.adapters import Inbox
from greenloc.live.bootstrap import (
    BOOTSTRAP_FILE,
    MODEL_DIR,
    BootstrapPlan,
    bootstrap_in_progress,
)
from greenloc.live.checkpoint import StateDir
from greenloc.live.config import LiveConfig, check_device_pattern, live_config
from greenloc.live.engine import Engine
from greenloc.live.messages import Clock
from greenloc.live.mqtt import (
    Link,
    make_client,
    parse_broker,
    password_file_warning,
    probe,
    read_credentials,
)
from greenloc.live.options import DEFAULT_RULE, ServeOptions
from greenloc.live.publishers import Publish
from greenloc.live.topics import DeviceFilter
from greenloc.localiser import MODEL_INFO_FILE, AdaptiveLocaliser, load_model_folder
from greenloc.localiser.bootstrap import BootstrapRule
from greenloc.observations import symmetric_weak_table

_log = logging.getLogger(__name__)

PLAY_WORK_SLICE_S = 0.01
"""Longest stretch of a play end's work (the devices' plays) between two turns of the
network loop: the work of 100 devices is spread over the following window."""


@dataclass(frozen=True, eq=False)
class Setup:
    """What a service is built from: the deployment read once, its tables checked, and
    the model folder.

    Attributes
    ----------
    deployment : Deployment
        The deployment.
    config : LiveConfig
        Its ``[live]`` table.
    settings : Settings
        Its ``[controller]`` and ``[method]`` tables.
    initial : AdaptiveLocaliser or None
        The model folder's localiser (with the ``[method]`` asked for, if any); None
        without a model folder (the service bootstraps, ``bootstrap``).
    weak_table : ndarray (N, N) or None
        The weak sensors' model: the model folder's, or the symmetric table of ``[live]
        pir_hit_prob`` when that key is given.
    """

    deployment: Deployment
    config: LiveConfig
    settings: Settings
    initial: AdaptiveLocaliser | None
    weak_table: NDArray[np.float64] | None
    bootstrap: BootstrapRule = DEFAULT_RULE

    def engine(self, state: str | Path, inbox: Inbox, publish: Publish,
) -> Engine:
        """An engine over the state folder ``state``."""
        plan = None if self.initial is not None else BootstrapPlan(
            self.bootstrap, self.settings, self.weak_table)
        return Engine(self.deployment, self.config, self.initial, self.settings.controller,
                      self.weak_table, state, inbox, publish, bootstrap=plan)


def read_setup(deployment_file: str | Path, model_dir: str | Path | None,
               bootstrap: BootstrapRule = DEFAULT_RULE) -> Setup:
    """Read the deployment (once) and the model folder (None: none, bootstrap one by
    ``bootstrap``); refuse either if it is bad."""
    deployment = read_deployment(deployment_file)
    config = live_config(deployment, deployment_file)
    check_own_topics(config, deployment, f"{deployment_file}: [live]")
    build_switches(config, deployment, f"{deployment_file}: [[oracles]]")  # checked first
    settings = read_settings(deployment.controller, deployment.method,
                             f"{deployment_file}: [controller]")
    pir_table = None if config.readings.pir_hit_prob is None else \
        symmetric_weak_table(deployment.n_locations, config.readings.pir_hit_prob)
    if model_dir is None:
        return Setup(deployment, config, settings, None, pir_table, bootstrap)
    model = start_from(load_model_folder(model_dir, locations=deployment.locations,
                                         ap_names=deployment.ap_names,
                                         coords_m=deployment.coords_m,
                                         oracles=deployment.oracle_info,
                                         timing=(deployment.timing.window_seconds,
                                                 deployment.timing.play_seconds)),
                       settings, deployment.controller, f"{deployment_file}: [controller]",
                       model_dir)
    weak_table = model.weak_table if pir_table is None else pir_table
    return Setup(deployment, config, settings, model.localiser, weak_table, bootstrap)


def model_of(options: ServeOptions) -> Path | None:
    """The model folder: ``--model``, else the one a finished bootstrap left in the state
    folder, else None (bootstrap one, or resume the bootstrap: a model folder written
    just before a crash, the bootstrap's checkpoint not yet done, is fitted again)."""
    state = Path(options.state)
    running = bootstrap_in_progress(state)
    if options.model is not None:
        if running:
            raise GreenlocError(f"{state}: a bootstrap is in progress there; serve it without "
                                "--model to resume it, or give a new --state folder")
        return options.model
    bootstrapped = state / MODEL_DIR
    if (bootstrapped / MODEL_INFO_FILE).is_file() and not running:
        return bootstrapped
    if (state / BOOTSTRAP_FILE).is_file() and not running:
        raise GreenlocError(f"{state / BOOTSTRAP_FILE}: its bootstrap is over but its model "
                            f"folder {bootstrapped} is missing; give --model, or a new --state "
                            "folder")
    return None


def serve(options: ServeOptions) -> dict[str, Any]:
    """Run the service until SIGTERM or SIGINT; the counters at the end. Every refusal
    comes before anything is written and before the broker is connected to."""
    StateDir.check_place(options.state, options.model, options.deployment)
    setup = read_setup(options.deployment, model_of(options), options.bootstrap)
    config = setup.config
    broker = parse_broker(options.broker)
    credentials = read_credentials(options.username, options.password_file, options.insecure)
    patterns = tuple(check_device_pattern(d) for d in options.devices) or config.names.devices
    most = config.names.max_devices
    if len(set(patterns)) > most:
        raise GreenlocError(f"{len(set(patterns))} devices named (--device, or [live] "
                            f"devices), more than [live] max_devices ({most}); "
                            "name fewer, or use a pattern")
    inbox = Inbox(config, setup.deployment, options.clock, DeviceFilter(patterns))
    StateDir.check_resumable(options.state, setup.deployment)
    # the TLS files, the credentials and the broker checked before anything is written
    probe(broker, credentials, options.ca_file)
    prepared = None if options.prepare is None else options.prepare(Path(options.state))
    holder: dict[str, Link] = {}

    def publish(topic: str, payload: str, *, retain: bool = False, qos: int = 0) -> None:
        holder["link"].publish(topic, payload, retain=retain, qos=qos)

    if setup.initial is not None:  # compiled now, not at the first play end
        seconds = warm_up(setup.initial, setup.deployment.timing.play_windows,
                          setup.weak_table)
        _log.info(f"the play end's code is ready ({seconds:.1f} s to compile or load it)")
    engine = setup.engine(options.state, inbox, publish)
    engine.tracking.defer_plays = True
    client = make_client(engine.client_id, credentials, broker, options.ca_file,
                         clean_session=False)
    link = Link(client, broker, [*inbox.subscriptions(), *engine.switches.subscriptions()],
                on_message=lambda topic, payload, dup: engine.handle(topic, payload, dup,
                                                                     time.time()),
                on_connect=engine.on_connect, will=engine.status.offline)
    holder["link"] = link
    stopping: list[int] = []

    def stop(signum: int, _frame: FrameType | None) -> None:
        stopping.append(signum)

    previous = {s: signal.signal(s, stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        _log.info(f"pid {os.getpid()}, state {options.state}, devices {', '.join(patterns)}, "
                  f"clock {options.clock}, {len(engine.tracks)} device(s) resumed")
        if prepared:
            _log.info(prepared)
        if engine.bootstrap is not None:
            rule = engine.bootstrap.rule
            _log.info(f"no model: bootstrapping, the oracles on until every location they "
                      f"cover has {rule.min_windows} windows of evidence or "
                      f"{rule.max_seconds:g} s have passed ({engine.bootstrap.evidence.plays} "
                      "plays so far)")
        warning = password_file_warning(options.password_file)
        if warning is not None:
            _log.warning(warning)
        link.start()
        gc.collect()
        gc.freeze()  # the libraries' objects out of the collector's way: no long pauses
        _run(engine, link, options.clock, config.readings.stats_seconds, stopping)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        # every device not_home (retained), every camera to its safe state, then offline;
        # what comes meanwhile is journaled
        engine.presence.leave(list(engine.tracks))
        link.stop([*engine.switches.safe_commands(), engine.status.offline])
        engine.close()
    summary = engine.stats.summary()
    summary["devices"] = {d: t.plays_done for d, t in engine.tracks.items()}
    if engine.bootstrap is not None:
        summary["bootstrap"] = engine.bootstrap.progress()
    return summary


def _run(engine: Engine, link: Link, clock: Clock, stats_s: float,
         stopping: list[int]) -> None:
    tracking = engine.tracking
    next_stats = time.monotonic() + stats_s
    while not stopping:
        timeout = 0.0 if tracking.due else 0.1
        if clock == "wall":
            deadline = tracking.next_deadline()
            if deadline is not None:
                timeout = max(0.0, min(timeout, deadline - time.time()))
        link.loop(timeout)
        if clock == "wall":
            tracking.advance(time.time())
        if tracking.due:
            tracking.process_due(budget_s=PLAY_WORK_SLICE_S)  # a slice, then the network
        engine.writer.check()
        engine.check_switches()
        now = time.monotonic()
        if now >= next_stats:
            engine.publish_stats()
            engine.check_silence(time.time())
            next_stats = now + stats_s
    tracking.process_due()
    engine.publish_stats()
