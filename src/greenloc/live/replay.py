"""``greenloc replay``: a recording folder played back as the sensors would send it.

Each RSS reading becomes an ESPresense message, each camera detection a Frigate
``new`` and ``end`` event, each PIR interval an ``ON`` and ``OFF``, each door
contact's interval a Zigbee2MQTT state that opens or closes the door at its start
(the door's first state, closed, is sent at the recording's start), all with a
``timestamp`` field (the payloads are the adapters' own senders,
:mod:`greenloc.live.adapters`); a clock tick closes every window. The replay plays the
home's switches (:class:`SwitchPlayer`): it honours the commands it receives (Frigate's
``detect/set`` or ``enabled/set``, a plug's command) and answers each on the switch's
state topic; a camera that is off sends no events (an ongoing detection ends when its
camera is switched off, and starts again when it is switched on, as Frigate does).
With ``sync`` (the default) it waits at each play's end for the service's record of
that play, so that the cameras are switched before the next play's events go out: a
replay into ``greenloc serve --clock payload`` then gives the decisions of a batch run
over the recording, at any speed.
"""

from __future__ import annotations

import json
import logging
import math
import ssl
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment, read_deployment
from greenloc.home.folder import read_tables, recording_windows, window_tables
from greenloc.live.actuators import build_switches, check_own_topics
from greenloc.live.adapters import (
    binary_sensor,
    espresense,
    frigate,
    replay_clock,
    zigbee_occupancy,
)
from greenloc.live.adapters import zigbee_contact as contact
from greenloc.live.config import (
    DOOR,
    LiveConfig,
    camera_names,
    camera_oracles,
    check_device_pattern,
    door_names,
    live_config,
    node_names,
    pir_names,
    zone_oracles,
)
from greenloc.live.messages import finite_number
from greenloc.live.mqtt import (
    CONNECT_TIMEOUT_S,
    Broker,
    connect_error,
    make_client,
    parse_broker,
    password_file_warning,
    read_credentials,
)
from greenloc.live.options import ReplayOptions
from greenloc.live.topics import Template

_log = logging.getLogger(__name__)
_TICK, _ORACLE, _RSS = 0, 1, 2


@dataclass
class _Interval:
    """A camera detection of the recording, and what the replay sent of it."""

    start_s: float
    end_s: float
    location: str
    sent_start: float | None = None
    event_id: str = ""
    done: bool = False
    zone: str | None = None
    """The Frigate zone of a zone's oracle (``[live] camera_zones``)."""


@dataclass(order=True)
class _Event:
    t: float
    order: int
    kind: str = field(compare=False)
    data: Any = field(compare=False)


@dataclass
class _Shared:
    """What the network thread learns: commands, records, the service's status."""

    lock: threading.Condition = field(default_factory=threading.Condition)
    wanted: dict[str, bool] = field(default_factory=dict)
    play_ends: list[float] = field(default_factory=list)
    online: bool = False
    status: str | None = None
    """The service's status as last received (None: nothing received)."""
    connections: int = 0
    refused: str | None = None


