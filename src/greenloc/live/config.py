"""The ``[live]`` table of a deployment: topics, name maps and limits of the service.

Every key is optional; the defaults speak the conventions of a home MQTT stack
(ESPresense nodes, Frigate, Home Assistant binary sensors and discovery,
Zigbee2MQTT door contacts). See ``docs/live.md`` for the table with every key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Annotated, Any

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.switches import TOPIC_WILDCARDS
from greenloc.settings import Composed, Flag, Key, Typed, flat_keys, read, settings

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


def check_topic_name(value: str, what: str) -> str:
    """A topic name (or one level of it) without MQTT wildcards."""
    if not isinstance(value, str) or not value or TOPIC_WILDCARDS.search(value):
        raise GreenlocError(f"{what} must be a non-empty MQTT topic without '+', '#' or NUL, "
                            f"got {value!r}")
    return value


@dataclass(frozen=True)
class Topic(Typed):
    """An MQTT topic without wildcards holding each placeholder of ``holds`` once, as a
    whole level, and no other."""

    holds: tuple[str, ...] = ()

    def typed(self, name: str, value: Any) -> str:
        """The topic, or a refusal naming the key."""
        text = check_topic_name(value, name)
        levels = text.split("/")
        for held in self.holds:
            if levels.count("{" + held + "}") != 1:
                raise GreenlocError(f"{name} {text!r} must hold {{{held}}} once, as a whole "
                                    "topic level")
        stray = [lv for lv in levels if ("{" in lv or "}" in lv)
                 and lv.strip("{}") not in self.holds]
        if stray:
            raise GreenlocError(
                f"{name} {text!r}: unknown placeholder {stray[0]!r}; it may hold "
                f"{', '.join('{' + n + '}' for n in self.holds) or 'none'}")
        return text

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        held = ", ".join("{" + n + "}" for n in self.holds)
        return "an MQTT topic" + (f" with {held}, each a whole level" if held else "")


class Label(Typed):
    """A non-empty string."""

    def typed(self, name: str, value: Any) -> str:
        """The text, or a refusal naming the key."""
        if not isinstance(value, str) or not value:
            raise GreenlocError(f"{name} must be a non-empty string")
        return value

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "a non-empty string"


def _level(name: Any, key: str) -> str:
    """A map's key: one topic level."""
    check_topic_name(name, f"{key} key")
    if "/" in name:
        raise GreenlocError(f"{key}: {name!r} must be one topic level (no '/')")
    return str(name)


class NameMap(Typed):
    """A table of names, each key one topic level (its values, names of the deployment,
    are checked against it by :func:`live_config`)."""

    def typed(self, name: str, value: Any) -> dict[str, Any]:
        """The table, or a refusal naming the key."""
        if not isinstance(value, Mapping):
            raise GreenlocError(f"{name} must be a table of names, got {value!r}")
        return {_level(level, name): target for level, target in value.items()}

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "a table of one-level names"


class ZoneMaps(Typed):
    """A table of cameras (one topic level each), each a table of zone = hard oracle."""

    def typed(self, name: str, value: Any) -> dict[str, dict[str, Any]]:
        """The tables, or a refusal naming the key."""
        if not isinstance(value, Mapping):
            raise GreenlocError(f"{name} must be a table of cameras, each a table of zone = "
                                f"hard oracle, got {value!r}")
        return {_level(camera, name): NameMap().typed(f"{name}.{camera}", zones)
                for camera, zones in value.items()}

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "a table of cameras, each a table of zone = hard oracle"


class Patterns(Typed):
    """Device ids or ``fnmatch`` patterns (each checked by :func:`check_device_pattern`)."""

    type_text = "list of str"

    def typed(self, name: str, value: Any) -> tuple[str, ...]:
        """The ids, or a refusal naming the key."""
        if not isinstance(value, list | tuple) or not all(isinstance(d, str) for d in value):
            raise GreenlocError(f"{name} must be a list of device ids or patterns")
        return tuple(value)

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "device ids or patterns, one topic level each"


class OracleNames(Typed):
    """Names of oracles (the deployment's: :func:`live_config`)."""

    type_text = "list of str"

    def typed(self, name: str, value: Any) -> tuple[str, ...]:
        """The names, or a refusal naming the key."""
        if not isinstance(value, list | tuple) or not all(isinstance(n, str) for n in value):
            raise GreenlocError(f"{name} must be a list of oracle names, got {value!r}")
        return tuple(value)

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "hard oracles of the deployment"


