"""The ``[live]`` table of a deployment: topics, name maps and limits of the service.

Every key is optional; the defaults speak the conventions of a home MQTT stack
(ESPresense nodes, Frigate, Home Assistant binary sensors and discovery,
Zigbee2MQTT door contacts). See ``docs/live.md`` for the table with every key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.switches import TOPIC_WILDCARDS

SAFE_STATES = ("on", "off", "leave")
"""A switch's state on stop (``[live] safe_state``), in order of precedence."""

CAMERA = (True, "camera")
PIR = (False, "pir")
DOOR = (False, "door")
"""The oracles an adapter reads: (hard, the deployment's ``sensor`` type)."""


def oracle_names(deployment: Deployment, role: tuple[bool, str]) -> tuple[str, ...]:
    """The names of the deployment's oracles of one role (:data:`CAMERA`, :data:`PIR`,
    :data:`DOOR`)."""
    hard, kind = role
    return tuple(o.name for o in deployment.oracles if o.is_hard == hard and o.sensor == kind)


@dataclass(frozen=True)
class LiveConfig:
    """How the service meets the broker: what it reads, what it writes, and its limits.

    Attributes
    ----------
    rss_topic : str
        Topic of one RSS reading, with ``{device}`` and ``{node}`` (ESPresense:
        ``espresense/devices/{device}/{node}``, JSON with ``rssi``).
    camera_topic : str
        Topic of the person events (Frigate: ``frigate/events``).
    pir_topic : str
        Topic of one PIR's state, with ``{sensor}`` (payload ``ON``/``OFF``, the
        Home Assistant binary-sensor convention, or JSON with ``state``).
    door_topic : str
        Topic of one door contact, with ``{sensor}`` (Zigbee2MQTT:
        ``zigbee2mqtt/{sensor}``, JSON with ``contact``, false when open).
    occupancy_topic : str
        Topic of one Zigbee2MQTT motion sensor, with ``{sensor}`` (JSON with
        ``occupancy``), for the sensors of ``occupancy_sensor``.
    clock_topic : str
        Topic of the clock ticks a replay sends (read with ``--clock payload``).
    detect_topic : str
        Topic that switches a camera's detector, with ``{camera}`` (Frigate:
        ``frigate/{camera}/detect/set``, payload ``ON``/``OFF``), for the oracles whose
        actuator is ``frigate_detect``.
    detect_state_topic : str
        Where Frigate confirms it (``frigate/{camera}/detect/state``, ``ON``/``OFF``).
    enabled_topic, enabled_state_topic : str
        Likewise for a whole Frigate camera (actuator ``frigate_camera``):
        ``frigate/{camera}/enabled/set`` and ``frigate/{camera}/enabled/state``.
    confirm_seconds : float
        How long a switch has to confirm a command on its state topic before the command
        is sent again.
    confirm_tries : int
        How many times a command is sent before the switch is counted unconfirmed (and
        its energy booked from the last state it confirmed).
    base_topic : str
        Prefix of everything the service publishes (``<base>/<device>/location``,
        ``<base>/status``, ...).
    discovery_prefix : str
        Home Assistant's MQTT discovery prefix.
    camera_label : str
        The Frigate label that counts as a detection of the person.
    node_ap : dict of str to str
        Node name (in the RSS topic) -> access point of the deployment; every
        access point not named here is its own node name.
    camera_sensor : dict of str to str
        Frigate camera name -> hard oracle of the deployment; every hard oracle
        not named here is its own camera name.
    pir_sensor : dict of str to str
        PIR name (in the PIR topic) -> weak oracle of the deployment with sensor
        ``pir``; likewise.
    door_sensor : dict of str to str
        Door contact name (in the door topic) -> weak oracle with sensor
        ``door``; likewise.
    occupancy_sensor : dict of str to str
        Zigbee2MQTT motion sensor name (in the occupancy topic) -> weak oracle with
        sensor ``pir``; only those listed are read there (no identity default).
    camera_zones : dict of str to dict of str to str
        Frigate camera -> {zone -> hard oracle}: an event of that camera in a listed
        zone (``current_zones``) is a detection of the zone's oracle (covering the
        zone's location) instead of the camera's own.
    devices : tuple of str
        Device ids (or ``fnmatch`` patterns, ``*`` for any) to localise when the
        command line names none.
    max_devices : int
        Most devices the service tracks at once (a wildcard cannot make it grow
        without bound).
    pir_hit_prob : float or None
        An explicit override of the weak sensors' evidence model: the hit
        probability of a symmetric table; None: the model folder's fitted table
        (``weak_table.npy``), and no weak evidence when it has none.
    door_hold_seconds : float
        How long an opening or closing of a door contact marks the person at the
        door's location.
    max_clock_jump_seconds : float
        With the payload clock, a timestamp further than this ahead of the
        service's clock is refused (a bad clock would otherwise close every play
        up to it).
    stats_seconds : float
        How often the counters are published and logged.
    silence_warning_seconds : float
        A warning when a subscribed topic brings no message for this long (once per
        silence).
    exclude : tuple of str
        Hard oracles (cameras) never switched: their camera stays as it is (on), its
        energy is booked always on.
    safe_state : dict of str to str
        Hard oracle -> ``"on"`` (the default), ``"off"`` or ``"leave"``: what its
        camera's detector is set to when the service stops (a camera with several
        oracles takes ``on`` if any says so).
    lag_windows : int
        The location published for each window is its fixed-lag smoothed estimate,
        this many windows late (0: the filtered estimate, at once). The default 5 (5 s
        late with 1 s windows) took SPHERE's live room accuracy from 87.9 % to 90.7 % and
        its room changes per hour from 143 to 94 (docs/live.md, "Fixed lag").
    safe_when_away : bool
        While no device is present (every one away, or none seen yet) the switches
        take their ``safe_state`` (on by default: a security camera watches the empty
        home); false: they follow the devices' controllers whatever their presence.
    away_seconds : float
        A device not heard for this long is away: its estimates stop, Home Assistant's
        sensor expires and its tracker says ``not_home``.
    forget_seconds : float
        A device not heard for this long is removed from Home Assistant (empty retained
        discovery configs) until it is heard again.
    announce_nodes : int
        A device is announced to Home Assistant (discovery, presence) once readings of it
        came from this many access points (at most the deployment's) within
        ``announce_seconds``, or ``announce_readings`` readings in all: one stray
        reading creates no entity.
    announce_readings : int
        See ``announce_nodes``.
    announce_seconds : float
        See ``announce_nodes``.
    teach_seconds : float
        The span of a correction that gives none (``<base>/<device>/teach``, a location
        name alone): the last this many seconds up to its time.
    teach_per_minute : int
        Most corrections taken per device in any 60 s of the messages' clock; more are
        refused (``teach_flood``).
    """

    rss_topic: str = "espresense/devices/{device}/{node}"
    camera_topic: str = "frigate/events"
    pir_topic: str = "home/pir/{sensor}"
    door_topic: str = "zigbee2mqtt/{sensor}"
    occupancy_topic: str = "zigbee2mqtt/{sensor}"
    clock_topic: str = "greenloc/clock"
    detect_topic: str = "frigate/{camera}/detect/set"
    detect_state_topic: str = "frigate/{camera}/detect/state"
    enabled_topic: str = "frigate/{camera}/enabled/set"
    enabled_state_topic: str = "frigate/{camera}/enabled/state"
    base_topic: str = "greenloc"
    discovery_prefix: str = "homeassistant"
    camera_label: str = "person"
    node_ap: dict[str, str] = field(default_factory=dict)
    camera_sensor: dict[str, str] = field(default_factory=dict)
    pir_sensor: dict[str, str] = field(default_factory=dict)
    door_sensor: dict[str, str] = field(default_factory=dict)
    occupancy_sensor: dict[str, str] = field(default_factory=dict)
    camera_zones: dict[str, dict[str, str]] = field(default_factory=dict)
    devices: tuple[str, ...] = ()
    max_devices: int = 256
    pir_hit_prob: float | None = None
    door_hold_seconds: float = 10.0
    max_clock_jump_seconds: float = 3600.0
    stats_seconds: float = 10.0
    silence_warning_seconds: float = 900.0
    exclude: tuple[str, ...] = ()
    safe_state: dict[str, str] = field(default_factory=dict)
    safe_when_away: bool = True
    lag_windows: int = 5
    away_seconds: float = 30.0
    forget_seconds: float = 3600.0
    announce_nodes: int = 2
    announce_readings: int = 3
    announce_seconds: float = 5.0
    teach_seconds: float = 10.0
    teach_per_minute: int = 6
    confirm_seconds: float = 5.0
    confirm_tries: int = 3

    def topic(self, *parts: str) -> str:
        """``<base_topic>/<part>/...``."""
        return "/".join((self.base_topic, *parts))


