"""Zigbee2MQTT occupancy (PIR) sensors as weak oracles.

Zigbee2MQTT publishes a motion sensor's whole state on ``zigbee2mqtt/<friendly name>``
(``[live] occupancy_topic``) whenever any of it is reported: a JSON object whose
``occupancy`` is ``true`` while motion is seen and ``false`` once the sensor's
timeout passed, beside ``battery``, ``illuminance``, ``linkquality``, ... (ignored).
The sensor is active from ``true`` to ``false`` (a repeated ``true``, as in a battery
report, changes nothing). Only the friendly names listed in ``[live]
occupancy_sensor`` (name -> a weak oracle of sensor ``pir``) are read, each on its
own topic; a sensor covering several locations names the location in a
``location`` field.
"""

from __future__ import annotations

from typing import Any

from greenloc.home.deployment import Deployment
from greenloc.live.adapters.sensors import NamedSensors
from greenloc.live.config import LiveConfig
from greenloc.live.messages import (
    Clock,
    Reject,
    WeakState,
    json_object,
    message_time,
    weak_location,
)

KIND = "pir"
"""The counter of the accepted messages (a PIR, whatever its convention)."""

REASONS: dict[str, str] = {
    "missing_occupancy": "a Zigbee2MQTT motion sensor's state without a true/false "
                         "occupancy field",
}
"""Why an occupancy message is dropped (and ``unknown_sensor``)."""


class ZigbeeOccupancy(NamedSensors):
    """Reads the Zigbee2MQTT motion sensors' occupancy.

    Parameters
    ----------
    config : LiveConfig
        The topic and the ``occupancy_sensor`` map.
    deployment : Deployment
        The weak oracles and the locations they cover.
    clock : {"wall", "payload"}
        Where time comes from.
    """

    kind = KIND

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock) -> None:
        super().__init__(config.topics.occupancy_topic, config.names.occupancy_sensor,
                         deployment, clock, "motion sensor")

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> WeakState:
        """The sensor's state, or :class:`Reject`."""
        sensor, oracle = self.sensor_of(slots)
        doc = json_object(payload)
        occupancy = doc.get("occupancy")
        if not isinstance(occupancy, bool):
            raise Reject("missing_occupancy", f"sensor {sensor!r}: occupancy {occupancy!r}")
        t = message_time(doc, self.clock, now_s)
        location = weak_location(doc.get("location"), self._covers[oracle], self._locations,
                                 sensor, occupancy)
        return WeakState(t, oracle, occupancy, location)


def occupancy(on: bool, location: str | None, t: float) -> dict[str, Any]:
    """The payload of a sensor's state (with the replay's ``timestamp``)."""
    doc: dict[str, Any] = {"occupancy": on, "timestamp": t}
    if location is not None:
        doc["location"] = location
    return doc
