"""The actuators: what the service switches, whether the switch happened, and what was on.

A *switch* is one thing the service turns on and off for the home, named by the
oracles' ``actuator`` in ``deployment.toml``: a Frigate camera's detection
(``frigate/<camera>/detect/set``, confirmed on ``frigate/<camera>/detect/state``), a
whole Frigate camera (``enabled/set``, ``enabled/state``), or an MQTT switch (a smart
plug: Tasmota's ``cmnd/<plug>/POWER`` and ``stat/<plug>/POWER``, Zigbee2MQTT's
``zigbee2mqtt/<plug>/set`` and the ``state`` of ``zigbee2mqtt/<plug>``, or any command
and state topic). The oracles of one Frigate camera (its own and its zones') share its
switch, and so do oracles behind one plug; oracles whose actuator is ``never`` and those
of ``[live] exclude`` have none (always on).

The switches follow one wanted state for the whole home (on while any device's
controller asks for S1). A command counts once the switch's state topic confirms it;
until then it is sent again every ``[live] confirm_seconds``, ``[live] confirm_tries``
times in all, and then counted unconfirmed (``stats``, the play log, a log line): a
command the broker's ACL refused, a camera that is offline, a plug that did not answer.
Each switch's confirmed states make a timeline in the service's clock, from which a
play's energy is booked (:meth:`Switchboard.on_seconds`); a switch whose state is not
known yet counts as on (no saving is booked that was not confirmed).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from greenloc.energy import EnergyModel, oracle_energy_j
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.adapters import Inbox
from greenloc.live.config import SAFE_STATES, LiveConfig, camera_oracles
from greenloc.live.stats import Stats
from greenloc.live.switches import actuators
from greenloc.live.topics import DeviceFilter, Template, filter_matches, filters_overlap

Publish = Callable[..., None]


@dataclass(frozen=True)
class Switch:
    """One switch: its topics and payloads, and the oracles it turns on and off.

    Attributes
    ----------
    name : str
        The Frigate camera, or the switch's command topic.
    type : str
        The actuator type (``frigate_detect``, ``frigate_camera``, ``switch``).
    command_topic, payload_on, payload_off : str
        Where and what to send.
    state_topic, state_on, state_off : str
        Where the switch reports its state, and the two states.
    state_key : str
        The key of the state in a JSON state payload (``""``: the payload itself).
    oracles : tuple of str
        The oracles it switches.
    safe : {"on", "off", "leave"}
        Its state on the service's stop.
    """

    name: str
    type: str
    command_topic: str
    payload_on: str
    payload_off: str
    state_topic: str
    state_on: str
    state_off: str
    state_key: str
    oracles: tuple[str, ...]
    safe: str

    def command(self, on: bool) -> tuple[str, str]:
        """(topic, payload) that turns the switch on or off."""
        return self.command_topic, self.payload_on if on else self.payload_off

    def _value(self, payload: bytes) -> str | None:
        try:
            text = payload.decode("utf-8").strip()
        except UnicodeDecodeError:
            return None
        if not self.state_key:
            return text
        try:
            doc = json.loads(text)
        except (ValueError, RecursionError):  # not JSON, or nested too deep to read
            return None
        value = doc.get(self.state_key) if isinstance(doc, dict) else None
        return value if isinstance(value, str) else None

    def read_state(self, payload: bytes) -> bool | None:
        """Whether a state payload says on (None: neither state, e.g. a plug's report of
        something else)."""
        value = self._value(payload)
        return True if value == self.state_on else False if value == self.state_off else None

    def state_payload(self, on: bool) -> str:
        """The state payload the device sends (what a replay plays back)."""
        state = self.state_on if on else self.state_off
        return json.dumps({self.state_key: state}) if self.state_key else state

    def read_command(self, payload: bytes) -> bool | None:
        """Whether a command payload turns the switch on (None: not a command of ours)."""
        text = payload.decode("utf-8", "replace").strip()
        return True if text == self.payload_on.strip() else \
            False if text == self.payload_off.strip() else None


def _safe(config: LiveConfig, oracles: list[str]) -> str:
    states = {config.safety.safe_state.get(o, "on") for o in oracles}
    return next((s for s in SAFE_STATES if s in states), "on")


SERVICE_WRITES = ("location", "play", "stats", "presence")
"""The leaves of ``<base>/<device>/...`` the service publishes (``teach`` it reads)."""


def _reads(config: LiveConfig, deployment: Deployment) -> list[tuple[str, str]]:
    """(topic filter, what for) of the adapters' subscriptions (any device, the replay
    clock included)."""
    inbox = Inbox(config, deployment, "payload", DeviceFilter(("*",)))
    return [(f, f"a topic the service reads for its {a.kind} messages ({f})")
            for a in inbox.adapters for f in a.subscriptions()]


def _writes(config: LiveConfig) -> list[tuple[str, str]]:
    """(topic filter, what for) of what the service publishes."""
    return [(config.topic("status"), f"the service's status topic ({config.topic('status')})"),
            *((config.topic("+", leaf), f"the service's {leaf} topic of a device "
               f"({config.topic('<device>', leaf)})") for leaf in SERVICE_WRITES),
            (f"{config.topics.discovery_prefix}/#", "Home Assistant's discovery topics "
             f"({config.topics.discovery_prefix}/#)")]


def service_topics(config: LiveConfig, deployment: Deployment) -> list[tuple[str, str]]:
    """(topic filter, what for) of every topic the service reads or writes besides the
    switches': its adapters' subscriptions, its status, its devices' topics and Home
    Assistant's discovery."""
    return _reads(config, deployment) + _writes(config)