_KEYS = tuple(LiveConfig.__dataclass_fields__)
_TEMPLATES = {"rss_topic": ("device", "node"), "pir_topic": ("sensor",),
              "door_topic": ("sensor",), "occupancy_topic": ("sensor",),
              "detect_topic": ("camera",), "detect_state_topic": ("camera",),
              "enabled_topic": ("camera",), "enabled_state_topic": ("camera",),
              "camera_topic": (), "clock_topic": (),
              "base_topic": (), "discovery_prefix": ()}


def check_topic_name(value: str, what: str) -> str:
    """A topic name (or one level of it) without MQTT wildcards."""
    if not isinstance(value, str) or not value or TOPIC_WILDCARDS.search(value):
        raise GreenlocError(f"{what} must be a non-empty MQTT topic without '+', '#' or NUL, "
                            f"got {value!r}")
    return value


def _template(key: str, value: object, where: str) -> str:
    text = check_topic_name(value, f"{where}: {key}")  # type: ignore[arg-type]
    wanted = _TEMPLATES[key]
    levels = text.split("/")
    for name in wanted:
        if levels.count("{" + name + "}") != 1:
            raise GreenlocError(f"{where}: {key} {text!r} must hold {{{name}}} once, as a "
                                "whole topic level")
    stray = [lv for lv in levels if ("{" in lv or "}" in lv)
             and lv.strip("{}") not in wanted]
    if stray:
        raise GreenlocError(f"{where}: {key} {text!r}: unknown placeholder {stray[0]!r}; "
                            f"it may hold {', '.join('{' + n + '}' for n in wanted) or 'none'}")
    return text


