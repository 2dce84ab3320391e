"""Home Assistant binary sensors: PIR motion sensors as weak oracles.

A PIR publishes its state on ``home/pir/<sensor>`` (``[live] pir_topic``): ``ON`` /
``OFF`` (Home Assistant's binary-sensor convention), ``on`` / ``off`` (Home
Assistant's state of a binary sensor, as its ``mqtt_statestream`` publishes it),
or a JSON object with ``state`` (any of those) or ``occupancy`` (true / false, as
Zigbee2MQTT writes it) and optionally ``location`` (for a PIR covering several
locations) and ``timestamp``. It is active from ``ON`` to ``OFF``. The PIR names map to the weak
oracles of sensor ``pir`` by ``[live] pir_sensor``.
"""

from __future__ import annotations

from typing import Any

from greenloc.home.deployment import Deployment
from greenloc.live.adapters.sensors import NamedSensors
from greenloc.live.config import LiveConfig, pir_names
from greenloc.live.messages import (
    Clock,
    Reject,
    WeakState,
    json_object,
    message_time,
    weak_location,
)

KIND = "pir"
"""The counter of the accepted messages."""

REASONS: dict[str, str] = {
    "unknown_sensor": "a weak sensor's message from a sensor that is not an oracle of the "
                      "deployment",
    "bad_payload": "a binary sensor's payload is neither ON/OFF, on/off nor a JSON state or "
                   "occupancy",
}
"""Why a binary sensor's message is dropped."""

STATES = {"ON": True, "OFF": False, "on": True, "off": False}


class BinarySensors(NamedSensors):
    """Reads the PIRs' states.

    Parameters
    ----------
    config : LiveConfig
        The topic and the PIR map.
    deployment : Deployment
        The weak oracles and the locations they cover.
    clock : {"wall", "payload"}
        Where time comes from.
    """

    kind = KIND

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock) -> None:
        super().__init__(config.topics.pir_topic, pir_names(config, deployment), deployment, clock,
                         "PIR")

    def subscriptions(self) -> list[str]:
        """Any sensor's topic (one subscription for every PIR)."""
        return [self.topic.fill(sensor="+")]

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> WeakState:
        """The PIR's state, or :class:`Reject`."""
        sensor, oracle = self.sensor_of(slots)
        doc: dict[str, Any] | None = None
        text = payload.strip()
        state: object
        if text.startswith(b"{"):
            doc = json_object(payload)
            state = doc.get("state", doc.get("occupancy"))
        else:
            state = text.decode("utf-8", "replace")
        if isinstance(state, bool):
            on = state
        elif isinstance(state, str) and state in STATES:
            on = STATES[state]
        else:
            raise Reject("bad_payload", f"PIR state {state!r}")
        t = message_time(doc, self.clock, now_s)
        where = None if doc is None else doc.get("location")
        location = weak_location(where, self._covers[oracle], self._locations, sensor, on)
        return WeakState(t, oracle, on, location)


def state(on: bool, location: str | None, t: float) -> dict[str, Any]:
    """The JSON payload of a state (with the replay's ``timestamp``); ``location`` for a
    PIR covering several locations."""
    doc: dict[str, Any] = {"state": "ON" if on else "OFF", "timestamp": t}
    if location is not None:
        doc["location"] = location
    return doc