def check_own_topics(config: LiveConfig, deployment: Deployment, where: str) -> None:
    """Refuse ``[live]`` topics (``where`` names the file and table) under which the
    service would read what it writes itself: no topic it publishes (``base_topic``,
    ``discovery_prefix``) is one it subscribes to for another purpose."""
    reads = _reads(config, deployment)
    for topic_filter, written in _writes(config):
        for read_filter, read in reads:
            if filters_overlap(topic_filter, read_filter):
                raise GreenlocError(
                    f"{where}: {written} meets {read}; the service would read its own "
                    "messages: change base_topic or discovery_prefix, or that topic")


_FRIGATE_KEYS = {"frigate_detect": ("detect_topic", "detect_state_topic"),
                 "frigate_camera": ("enabled_topic", "enabled_state_topic")}
"""The ``[live]`` keys of a Frigate switch's command and state topics."""

_Use = tuple[str, str, str]
"""(topic, "command" or "state", which switch's key names it), for the checks."""


def _check_topics(uses: list[_Use], reserved: list[tuple[str, str]], where: str) -> None:
    """No topic is two switches' (or one's command and another's state), none is one the
    service reads or writes for another purpose."""
    for i, (topic, role, what) in enumerate(uses):
        for other_topic, other_role, other in uses[:i]:
            if topic != other_topic:
                continue
            if role == other_role == "state":
                raise GreenlocError(f"{where}: {what}: state topic {topic!r} is used by two "
                                    f"switches (also {other}); give each its own")
            both = "command" if role == other_role else "command and state"
            raise GreenlocError(
                f"{where}: {what}: {role} topic {topic!r} is also the {other_role} topic of "
                f"{other}; one topic cannot be two switches' {both} (the service would take "
                "its own command for a switch's state): give each switch its own topics")
        for topic_filter, purpose in reserved:
            if filter_matches(topic_filter, topic):
                raise GreenlocError(
                    f"{where}: {what}: {role} topic {topic!r} is taken: {purpose}; a switch needs "
                    "topics of its own: change the switch's topic or that [live] key")