def _name_map(key: str, value: object, known: tuple[str, ...], what: str,
              where: str) -> dict[str, str]:
    if not isinstance(value, Mapping):
        raise GreenlocError(f"{where}: {key} must be a table of names, got {value!r}")
    out: dict[str, str] = {}
    for name, target in value.items():
        check_topic_name(name, f"{where}: {key} key")
        if "/" in name:
            raise GreenlocError(f"{where}: {key}: {name!r} must be one topic level (no '/')")
        if target not in known:
            raise GreenlocError(f"{where}: {key}: {name!r} maps to {target!r}, which is not "
                                f"{what} of the deployment ({', '.join(known) or 'none'})")
        out[str(name)] = str(target)
    return out


_DAY_S = 86_400.0
NUMBER_RANGES: dict[str, tuple[float, float]] = {
    "max_devices": (1, 10_000), "confirm_tries": (1, 100), "teach_per_minute": (1, 600),
    "announce_nodes": (1, 1_000), "announce_readings": (1, 100_000), "lag_windows": (0, 600),
    "confirm_seconds": (0.1, 3_600.0), "stats_seconds": (0.1, _DAY_S),
    "door_hold_seconds": (0.001, 3_600.0), "teach_seconds": (0.001, _DAY_S),
    "announce_seconds": (0.001, 3_600.0), "max_clock_jump_seconds": (0.001, 30 * _DAY_S),
    "silence_warning_seconds": (0.001, 30 * _DAY_S), "away_seconds": (0.001, 30 * _DAY_S),
    "forget_seconds": (0.001, 365 * _DAY_S)}
"""The bounds of every ``[live]`` number (counts; seconds): the work stays finite."""


def _number(key: str, value: object, where: str, *, integer: bool = False) -> float:
    lo, hi = NUMBER_RANGES[key]
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not lo <= value <= hi:  # NaN fails both
        raise GreenlocError(f"{where}: {key} must be a number in [{lo:g}, {hi:g}], got "
                            f"{value!r}")
    if integer and not float(value).is_integer():
        raise GreenlocError(f"{where}: {key} must be a whole number, got {value!r}")
    return float(value)