def _events(deployment: Deployment, config: LiveConfig, recording: Path, device: str
            ) -> tuple[list[_Event], dict[str, list[_Interval]], int, float]:
    """The recording's messages in time order, the camera intervals, the windows per
    play, and the window length."""
    tables = read_tables(recording)
    window_tables(tables, deployment)  # every rule of the format checked first
    w = deployment.timing.window_seconds
    win = recording_windows(tables, w)
    ap_node = {ap: node for node, ap in node_names(config, deployment).items()}
    oracle_camera: dict[str, tuple[str, str | None]] = {
        o: (cam, None) for cam, o in camera_names(config, deployment).items()}
    oracle_camera.update(zone_oracles(config))
    oracle_pir = {o: pir for pir, o in pir_names(config, deployment).items()}
    oracle_occupancy = {o: name for name, o in config.names.occupancy_sensor.items()}
    oracle_door = {o: door for door, o in door_names(config, deployment).items()}
    events = [_Event(float(t), _TICK, "tick", None)
              for t in (win.t0_s + w * np.arange(win.n + 1)).tolist()]
    rss = tables.rss
    for i, t in enumerate(rss.t_s.tolist()):
        for j, ap in enumerate(rss.ap_names):
            v = float(rss.rss_dbm[i, j])
            if not math.isnan(v):
                events.append(_Event(t, _RSS, "rss", (ap_node[ap], v)))
    cameras: dict[str, list[_Interval]] = {}
    ora = tables.oracles
    assert ora.sensor is not None
    for o in deployment.oracles:
        rows = np.flatnonzero(ora.sensor == o.name)
        rows = rows[np.argsort(ora.start_s[rows], kind="stable")]
        intervals = [_Interval(float(ora.start_s[r]), float(ora.end_s[r]),
                               str(ora.location[r]) or o.covers[0]) for r in rows]
        if o.is_hard:
            name, zone = oracle_camera[o.name]
            for iv in intervals:
                iv.zone = zone
            cameras.setdefault(name, []).extend(intervals)
            for iv in intervals:
                events.append(_Event(iv.start_s, _ORACLE, "new", (name, iv)))
                events.append(_Event(iv.end_s, _ORACLE, "end", (name, iv)))
        elif (o.is_hard, o.sensor) == DOOR:
            name = oracle_door[o.name]
            closed = True
            events.append(_Event(float(win.t0_s), _ORACLE, "door", (name, closed)))
            for iv in intervals:
                closed = not closed
                events.append(_Event(iv.start_s, _ORACLE, "door", (name, closed)))
        else:
            zigbee = o.name in oracle_occupancy
            name = oracle_occupancy[o.name] if zigbee else oracle_pir[o.name]
            several = len(o.covers) > 1
            on, off = ("occ_on", "occ_off") if zigbee else ("on", "off")
            for iv in intervals:
                where = iv.location if several else None
                events.append(_Event(iv.start_s, _ORACLE, on, (name, where)))
                events.append(_Event(iv.end_s, _ORACLE, off, (name, where)))
    events.sort(key=lambda e: (e.t, e.order))  # stable: a sensor's own order kept
    if win.n % deployment.timing.play_windows:
        rest = win.n % deployment.timing.play_windows
        events = [e for e in events if e.t <= win.t0_s + w * (win.n - rest)]
    return events, cameras, deployment.timing.play_windows, w


class SwitchPlayer:
    """The replay's part of the home's switches: it reads their commands (a Frigate
    camera's detection or processing, a plug), turns the cameras behind them on or off,
    and answers on the switch's state topic as the device would (Frigate's
    ``detect/state``, a plug's state), so that the service sees its commands confirmed.

    Parameters
    ----------
    config : LiveConfig
        The topics.
    deployment : Deployment
        The oracles and their actuators.
    where : str, optional
        What its refusals name (the deployment's file), else the deployment.
    """

    def __init__(self, config: LiveConfig, deployment: Deployment,
                 where: str | None = None) -> None:
        self.switches = {s.command_topic: s for s in build_switches(config, deployment, where)}
        of_oracle = {o: camera for camera, names in camera_oracles(config, deployment).items()
                     for o in names}
        self.cameras = {t: sorted({of_oracle[o] for o in s.oracles if o in of_oracle})
                        for t, s in self.switches.items()}

    def subscriptions(self) -> list[str]:
        """The command topics."""
        return sorted(self.switches)

    def command(self, topic: str, payload: bytes, wanted: dict[str, bool]
                ) -> tuple[str, str] | None:
        """Apply a command to ``wanted`` (Frigate camera -> on); the (topic, payload) of
        the switch's answer, None for no command of ours."""
        switch = self.switches.get(topic)
        on = None if switch is None else switch.read_command(payload)
        if switch is None or on is None:
            return None
        for camera in self.cameras[topic]:
            if camera in wanted:
                wanted[camera] = on
        return switch.state_topic, switch.state_payload(on)


def play_end(payload: bytes) -> float | None:
    """The ``end_s`` of a play record on ``<base>/<device>/play``; None for a payload
    that is no record (anyone may publish there: not JSON, nested too deep, no finite
    ``end_s``)."""
    try:
        doc = json.loads(payload)
    except (ValueError, RecursionError):
        return None
    return finite_number(doc.get("end_s")) if isinstance(doc, dict) else None