class States(Typed):
    """A table of oracle = one of :data:`SAFE_STATES`."""

    def typed(self, name: str, value: Any) -> dict[str, str]:
        """The table, or a refusal naming the key."""
        if not isinstance(value, Mapping) or any(v not in SAFE_STATES for v in value.values()):
            raise GreenlocError(f"{name} must be a table of hard oracle = "
                                f"{' | '.join(repr(v) for v in SAFE_STATES)}, got {value!r}")
        return {str(k): str(v) for k, v in value.items()}

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return f"a table of hard oracle = {', '.join(SAFE_STATES[:-1])} or {SAFE_STATES[-1]}"


@dataclass(frozen=True)
class Within(Typed):
    """A number from ``low`` to ``high`` (NaN refused); ``whole``: a whole one."""

    low: float
    high: float
    whole: bool = False

    def typed(self, name: str, value: Any) -> float:
        """The number (an int when whole), or a refusal naming the key."""
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not self.low <= value <= self.high:  # NaN fails both
            raise GreenlocError(f"{name} must be a number in [{self.low:g}, {self.high:g}], "
                                f"got {value!r}")
        if self.whole and not float(value).is_integer():
            raise GreenlocError(f"{name} must be a whole number, got {value!r}")
        return int(value) if self.whole else float(value)

    def text(self, integer: bool) -> str:
        """The range as the docs show it."""
        return f"[{self.low:g}, {self.high:g}]"


class OpenUnit(Typed):
    """A probability strictly between 0 and 1."""

    def typed(self, name: str, value: Any) -> float:
        """The probability, or a refusal naming the key."""
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not 0.0 < value < 1.0:
            raise GreenlocError(f"{name} must be in (0, 1), got {value!r}")
        return float(value)

    def text(self, integer: bool) -> str:
        """The range as the docs show it."""
        return "(0, 1)"


_DAY_S = 86_400.0


@settings
class LiveTopics:
    """The MQTT topics the service reads and writes, and the Frigate label of the person.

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
    base_topic : str
        Prefix of everything the service publishes (``<base>/<device>/location``,
        ``<base>/status``, ...).
    discovery_prefix : str
        Home Assistant's MQTT discovery prefix.
    camera_label : str
        The Frigate label that counts as a detection of the person.
    """

    rss_topic: Annotated[str, Key(
        str, Topic(("device", "node")),
        "RSS topic; `{device}` and `{node}` each a whole level")] = \
        "espresense/devices/{device}/{node}"
    camera_topic: Annotated[str, Key(
        str, Topic(),
        "person events")] = "frigate/events"
    pir_topic: Annotated[str, Key(
        str, Topic(("sensor",)),
        "PIR states")] = "home/pir/{sensor}"
    door_topic: Annotated[str, Key(
        str, Topic(("sensor",)),
        "door contacts' states (one subscription per door)")] = "zigbee2mqtt/{sensor}"
    occupancy_topic: Annotated[str, Key(
        str, Topic(("sensor",)),
        "a Zigbee2MQTT motion sensor's topic")] = "zigbee2mqtt/{sensor}"
    clock_topic: Annotated[str, Key(
        str, Topic(),
        "a replay's clock (payload clock only)")] = "greenloc/clock"
    detect_topic: Annotated[str, Key(
        str, Topic(("camera",)),
        "a camera's detector switch (actuator `frigate_detect`)")] = "frigate/{camera}/detect/set"
    detect_state_topic: Annotated[str, Key(
        str, Topic(("camera",)),
        "where Frigate confirms it")] = "frigate/{camera}/detect/state"
    enabled_topic: Annotated[str, Key(
        str, Topic(("camera",)),
        "Frigate's processing of a camera (actuator `frigate_camera`)")] = \
        "frigate/{camera}/enabled/set"
    enabled_state_topic: Annotated[str, Key(
        str, Topic(("camera",)),
        "where Frigate confirms it")] = "frigate/{camera}/enabled/state"
    base_topic: Annotated[str, Key(
        str, Topic(),
        "prefix of the service's own topics")] = "greenloc"
    discovery_prefix: Annotated[str, Key(
        str, Topic(),
        "Home Assistant's discovery prefix")] = "homeassistant"
    camera_label: Annotated[str, Key(
        str, Label(),
        "the Frigate label of the person")] = "person"