def build_switches(config: LiveConfig, deployment: Deployment,
                   where: str | None = None) -> list[Switch]:
    """The home's switches (none for ``never`` oracles and those of ``[live] exclude``);
    errors name ``where`` (the deployment's file), else the deployment.

    Raises
    ------
    GreenlocError
        For an oracle's switch that is not one (:func:`greenloc.live.switches.actuators`:
        the file, the line and the oracle named), when the oracles of one Frigate camera
        name different actuators, one plug's oracles name different payloads, a topic is
        two switches' (or one's command and another's state), or a switch's topic is one
        the service uses for another purpose (:func:`service_topics`).
    """
    where = where or f"deployment {deployment.name!r}"
    actuator_of = actuators(deployment)
    out: dict[str, Switch] = {}
    uses: list[_Use] = []
    for camera, names in sorted(camera_oracles(config, deployment).items()):
        kinds = {actuator_of[n] for n in names}
        if len(kinds) > 1:
            raise GreenlocError(
                f"{where}: the oracles of Frigate camera {camera!r} "
                f"({', '.join(names)}) name different actuators; one camera is switched one "
                "way: give them the same actuator")
        if set(names) & set(config.safety.exclude):
            continue
        actuator = kinds.pop()
        if actuator.type in _FRIGATE_KEYS:
            keys = _FRIGATE_KEYS[actuator.type]
            command, state = (Template(getattr(config.topics, k)).fill(camera=camera)
                              for k in keys)
            out[camera] = Switch(camera, actuator.type, command, "ON", "OFF", state, "ON",
                                 "OFF", "", tuple(names), _safe(config, names))
            for topic, role, key in ((command, "command", keys[0]), (state, "state", keys[1])):
                uses.append((topic, role, f"Frigate camera {camera!r} ({', '.join(names)}, "
                             f"actuator {actuator.type!r}, [live] {key})"))
    plugs: dict[str, list[str]] = {}
    for o in deployment.oracles:
        if actuator_of[o.name].type == "switch" and o.name not in config.safety.exclude:
            plugs.setdefault(actuator_of[o.name].command_topic, []).append(o.name)
    for topic, names in plugs.items():
        described = {actuator_of[n] for n in names}
        if len(described) > 1:
            raise GreenlocError(f"{where}: the oracles {', '.join(names)} "
                                f"share the command topic {topic!r} with different payloads or "
                                "state topics: describe the plug once, the same way")
        a = described.pop()
        out[topic] = Switch(topic, "switch", topic, a.payload_on, a.payload_off, a.state_topic,
                            a.state_on, a.state_off, a.state_key, tuple(names),
                            _safe(config, names))
        for value, role in ((topic, "command"), (a.state_topic, "state")):
            uses.append((value, role, f"oracle {', '.join(names)}: actuator {role}_topic"))
    _check_topics(uses, service_topics(config, deployment), where)
    return list(out.values())


@dataclass
class _Pending:
    on: bool
    tries: int
    deadline_s: float