def replay_recording(options: ReplayOptions) -> dict[str, Any]:
    """Publish the recording; the counts of what was sent (``options``' speed and waits
    are checked when they are built)."""
    device = check_device_pattern(options.device)
    if device != options.device or any(ch in device for ch in "*?["):
        raise GreenlocError(f"--device {options.device!r}: a replay plays one device; give "
                            "its id, not a pattern")
    deployment = read_deployment(options.deployment)
    config = live_config(deployment, options.deployment)
    check_own_topics(config, deployment, f"{options.deployment}: [live]")
    switches = SwitchPlayer(config, deployment, f"{options.deployment}: [[oracles]]")
    events, cameras, play_windows, window_s = _events(deployment, config,
                                                      Path(options.recording), device)
    if not any(e.kind == "rss" for e in events):
        raise GreenlocError(f"{options.recording}: no whole play of RSS to replay (a play is "
                            f"{play_windows} windows of {window_s:g} s)")
    broker = parse_broker(options.broker)
    credentials = read_credentials(options.username, options.password_file, options.insecure)
    shared = _Shared(wanted={c: True for c in cameras})
    client = make_client("", credentials, broker, options.ca_file, clean_session=True)
    play_topic = config.topic(device, "play")
    status_topic = config.topic("status")

    def on_message(_c: Any, _u: Any, m: Any) -> None:
        with shared.lock:
            if m.topic == play_topic:
                if m.retain and shared.connections < 2:
                    return  # a record of an earlier run, not of this replay's plays
                end = play_end(m.payload)
                if end is not None:
                    shared.play_ends.append(end)
            elif m.topic == status_topic:
                shared.online = m.payload == b"online"
                shared.status = m.payload.decode("utf-8", "replace")
            else:
                echo = switches.command(m.topic, m.payload, shared.wanted)
                if echo is not None and options.answer:
                    client.publish(*echo, qos=1)
            shared.lock.notify_all()

    def on_connect(c: Any, _u: Any, _f: Any, reason: Any, _p: Any) -> None:
        with shared.lock:
            if reason.is_failure:
                shared.refused = str(reason)
                shared.lock.notify_all()
                return
            shared.connections += 1
            shared.lock.notify_all()
        c.subscribe([*((t, 1) for t in switches.subscriptions()), (play_topic, 1),
                     (status_topic, 1)])

    client.on_message = on_message
    client.on_connect = on_connect
    client.reconnect_delay_set(1, 5)
    player = _Player(client, broker, config, device, cameras, shared, options)
    try:
        player.connect()
        return player.run(events, play_windows, window_s)
    finally:
        client.loop_stop()
        client.disconnect()