def live_config(deployment: Deployment, source: str | os.PathLike[str] | None = None
                ) -> LiveConfig:
    """Check the deployment's ``[live]`` table and build its :class:`LiveConfig`;
    errors name ``source`` (the deployment's file), else the deployment."""
    table: dict[str, Any] = dict(deployment.live)
    where = (f"{source}: [live]" if source is not None
             else f"deployment {deployment.name!r}: [live]")
    unknown = sorted(set(table) - set(_KEYS))
    if unknown:
        raise GreenlocError(f"{where}: unknown key(s) {', '.join(unknown)}; valid keys: "
                            f"{', '.join(_KEYS)}")
    values: dict[str, Any] = {}
    for key in _TEMPLATES:
        if key in table:
            values[key] = _template(key, table[key], where)
    if "camera_label" in table:
        if not isinstance(table["camera_label"], str) or not table["camera_label"]:
            raise GreenlocError(f"{where}: camera_label must be a non-empty string")
        values["camera_label"] = table["camera_label"]
    for key, known, what in (("node_ap", deployment.ap_names, "an access point"),
                             ("camera_sensor", oracle_names(deployment, CAMERA),
                              "a hard oracle (camera)"),
                             ("pir_sensor", oracle_names(deployment, PIR),
                              "a weak oracle of sensor 'pir'"),
                             ("door_sensor", oracle_names(deployment, DOOR),
                              "a weak oracle of sensor 'door'"),
                             ("occupancy_sensor", oracle_names(deployment, PIR),
                              "a weak oracle of sensor 'pir'")):
        if key in table:
            values[key] = _name_map(key, table[key], known, what, where)
    if "camera_zones" in table:
        zones = table["camera_zones"]
        if not isinstance(zones, Mapping):
            raise GreenlocError(f"{where}: camera_zones must be a table of cameras, each a "
                                f"table of zone = hard oracle, got {zones!r}")
        values["camera_zones"] = {}
        targets: list[str] = []
        for camera, zone_map in zones.items():
            check_topic_name(camera, f"{where}: camera_zones key")
            if "/" in camera:
                raise GreenlocError(f"{where}: camera_zones: {camera!r} must be one topic "
                                    "level (no '/')")
            values["camera_zones"][str(camera)] = _name_map(
                f"camera_zones.{camera}", zone_map, oracle_names(deployment, CAMERA),
                "a hard oracle (camera)", where)
            targets += values["camera_zones"][str(camera)].values()
        twice = sorted({t for t in targets if targets.count(t) > 1})
        if twice:
            raise GreenlocError(f"{where}: camera_zones: {', '.join(twice)} named for more "
                                "than one zone")
    if "devices" in table:
        devices = table["devices"]
        if not isinstance(devices, list) or not all(isinstance(d, str) for d in devices):
            raise GreenlocError(f"{where}: devices must be a list of device ids or patterns")
        values["devices"] = tuple(check_device_pattern(d) for d in devices)
    for key in ("max_devices", "confirm_tries", "teach_per_minute", "announce_nodes",
                "announce_readings", "lag_windows"):
        if key in table:
            values[key] = int(_number(key, table[key], where, integer=True))
    if "pir_hit_prob" in table:
        p = table["pir_hit_prob"]
        if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 < p < 1.0:
            raise GreenlocError(f"{where}: pir_hit_prob must be in (0, 1), got {p!r}")
        values["pir_hit_prob"] = float(p)
    for key in ("max_clock_jump_seconds", "stats_seconds", "door_hold_seconds",
                "silence_warning_seconds", "away_seconds", "forget_seconds",
                "teach_seconds", "confirm_seconds", "announce_seconds"):
        if key in table:
            values[key] = _number(key, table[key], where)
    hard = oracle_names(deployment, CAMERA)
    if "exclude" in table:
        names = table["exclude"]
        if not isinstance(names, list) or any(n not in hard for n in names):
            raise GreenlocError(f"{where}: exclude must be a list of hard oracles (cameras) "
                                f"of the deployment ({', '.join(hard) or 'none'}), got "
                                f"{names!r}")
        values["exclude"] = tuple(str(n) for n in names)
    if "safe_when_away" in table:
        if not isinstance(table["safe_when_away"], bool):
            raise GreenlocError(f"{where}: safe_when_away must be true or false, got "
                                f"{table['safe_when_away']!r}")
        values["safe_when_away"] = table["safe_when_away"]
    if "safe_state" in table:
        states = table["safe_state"]
        if not isinstance(states, Mapping) or any(
                k not in hard or v not in SAFE_STATES for k, v in states.items()):
            raise GreenlocError(f"{where}: safe_state must be a table of hard oracle = "
                                f"{' | '.join(repr(v) for v in SAFE_STATES)}, got {states!r}")
        values["safe_state"] = {str(k): str(v) for k, v in states.items()}
    config = LiveConfig(**values)
    if config.forget_seconds < config.away_seconds:
        raise GreenlocError(f"{where}: forget_seconds ({config.forget_seconds:g}) must be at "
                            f"least away_seconds ({config.away_seconds:g})")
    zoned = set(zone_oracles(config)) & set(config.camera_sensor.values())
    if zoned:
        raise GreenlocError(f"{where}: {', '.join(sorted(zoned))} is both a camera "
                            "(camera_sensor) and a camera's zone (camera_zones); name it once")
    _check_oracles(deployment, where)
    _check_names(config, deployment, where)
    return config