class Switchboard:
    """The home's switches: commands, their confirmations, retries and the timeline of
    the confirmed states.

    Parameters
    ----------
    config : LiveConfig
        The topics, ``confirm_seconds``, ``confirm_tries``, ``exclude``, ``safe_state``.
    deployment : Deployment
        The oracles and their actuators.
    publish : callable
        Sends ``(topic, payload, qos=...)`` to the broker.
    log : callable
        Takes one line of log text.
    stats : Stats
        Counts the switches confirmed, retried and unconfirmed.
    """

    def __init__(self, config: LiveConfig, deployment: Deployment, publish: Publish,
                 log: Callable[[str], None], stats: Stats) -> None:
        self.switches = build_switches(config, deployment)
        self.by_state = {s.state_topic: s for s in self.switches}
        self.publish = publish
        self.log = log
        self.stats = stats
        self.confirm_s = config.commands.confirm_seconds
        self.tries = config.commands.confirm_tries
        self._asked: dict[str, bool] = {}
        """Switch -> the state last commanded (a switch already asked for a state is not
        asked again, but after a reconnection)."""
        self.confirmed: dict[str, bool | None] = {s.name: None for s in self.switches}
        self.pending: dict[str, _Pending] = {}
        self.timeline: dict[str, list[tuple[float, bool]]] = {s.name: [] for s in self.switches}
        """Switch -> (service clock, state) at each confirmed change."""
        self.unconfirmed_since = 0
        """Switches counted unconfirmed since the last :meth:`take_unconfirmed`."""

    def subscriptions(self) -> list[str]:
        """The state topics."""
        return sorted(self.by_state)

    # ------------------------------------------------------------ commands
    def switch(self, wanted: bool | None, now_s: float, force: bool = False) -> None:
        """Ask every switch for ``wanted`` (None: its safe state, ``[live] safe_state``; a
        ``leave`` switch is not commanded) when it differs from what was asked last (or
        ``force``, after a reconnection); each is then waited for."""
        targets = [(s, wanted if wanted is not None else s.safe == "on")
                   for s in self.switches if wanted is not None or s.safe != "leave"]
        targets = [(s, on) for s, on in targets if force or self._asked.get(s.name) != on]
        if not targets:
            return
        for s, on in targets:  # all waited for before any answer can come
            self.pending[s.name] = _Pending(on, 1, now_s + self.confirm_s)
            self._asked[s.name] = on
        for s, on in targets:
            self.publish(*s.command(on), qos=1)
        what = "to their safe state (no device present)" if wanted is None else \
            "on" if wanted else "off"
        self.log(f"switches {what}: asked of {', '.join(s.name for s, _ in targets)}; "
                 "waiting for their state")

    def _send(self, s: Switch, on: bool, tries: int, now_s: float) -> None:
        self.pending[s.name] = _Pending(on, tries, now_s + self.confirm_s)
        topic, payload = s.command(on)
        self.publish(topic, payload, qos=1)

    def state(self, topic: str, payload: bytes, clock_s: float) -> bool:
        """Take a state message (True if ``topic`` is a switch's state topic): the state
        at ``clock_s`` (the service's clock) in the timeline, a pending command confirmed."""
        s = self.by_state.get(topic)
        if s is None:
            return False
        on = s.read_state(payload)
        if on is None:
            self.stats.ignore("switch_other_state")
            return True
        pending = self.pending.get(s.name)
        if self.confirmed[s.name] != on:
            line = self.timeline[s.name]
            line.append((max(clock_s, line[-1][0]) if line else clock_s, on))
            if self.confirmed[s.name] is not None and (pending is None or pending.on != on):
                self.log(f"{s.name} turned {'on' if on else 'off'} on {topic}, not by the "
                         f"service (a user, or the device itself): booked "
                         f"{'on' if on else 'off'} from now; the service switches it at its "
                         "next change")
        self.confirmed[s.name] = on
        if pending is not None and pending.on == on:
            del self.pending[s.name]
            self.stats.switches["confirmed"] += 1
            if not self.pending:
                self.log(f"switches {'on' if on else 'off'}: confirmed")
        return True

    def check(self, now_s: float) -> None:
        """Send again each command unconfirmed for ``confirm_seconds``; after
        ``confirm_tries`` sends, count it unconfirmed and say so."""
        for name, p in list(self.pending.items()):
            if now_s < p.deadline_s:
                continue
            s = next(x for x in self.switches if x.name == name)
            if p.tries < self.tries:
                self.stats.switches["retried"] += 1
                self._send(s, p.on, p.tries + 1, now_s)
                continue
            del self.pending[name]
            self.stats.switches["unconfirmed"] += 1
            self.unconfirmed_since += 1
            state = self.confirmed[name]
            self.log(f"warning: {name} {'on' if p.on else 'off'} unconfirmed: no "
                     f"{s.state_on if p.on else s.state_off!r} on {s.state_topic} after "
                     f"{p.tries} command(s) on {s.command_topic}, {self.confirm_s:g} s apart; "
                     f"booked as {'unknown, so on' if state is None else 'on' if state else 'off'}"
                     ": check the device and that the broker lets this user write the "
                     "command topic and read the state topic (docs/live.md, the ACL)")

    def take_unconfirmed(self) -> int:
        """The switches counted unconfirmed since the last call."""
        n, self.unconfirmed_since = self.unconfirmed_since, 0
        return n

    def safe_commands(self) -> list[tuple[str, str]]:
        """(topic, payload) that put every switch in its safe state (``[live]
        safe_state``; on by default), for the service's stop."""
        return [s.command(s.safe == "on") for s in self.switches if s.safe != "leave"]

    # ------------------------------------------------------------ booking
    def on_seconds(self, start_s: float, end_s: float) -> dict[str, tuple[float, int]]:
        """Oracle -> (seconds on, switch-ons) over ``[start_s, end_s)`` from the confirmed
        states; a switch not confirmed yet is on. Oracles without a switch are absent."""
        out: dict[str, tuple[float, int]] = {}
        for s in self.switches:
            line = self.timeline[s.name]
            state = True
            for t, on in line:
                if t < start_s:
                    state = on
            on_s, starts, at = 0.0, 0, start_s
            for t, on in line:
                if not start_s <= t < end_s or on == state:
                    continue
                if state:
                    on_s += t - at
                else:
                    starts += 1
                state, at = on, t
            if state:
                on_s += end_s - at
            for o in s.oracles:
                out[o] = (on_s, starts)
        return out

    def prune(self, before_s: float) -> None:
        """Forget the changes no play from ``before_s`` on needs (the last one before it
        stays: the state then)."""
        for name, line in self.timeline.items():
            old = [i for i, (t, _) in enumerate(line) if t < before_s]
            if len(old) > 1:
                self.timeline[name] = line[old[-1]:]