@settings
class LiveNames:
    """The home's names on the broker (nodes, cameras, sensors, zones) and the devices it
    tracks.

    Attributes
    ----------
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
    """

    node_ap: Annotated[dict[str, str], Key(
        dict, NameMap(),
        "node name -> access point (identity for the others)")] = field(default_factory=dict)
    camera_sensor: Annotated[dict[str, str], Key(
        dict, NameMap(),
        "Frigate camera -> hard oracle (identity for the others)")] = field(default_factory=dict)
    pir_sensor: Annotated[dict[str, str], Key(
        dict, NameMap(),
        "PIR name -> weak oracle of sensor `pir` (identity for the others)")] = \
        field(default_factory=dict)
    door_sensor: Annotated[dict[str, str], Key(
        dict, NameMap(),
        "door name (Zigbee2MQTT friendly name) -> weak oracle of sensor `door` (identity for the "
        "others)")] = field(default_factory=dict)
    occupancy_sensor: Annotated[dict[str, str], Key(
        dict, NameMap(),
        "Zigbee2MQTT motion sensor name -> weak oracle of sensor `pir` (only those listed are read "
        "there)")] = field(default_factory=dict)
    camera_zones: Annotated[dict[str, dict[str, str]], Key(
        dict, ZoneMaps(),
        "Frigate camera -> {zone "
        "-> hard oracle}: detections in a zone are its oracle's")] = field(default_factory=dict)
    devices: Annotated[tuple[str, ...], Key(
        str, Patterns(),
        "devices when `--device` is not given")] = ()
    max_devices: Annotated[int, Key(
        int, Within(1, 10_000, whole=True),
        "most devices tracked")] = 256


@settings
class LiveReadings:
    """How the readings are weighed and watched: the weak sensors' evidence, a door's
    hold, the payload clock's jump, the counters and the silence warnings.

    Attributes
    ----------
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
    """

    pir_hit_prob: Annotated[float | None, Key(
        float, OpenUnit(),
        "an explicit override of the model folder's weak sensors' table: a symmetric table with "
        "this hit probability "
        "(none: the folder's table, or no weak evidence without one)", optional=True)] = None
    door_hold_seconds: Annotated[float, Key(
        float, Within(0.001, 3_600.0),
        "how long a door's opening or closing marks the person at the door's location")] = 10.0
    max_clock_jump_seconds: Annotated[float, Key(
        float, Within(0.001, 30 * _DAY_S),
        "payload clock: the largest step ahead accepted")] = 3600.0
    stats_seconds: Annotated[float, Key(
        float, Within(0.1, _DAY_S),
        "how often the counters are published")] = 10.0
    silence_warning_seconds: Annotated[float, Key(
        float, Within(0.001, 30 * _DAY_S),
        "a warning when a subscribed topic brings no message for this long")] = 900.0


@settings
class LiveSafety:
    """The switches at rest: the cameras never switched and each one's safe state.

    Attributes
    ----------
    exclude : tuple of str
        Hard oracles (cameras) never switched: their camera stays as it is (on), its
        energy is booked always on.
    safe_state : dict of str to str
        Hard oracle -> ``"on"`` (the default), ``"off"`` or ``"leave"``: what its
        camera's detector is set to when the service stops (a camera with several
        oracles takes ``on`` if any says so).
    safe_when_away : bool
        While no device is present (every one away, or none seen yet) the switches
        take their ``safe_state`` (on by default: a security camera watches the empty
        home); false: they follow the devices' controllers whatever their presence.
    """

    exclude: Annotated[tuple[str, ...], Key(
        str, OracleNames(),
        "hard oracles whose camera is never switched (booked always on)")] = ()
    safe_state: Annotated[dict[str, str], Key(
        dict, States(),
        "hard oracle -> `on` (the default), `off` or `leave`: its switch's state when the service "
        "stops and while no device is present "
        "(a switch takes `on` if any of its oracles says so)")] = field(default_factory=dict)
    safe_when_away: Annotated[bool, Key(
        bool, Flag(),
        "the switches take their `safe_state` while no device is present (\"Nobody home, and "
        "downtime\"); false: they follow the devices' modes")] = True


