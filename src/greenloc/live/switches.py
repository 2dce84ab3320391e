"""How the service switches each oracle over MQTT: its ``actuator`` read into an
:class:`Actuator`.

The home's format (:mod:`greenloc.home.deployment`) carries what switches an oracle
(its actuator type, which decides what switching it off cuts) and, for a switch (a
smart plug), the switch as ``deployment.toml`` describes it; this module owns the MQTT
side of it: the keys of a switch (:data:`SWITCH_KEYS`), the firmware conventions that
expand a device's name into them (:data:`SWITCH_PRESETS`), and the rules of a topic
name (:data:`TOPIC_WILDCARDS`). Its messages name the file, the line and the oracle,
as the format's own do.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment, Oracle

SWITCH_KEYS = ("command_topic", "payload_on", "payload_off", "state_topic", "state_on",
               "state_off", "state_key")
"""The keys of an MQTT switch (``actuator = { type = "switch", ... }``)."""
SWITCH_PRESETS: dict[str, Callable[[str], dict[str, str]]] = {
    "tasmota": lambda device: {
        "command_topic": f"cmnd/{device}/POWER", "payload_on": "ON", "payload_off": "OFF",
        "state_topic": f"stat/{device}/POWER", "state_on": "ON", "state_off": "OFF",
        "state_key": ""},
    "zigbee2mqtt": lambda device: {
        "command_topic": f"zigbee2mqtt/{device}/set", "payload_on": '{"state": "ON"}',
        "payload_off": '{"state": "OFF"}', "state_topic": f"zigbee2mqtt/{device}",
        "state_on": "ON", "state_off": "OFF", "state_key": "state"},
}
"""MQTT switches by their firmware's conventions (the names the format accepts,
:data:`greenloc.home.deployment.SWITCH_PRESET_NAMES`), from the device's topic name: a Tasmota
plug (``cmnd/<device>/POWER`` with ``ON``/``OFF``, its state on ``stat/<device>/POWER``)
and a Zigbee2MQTT plug (``zigbee2mqtt/<device>/set`` with ``{"state": "ON"}``, its state
the ``state`` of the JSON on ``zigbee2mqtt/<device>``)."""
TOPIC_WILDCARDS = re.compile(r"[+#\x00]")
"""What an MQTT topic name (not a filter) must not hold: its wildcards and NUL."""


@dataclass(frozen=True)
class Actuator:
    """How an oracle is switched on and off (``actuator`` of an ``[[oracles]]`` entry).

    Attributes
    ----------
    type : {"frigate_detect", "frigate_camera", "switch", "never"}
        ``frigate_detect``: the object detection of the oracle's Frigate camera
        (``frigate/<camera>/detect/set``, confirmed by ``.../detect/state``): off, only the
        detector's inference stops. ``frigate_camera``: Frigate's whole processing of the
        camera (``frigate/<camera>/enabled/set`` and ``.../enabled/state``): off, its
        decoding and detection stop. ``switch``: an MQTT switch (a smart plug) that powers
        the whole camera or sensor: the topics and payloads below. ``never``: not switched,
        always on (its energy is fixed).
    command_topic, payload_on, payload_off : str
        A switch's command topic and the payloads that turn it on and off.
    state_topic, state_on, state_off : str
        The topic on which the switch reports its state, and the states on and off.
    state_key : str
        The key of the state in a JSON state payload (``""``: the whole payload is the
        state).
    """

    type: str = "never"
    command_topic: str = ""
    payload_on: str = ""
    payload_off: str = ""
    state_topic: str = ""
    state_on: str = ""
    state_off: str = ""
    state_key: str = ""

    def table(self) -> dict[str, str] | None:
        """A switch's table in ``deployment.toml`` (None for the other actuators)."""
        if self.type != "switch":
            return None
        return {"type": "switch", **{k: getattr(self, k) for k in SWITCH_KEYS}}


def switched_by(oracle: Oracle, actuator: Actuator) -> Oracle:
    """``oracle`` switched by ``actuator`` (its type, and a switch's table)."""
    return replace(oracle, actuator=actuator.type, switch=actuator.table())


def actuators(deployment: Deployment) -> dict[str, Actuator]:
    """Each oracle's actuator, by oracle name, checked.

    Raises
    ------
    GreenlocError
        For a switch without its device or its keys, with unknown keys, a topic with a
        wildcard, its command topic as its state topic, equal on and off payloads; the
        message names the file, the line and the oracle where the deployment was read
        from a file.
    """
    return {o.name: actuator_of(o, deployment.locate("oracles", i, "actuator", o.name))
            for i, o in enumerate(deployment.oracles)}


def actuator_of(oracle: Oracle, where: str) -> Actuator:
    """The actuator of ``oracle``, checked; ``where`` prefixes the messages."""
    if oracle.switch is None:
        return Actuator(oracle.actuator)
    actuator = _switch(oracle.switch, where)
    _check_switch(actuator, where)
    return actuator


def _switch(value: str | Mapping[str, object], where: str) -> Actuator:
    """A switch as ``deployment.toml`` describes it (its name already one the format
    knows): a convention's name (refused: it needs its device), or a table."""
    if isinstance(value, str):
        raise GreenlocError(f"{where}: {value!r} needs its device: write actuator = "
                            f"{{ type = {value!r}, "
                            + ("device = \"<plug>\" }" if value != "switch"
                               else ", ".join(f"{k} = ..." for k in SWITCH_KEYS) + " }"))
    table = dict(value)
    kind = str(table.pop("type"))
    if kind in SWITCH_PRESETS:
        device = table.pop("device", None)
        if table:
            raise GreenlocError(f"{where}: unknown key(s) {', '.join(sorted(table))}; a "
                                f"{kind} switch takes type and device")
        if not isinstance(device, str) or not device or "/" in device \
                or TOPIC_WILDCARDS.search(device):
            raise GreenlocError(f"{where}: device must be the {kind} device's topic name (one "
                                f"topic level), got {device!r}")
        return Actuator("switch", **SWITCH_PRESETS[kind](device))
    unknown = sorted(set(table) - set(SWITCH_KEYS))
    if unknown:
        raise GreenlocError(f"{where}: unknown key(s) {', '.join(unknown)}; a switch takes "
                            f"type, {', '.join(SWITCH_KEYS)}")
    values: dict[str, str] = {}
    for key in SWITCH_KEYS:
        given = table.get(key, "")
        if not isinstance(given, str) or (not given and key != "state_key"):
            raise GreenlocError(f"{where}: a switch needs {key} (a non-empty string), got "
                                f"{given!r}")
        values[key] = given
    return Actuator("switch", **values)


def _check_switch(actuator: Actuator, where: str) -> None:
    """The MQTT rules of a switch: one topic each, a state topic of its own, on and off
    told apart."""
    for key in ("command_topic", "state_topic"):
        if TOPIC_WILDCARDS.search(getattr(actuator, key)):
            raise GreenlocError(f"{where}: {key} {getattr(actuator, key)!r} must be one MQTT "
                                "topic, without '+', '#' or NUL")
    if actuator.command_topic == actuator.state_topic:
        raise GreenlocError(f"{where}: command_topic and state_topic are both "
                            f"{actuator.command_topic!r}; the service would take its own "
                            "command for the switch's confirmation")
    if actuator.payload_on == actuator.payload_off or actuator.state_on == actuator.state_off:
        raise GreenlocError(f"{where}: a switch's on and off payloads (and states) must differ")