class _Player:
    """Paces and publishes the events, keeps the cameras' state, waits for the plays."""

    def __init__(self, client: Any, broker: Broker, config: LiveConfig, device: str,
                 cameras: dict[str, list[_Interval]], shared: _Shared,
                 options: ReplayOptions) -> None:
        self.client = client
        self.broker = broker
        self.config = config
        self.device = device
        self.cameras = cameras
        self.shared = shared
        self.options = options
        self.applied = {c: True for c in cameras}
        self.sent: dict[str, int] = {"rss": 0, "camera": 0, "pir": 0, "door": 0, "tick": 0}
        self.switches = 0
        self.rss_template = Template(config.topics.rss_topic)
        self.pir_template = Template(config.topics.pir_topic)
        self.door_template = Template(config.topics.door_topic)
        self.occupancy_template = Template(config.topics.occupancy_topic)
        self._last: Any = None
        self._events = 0
        self._seq: dict[str, int] = {}

    def connect(self) -> None:
        """Connect (one line if the broker cannot be reached, refuses the credentials or
        does not answer) and, with ``sync``, wait for the service to be online."""
        try:
            self.client.connect(self.broker.host, self.broker.port, 30)
        except (OSError, ssl.SSLError, ValueError) as exc:
            raise GreenlocError(connect_error(self.broker, exc)) from None
        self.client.loop_start()
        shared = self.shared
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        with shared.lock:
            while not shared.connections:
                if shared.refused is not None:
                    raise GreenlocError(f"the broker {self.broker} refused the connection "
                                        f"({shared.refused}); check --username and "
                                        "--password-file")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise GreenlocError(f"no answer from the broker {self.broker} within "
                                        f"{CONNECT_TIMEOUT_S:g} s; is it an MQTT broker?")
                shared.lock.wait(min(left, 0.1))
        warning = password_file_warning(self.options.password_file)
        if warning is not None:
            _log.warning(warning)
        if not self.options.sync:
            return
        status = self.config.topic("status")
        deadline = time.monotonic() + self.options.sync_timeout
        with shared.lock:
            while not shared.online:
                left = deadline - time.monotonic()
                if left <= 0:
                    wait = f"{self.options.sync_timeout:g} s"
                    if shared.status is None:
                        raise GreenlocError(
                            f"no greenloc service online on {self.broker}: nothing came on "
                            f"{status} within {wait}; start greenloc serve first, check that "
                            f"the broker lets this user read {status} (the replay's ACL, "
                            "docs/live.md), or pass --no-sync")
                    raise GreenlocError(
                        f"the greenloc service on {self.broker} is not online ({status} says "
                        f"{shared.status!r} after {wait}); start greenloc serve first, or "
                        "pass --no-sync")
                shared.lock.wait(min(left, 0.2))

    def _publish(self, topic: str, doc: dict[str, Any], kind: str) -> None:
        seq = self._seq[topic] = self._seq.get(topic, 0) + 1
        doc["seq"] = seq  # numbered per topic: the service counts the gaps
        self._last = self.client.publish(topic, json.dumps(doc), qos=1)
        self.sent[kind] += 1

    def _frigate(self, kind: str, camera: str, iv: _Interval, end_s: float | None,
                 t: float) -> None:
        if kind == "new":
            iv.sent_start = t if iv.start_s < t else iv.start_s
            self._events += 1
            iv.event_id = f"{iv.sent_start:.6f}-{camera}-{self._events}"
        start = iv.sent_start
        assert start is not None  # an end follows the new event it ends
        doc = frigate.event(kind, iv.event_id, camera, self.config.topics.camera_label, start,
                            end_s, t, iv.zone)
        if kind == "end":
            iv.sent_start = None
        self._publish(self.config.topics.camera_topic, doc, "camera")

    def _switch_cameras(self, t: float) -> None:
        """Apply the detect commands received so far at replay time ``t``."""
        with self.shared.lock:
            wanted = dict(self.shared.wanted)
        for camera, on in wanted.items():
            if on == self.applied[camera]:
                continue
            self.applied[camera] = on
            self.switches += 1
            for iv in self.cameras[camera]:
                if not on and iv.sent_start is not None:
                    self._frigate("end", camera, iv, t, t)
                elif on and iv.sent_start is None and not iv.done \
                        and iv.start_s < t < iv.end_s:
                    self._frigate("new", camera, iv, None, t)

    def _wait_play(self, end_s: float, n_play: int) -> float:
        """Wait for the service's record of the play ending at ``end_s``; seconds waited."""
        began = time.monotonic()
        deadline = began + self.options.sync_timeout
        with self.shared.lock:
            while not any(e >= end_s - 1e-6 for e in self.shared.play_ends):
                left = deadline - time.monotonic()
                if left <= 0:
                    _log.info(f"no record of play {n_play} (ending at {end_s}) after "
                              f"{self.options.sync_timeout:g} s; going on")
                    break
                self.shared.lock.wait(min(left, 0.2))
        return time.monotonic() - began

    def run(self, events: list[Any], play_windows: int, window_s: float) -> dict[str, Any]:
        t_first = events[0].t
        base = time.monotonic()
        ticks = 0
        plays = 0
        for e in events:
            ahead = base + (e.t - t_first) / self.options.speed - time.monotonic()
            if ahead > 0.001:
                time.sleep(ahead)
            self._switch_cameras(e.t)
            if e.kind == "tick":
                self._publish(self.config.topics.clock_topic, replay_clock.tick(e.t), "tick")
                ticks += 1
                if ticks > 1 and (ticks - 1) % play_windows == 0:
                    plays += 1
                    if self.options.sync:
                        base += self._wait_play(e.t, plays - 1)
            elif e.kind == "rss":
                node, value = e.data
                self._publish(self.rss_template.fill(device=self.device, node=node),
                              espresense.reading(self.device, value, e.t), "rss")
            elif e.kind in ("new", "end"):
                camera, iv = e.data
                if e.kind == "end":
                    iv.done = True
                if not self.applied[camera]:
                    continue
                if e.kind == "new":
                    self._frigate("new", camera, iv, None, e.t)
                elif iv.sent_start is not None:
                    self._frigate("end", camera, iv, iv.end_s, e.t)
            elif e.kind == "door":
                sensor, closed = e.data
                self._publish(self.door_template.fill(sensor=sensor),
                              contact.contact(closed, e.t), "door")
            elif e.kind in ("occ_on", "occ_off"):
                sensor, where = e.data
                self._publish(self.occupancy_template.fill(sensor=sensor),
                              zigbee_occupancy.occupancy(e.kind == "occ_on", where, e.t), "pir")
            else:
                sensor, where = e.data
                self._publish(self.pir_template.fill(sensor=sensor),
                              binary_sensor.state(e.kind == "on", where, e.t), "pir")
        if self._last is not None:
            self._last.wait_for_publish(timeout=self.options.sync_timeout)
        _log.info(f"{self.sent['rss']} RSS readings, {self.sent['camera']} camera "
                  f"events, {self.sent['pir']} PIR states, {plays} plays, "
                  f"{self.switches} camera switches")
        return {**self.sent, "plays": plays, "camera_switches": self.switches}