@settings
class LivePresence:
    """What is published of each device and when: the lag of its estimate, when it is away,
    forgotten and announced, and its corrections.

    Attributes
    ----------
    lag_windows : int
        The location published for each window is its fixed-lag smoothed estimate,
        this many windows late (0: the filtered estimate, at once). The default 5 (5 s
        late with 1 s windows) took SPHERE's live room accuracy from 87.9 % to 90.7 % and
        its room changes per hour from 143 to 94 (docs/live.md, "Fixed lag").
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

    lag_windows: Annotated[int, Key(
        int, Within(0, 600, whole=True),
        "the published estimate is each window's, smoothed on this many windows after it, "
        "published as many windows late; 0: the filtered estimate, at once (\"Fixed lag\")")] = 5
    away_seconds: Annotated[float, Key(
        float, Within(0.001, 30 * _DAY_S),
        "a device not heard for this long is away (estimates stop, the sensor expires, the tracker "
        "is `not_home`)")] = 30.0
    forget_seconds: Annotated[float, Key(
        float, Within(0.001, 365 * _DAY_S),
        "a device not heard for this long is removed from Home Assistant; at least "
        "`away_seconds`")] = 3600.0
    announce_nodes: Annotated[int, Key(
        int, Within(1, 1_000, whole=True),
        "a device is announced to Home Assistant once readings of it came from this many access "
        "points (at most the deployment's), or `announce_readings` readings in all, within "
        "`announce_seconds`")] = 2
    announce_readings: Annotated[int, Key(
        int, Within(1, 100_000, whole=True),
        "see `announce_nodes`")] = 3
    announce_seconds: Annotated[float, Key(
        float, Within(0.001, 3_600.0),
        "see `announce_nodes`")] = 5.0
    teach_seconds: Annotated[float, Key(
        float, Within(0.001, _DAY_S),
        "the span of a correction that gives none: the last this many seconds")] = 10.0
    teach_per_minute: Annotated[int, Key(
        int, Within(1, 600, whole=True),
        "most corrections taken per device in any 60 s; more are refused (`teach_flood`)")] = 6


@settings
class LiveCommands:
    """How a switch's command is confirmed on its state topic.

    Attributes
    ----------
    confirm_seconds : float
        How long a switch has to confirm a command on its state topic before the command
        is sent again.
    confirm_tries : int
        How many times a command is sent before the switch is counted unconfirmed (and
        its energy booked from the last state it confirmed).
    """

    confirm_seconds: Annotated[float, Key(
        float, Within(0.1, 3_600.0),
        "how long a switch has to confirm a command before it is sent again")] = 5.0
    confirm_tries: Annotated[int, Key(
        int, Within(1, 100, whole=True),
        "sends of a command before the switch is counted unconfirmed")] = 3


@settings
class LiveConfig:
    """How the service meets the broker: what it reads, what it writes, and its limits.

    Its keys, one flat ``[live]`` table, are those of its parts by concern
    (:class:`LiveTopics`, :class:`LiveNames`, :class:`LiveReadings`, :class:`LiveSafety`,
    :class:`LivePresence`, :class:`LiveCommands`), each read from its part
    (``config.topics.rss_topic``); built in Python from the same flat keys
    (``LiveConfig(lag_windows=0)``).
    """

    topics: Annotated[LiveTopics, Composed()] = LiveTopics()
    names: Annotated[LiveNames, Composed()] = LiveNames()
    readings: Annotated[LiveReadings, Composed()] = LiveReadings()
    safety: Annotated[LiveSafety, Composed()] = LiveSafety()
    presence: Annotated[LivePresence, Composed()] = LivePresence()
    commands: Annotated[LiveCommands, Composed()] = LiveCommands()

    def topic(self, *parts: str) -> str:
        """``<base_topic>/<part>/...``."""
        return "/".join((self.topics.base_topic, *parts))




NUMBER_RANGES: dict[str, tuple[float, float]] = {
    name: (key.range.low, key.range.high) for name, key in flat_keys(LiveConfig).items()
    if isinstance(key.range, Within)}
"""The bounds of every ``[live]`` number (counts; seconds): the work stays finite."""


def live_config(deployment: Deployment, source: str | os.PathLike[str] | None = None
                ) -> LiveConfig:
    """Check the deployment's ``[live]`` table and build its :class:`LiveConfig` (each
    key by its own :class:`~greenloc.settings.Key`, then the names against the
    deployment); errors name ``source`` (the deployment's file), else the deployment."""
    table: dict[str, Any] = dict(deployment.live)
    where = (f"{source}: [live]" if source is not None
             else f"deployment {deployment.name!r}: [live]")
    hard = oracle_names(deployment, CAMERA)
    if "exclude" in table:
        names = table["exclude"]
        if not isinstance(names, list) or any(n not in hard for n in names):
            raise GreenlocError(f"{where}: exclude must be a list of hard oracles (cameras) "
                                f"of the deployment ({', '.join(hard) or 'none'}), got "
                                f"{names!r}")
    if "safe_state" in table:
        states = table["safe_state"]
        if not isinstance(states, Mapping) or any(
                k not in hard or v not in SAFE_STATES for k, v in states.items()):
            raise GreenlocError(f"{where}: safe_state must be a table of hard oracle = "
                                f"{' | '.join(repr(v) for v in SAFE_STATES)}, got {states!r}")
    config, _ = read(LiveConfig, [(table, where)], parse=False)
    names = config.names
    config = replace(config, names=replace(
        names, devices=tuple(check_device_pattern(d) for d in names.devices)))
    _check_maps(config, deployment, where)
    if config.presence.forget_seconds < config.presence.away_seconds:
        presence = config.presence
        raise GreenlocError(f"{where}: forget_seconds ({presence.forget_seconds:g}) must be at "
                            f"least away_seconds ({presence.away_seconds:g})")
    zoned = set(zone_oracles(config)) & set(config.names.camera_sensor.values())
    if zoned:
        raise GreenlocError(f"{where}: {', '.join(sorted(zoned))} is both a camera "
                            "(camera_sensor) and a camera's zone (camera_zones); name it once")
    _check_oracles(deployment, where)
    _check_names(config, deployment, where)
    return config


def _check_maps(config: LiveConfig, deployment: Deployment, where: str) -> None:
    """Every name map's values name oracles (or access points) of the deployment, and no
    hard oracle is two cameras' zone."""
    pir, cameras = oracle_names(deployment, PIR), oracle_names(deployment, CAMERA)
    maps = [("node_ap", config.names.node_ap, deployment.ap_names, "an access point"),
            ("camera_sensor", config.names.camera_sensor, cameras, "a hard oracle (camera)"),
            ("pir_sensor", config.names.pir_sensor, pir, "a weak oracle of sensor 'pir'"),
            ("door_sensor", config.names.door_sensor, oracle_names(deployment, DOOR),
             "a weak oracle of sensor 'door'"),
            ("occupancy_sensor", config.names.occupancy_sensor, pir,
             "a weak oracle of sensor 'pir'")]
    maps += [(f"camera_zones.{camera}", zones, cameras, "a hard oracle (camera)")
             for camera, zones in config.names.camera_zones.items()]
    for key, mapping, known, what in maps:
        for name, target in mapping.items():
            if target not in known:
                raise GreenlocError(f"{where}: {key}: {name!r} maps to {target!r}, which is "
                                    f"not {what} of the deployment "
                                    f"({', '.join(known) or 'none'})")
    targets = [o for zones in config.names.camera_zones.values() for o in zones.values()]
    twice = sorted({t for t in targets if targets.count(t) > 1})
    if twice:
        raise GreenlocError(f"{where}: camera_zones: {', '.join(twice)} named for more "
                            "than one zone")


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
    return _identity_plus(config.names.node_ap, deployment.ap_names)


def zone_oracles(config: LiveConfig) -> dict[str, tuple[str, str]]:
    """Hard oracle -> (Frigate camera, zone) of the oracles that are a camera's zone."""
    return {o: (camera, zone) for camera, zones in config.names.camera_zones.items()
            for zone, o in zones.items()}


def camera_names(config: LiveConfig, deployment: Deployment) -> dict[str, str]:
    """Frigate camera name -> hard oracle name (the camera's own; a camera's zones are
    oracles of their own, :func:`zone_oracles`)."""
    zoned = zone_oracles(config)
    return _identity_plus(config.names.camera_sensor,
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
    return _identity_plus(config.names.pir_sensor, oracle_names(deployment, PIR))


def door_names(config: LiveConfig, deployment: Deployment) -> dict[str, str]:
    """Door contact name -> weak oracle name (the oracles of sensor ``door``)."""
    return _identity_plus(config.names.door_sensor, oracle_names(deployment, DOOR))