def _check_oracles(deployment: Deployment, where: str) -> None:
    """Every oracle is one an adapter reads: a hard camera, a weak PIR, a weak door
    contact covering one location."""
    for o in deployment.oracles:
        role = (o.is_hard, o.sensor)
        if role not in (CAMERA, PIR, DOOR):
            raise GreenlocError(f"{where}: oracle {o.name!r} is a {o.kind} {role[1]}; the live "
                                "service reads hard cameras (Frigate), weak PIRs (binary "
                                "sensors) and weak door contacts (Zigbee2MQTT)")
        if role == DOOR and len(o.covers) != 1:
            raise GreenlocError(f"{where}: door contact {o.name!r} covers {len(o.covers)} "
                                "locations; a door marks the person at one")


def check_device_pattern(pattern: str) -> str:
    """A device id or an ``fnmatch`` pattern: one topic level, no MQTT wildcard but ``+``
    alone (read as ``*``)."""
    if pattern == "+":
        return "*"
    if not isinstance(pattern, str) or not pattern or "/" in pattern \
            or TOPIC_WILDCARDS.search(pattern):
        raise GreenlocError(f"device {pattern!r} must be one topic level: no '/', '#', NUL, "
                            "and '+' only alone (any device)")
    return pattern


def _check_names(config: LiveConfig, deployment: Deployment, where: str) -> None:
    """Every name that ends up in a topic level is one level."""
    maps = (("access point", node_names(config, deployment).keys()),
            ("camera", camera_names(config, deployment).keys()),
            ("PIR", pir_names(config, deployment).keys()),
            ("door", door_names(config, deployment).keys()))
    for what, names in maps:
        for name in names:
            if "/" in name or TOPIC_WILDCARDS.search(name):
                raise GreenlocError(
                    f"{where}: the {what} name {name!r} cannot be a topic level; map it to a "
                    "topic-safe name in node_ap, camera_sensor, pir_sensor or door_sensor")


def _identity_plus(mapping: dict[str, str], names: tuple[str, ...]) -> dict[str, str]:
    mapped = set(mapping.values())
    out = {n: n for n in names if n not in mapped}
    out.update(mapping)
    return out


def node_names(config: LiveConfig, deployment: Deployment) -> dict[str, str]:
    """Node name -> access point name (the map, plus identity for the others)."""
    return _identity_plus(config.node_ap, deployment.ap_names)


def zone_oracles(config: LiveConfig) -> dict[str, tuple[str, str]]:
    """Hard oracle -> (Frigate camera, zone) of the oracles that are a camera's zone."""
    return {o: (camera, zone) for camera, zones in config.camera_zones.items()
            for zone, o in zones.items()}


def camera_names(config: LiveConfig, deployment: Deployment) -> dict[str, str]:
    """Frigate camera name -> hard oracle name (the camera's own; a camera's zones are
    oracles of their own, :func:`zone_oracles`)."""
    zoned = zone_oracles(config)
    return _identity_plus(config.camera_sensor,
                          tuple(o for o in oracle_names(deployment, CAMERA) if o not in zoned))


def camera_oracles(config: LiveConfig, deployment: Deployment) -> dict[str, list[str]]:
    """Frigate camera -> its hard oracles (its own and its zones')."""
    out: dict[str, list[str]] = {}
    for camera, oracle in camera_names(config, deployment).items():
        out.setdefault(camera, []).append(oracle)
    for oracle, (camera, _) in zone_oracles(config).items():
        out.setdefault(camera, []).append(oracle)
    return out


def pir_names(config: LiveConfig, deployment: Deployment) -> dict[str, str]:
    """PIR name -> weak oracle name (the oracles of sensor ``pir``)."""
    return _identity_plus(config.pir_sensor, oracle_names(deployment, PIR))


def door_names(config: LiveConfig, deployment: Deployment) -> dict[str, str]:
    """Door contact name -> weak oracle name (the oracles of sensor ``door``)."""
    return _identity_plus(config.door_sensor, oracle_names(deployment, DOOR))