@dataclass(frozen=True)
class Booking:
    """What a play's energy is booked from, besides the devices' modes.

    Attributes
    ----------
    on_s : dict of str to (float, int)
        Oracle -> (seconds on, switch-ons) in the play, from the confirmed states
        (:meth:`Switchboard.on_seconds`); an oracle absent is on all the play.
    lost : int
        Numbered messages lost in the play (sequence gaps).
    unconfirmed : int
        Switch commands given up unconfirmed in the play.
    """

    on_s: dict[str, tuple[float, int]]
    lost: int = 0
    unconfirmed: int = 0


def share_energy(energy: EnergyModel, play_s: float, booking: Booking,
                 devices: list[str], asked: list[str], first: bool
                 ) -> dict[str, dict[str, Any]]:
    """The home's energy of one play, split among the devices that played it.

    The home's joules are the always-on parts over the play plus each oracle's joules
    from its confirmed state (:func:`greenloc.energy.oracle_energy_j`). The rule of the
    split: the always-on parts and the two baselines evenly among the devices that
    played; the oracles' joules evenly among the devices that asked for them (in S1), or
    among all when none asked (on anyway: never switched, excluded, or unconfirmed).

    Parameters
    ----------
    energy : EnergyModel
        The home's power.
    play_s : float
        The play's length, s.
    booking : Booking
        The oracles' time on, the play's lost messages and unconfirmed switches.
    devices : list of str
        The devices that played it.
    asked : list of str
        Those of them in S1.
    first : bool
        No play was booked before (the always-on baseline pays a switch-on).

    Returns
    -------
    dict
        Device -> ``energy_j`` (its share), ``energy_always_on_j``, ``energy_rss_only_j``
        (its share of the baselines), ``home_energy_j``, ``n_devices``, ``lost``,
        ``unconfirmed`` (the play's, the same for every device).
    """
    oracle_j = math.fsum(oracle_energy_j(s, play_s, *booking.on_s.get(s.name, (play_s, 0)))
                         for s in energy.oracles)
    always_j = energy.always_on_w * play_s
    always_on = (energy.always_on_w + energy.oracle_active_w) * play_s + (
        energy.oracle_switch_on_j if first else 0.0)
    rss_only = energy.rss_only_baseline_j(play_s)
    n = len(devices)
    payers = set(asked) or set(devices)
    return {d: {"energy_j": always_j / n + (oracle_j / len(payers) if d in payers else 0.0),
                "energy_always_on_j": always_on / n, "energy_rss_only_j": rss_only / n,
                "home_energy_j": always_j + oracle_j, "n_devices": n, "lost": booking.lost,
                "unconfirmed": booking.unconfirmed}
            for d in devices}
