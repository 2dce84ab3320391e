"""Zigbee2MQTT door contacts as weak oracles.

Zigbee2MQTT publishes a device's whole state on ``zigbee2mqtt/<friendly name>``
(``[live] door_topic``) whenever any of it is reported: a JSON object whose
``contact`` is ``true`` while the contact is closed and ``false`` when open,
beside ``battery``, ``linkquality``, ``voltage``, ... (ignored). A door that opens
or closes marks the person at the door's location for ``[live]
door_hold_seconds`` (:class:`~greenloc.live.messages.WeakState` with ``hold_s``);
a state that repeats the last one (a battery report) marks nothing. The door names
map to the weak oracles of sensor ``door`` by ``[live] door_sensor``; the service
subscribes to those doors' topics only (every other Zigbee device publishes beside
them).
"""

from __future__ import annotations

from typing import Any

from greenloc.home.deployment import Deployment
from greenloc.live.adapters.sensors import NamedSensors
from greenloc.live.config import LiveConfig, door_names
from greenloc.live.messages import (
    Clock,
    Reject,
    WeakState,
    json_object,
    message_time,
)

KIND = "door"
"""The counter of the accepted messages."""

REASONS: dict[str, str] = {
    "missing_contact": "a door contact's state without a true/false contact field",
}
"""Why a door contact's message is dropped (and ``unknown_sensor``)."""


class ZigbeeContacts(NamedSensors):
    """Reads the door contacts' states.

    Parameters
    ----------
    config : LiveConfig
        The topic, the door map and the hold time.
    deployment : Deployment
        The weak oracles of sensor ``door`` and the location each covers (one).
    clock : {"wall", "payload"}
        Where time comes from.
    """

    kind = KIND

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock) -> None:
        super().__init__(config.topics.door_topic, door_names(config, deployment), deployment,
                         clock, "door")
        self.hold_s = config.readings.door_hold_seconds

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> WeakState:
        """The door's state (``on``: open), or :class:`Reject`."""
        sensor, oracle = self.sensor_of(slots)
        doc = json_object(payload)
        contact = doc.get("contact")
        if not isinstance(contact, bool):
            raise Reject("missing_contact", f"door {sensor!r}: contact {contact!r}")
        t = message_time(doc, self.clock, now_s)
        return WeakState(t, oracle, not contact, self._covers[oracle][0], self.hold_s)


def contact(closed: bool, t: float) -> dict[str, Any]:
    """The payload of a door's state (with the replay's ``timestamp``)."""
    return {"contact": closed, "timestamp": t}
