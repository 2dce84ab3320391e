"""Frigate: person events of the cameras, and the switch of a camera's detector.

Events come on ``frigate/events`` (``[live] camera_topic``), JSON with ``type``
(``new``, ``update``, ``end``) and the tracked object in ``after``: ``id``,
``camera``, ``label``, ``start_time``, ``end_time``, ``false_positive``. An event
counts when its label is ``[live] camera_label`` and it is no false positive (the
others are counted as ignored: ``other_label``, ``false_positive``). The cameras are
switched by :mod:`greenloc.live.actuators`. The camera names map to the hard oracles by
``[live] camera_sensor``.

Zones: ``[live] camera_zones`` maps a camera's Frigate zones to hard oracles of
their own (each covering the zone's location). An event whose ``current_zones``
holds a listed zone is a detection of that zone's oracle (the first listed zone
it is in); one in no listed zone is the camera's own (when the camera is an
oracle; otherwise the event only leaves the zone it was in: ``oracle`` None). A
detection that moves between zones is closed in the old one and opened in the
new one at the message's time (:class:`~greenloc.live.windowing.OracleTracker`).
"""

from __future__ import annotations

from typing import Any

from greenloc.home.deployment import Deployment
from greenloc.live.config import LiveConfig, camera_names
from greenloc.live.messages import (
    Clock,
    HardDetection,
    Ignore,
    Reject,
    json_object,
    message_time,
    seconds,
)
from greenloc.live.topics import Template

KIND = "camera"
"""The counter of the accepted messages."""

REASONS: dict[str, str] = {
    "unknown_camera": "event from a camera that is not an oracle of the deployment",
    "bad_event": "person event without a valid type, id, start_time or end_time",
    "event_future": "person event whose start_time or end_time is more than a minute "
                    "after the message's time",
}
IGNORED: dict[str, str] = {
    "other_label": "an event of another label than [live] camera_label",
    "false_positive": "an event Frigate marks as a false positive",
    "no_zone": "an event outside the listed zones of a camera that is no oracle itself",
}
"""Why a well-formed Frigate event is of no use (counted as ignored)."""
"""Why a Frigate event is dropped."""

EVENT_TYPES = ("new", "update", "end")
MAX_AHEAD_S = 60.0
"""How far an event's times may lie after the message's time (Frigate's host and the
service's disagreeing a little); later ones would mark the person in the camera's
view for windows to come."""


class FrigateEvents:
    """Reads the person events of the cameras.

    Parameters
    ----------
    config : LiveConfig
        The topic, the label and the camera map.
    deployment : Deployment
        The hard oracles.
    clock : {"wall", "payload"}
        Where time comes from.
    """

    kind = KIND

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock) -> None:
        self.topic = Template(config.topics.camera_topic)
        self.clock: Clock = clock
        self.label = config.topics.camera_label
        index = {o.name: k for k, o in enumerate(deployment.oracles)}
        self._oracle = {cam: index[o] for cam, o in camera_names(config, deployment).items()}
        self._zones = {cam: {zone: index[o] for zone, o in zones.items()}
                       for cam, zones in config.names.camera_zones.items()}

    def subscriptions(self) -> list[str]:
        """The events topic."""
        return [self.topic.text]

    def claims(self, slots: dict[str, str]) -> bool:
        """The events topic is Frigate's."""
        return True

    def parse(self, slots: dict[str, str], payload: bytes,
              now_s: float) -> HardDetection | None:
        """The detection, None for another label or a false positive, or
        :class:`Reject`."""
        doc = json_object(payload)
        t = message_time(doc, self.clock, now_s)
        kind = doc.get("type")
        after = doc.get("after")
        if kind not in EVENT_TYPES or not isinstance(after, dict):
            raise Reject("bad_event", f"type {kind!r}, after {type(after).__name__}")
        camera = after.get("camera")
        if not isinstance(camera, str) or (camera not in self._oracle
                                           and camera not in self._zones):
            raise Reject("unknown_camera", f"camera {camera!r}")
        if after.get("label") != self.label:
            raise Ignore("other_label", f"label {after.get('label')!r}")
        if after.get("false_positive"):
            raise Ignore("false_positive", f"event {after.get('id')!r}")
        oracle = self._oracle.get(camera)
        zones = self._zones.get(camera)
        if zones:
            current = after.get("current_zones")
            hit = [zones[z] for z in current if isinstance(z, str) and z in zones] \
                if isinstance(current, list) else []
            if hit:
                oracle = hit[0]
            elif oracle is None and kind == "new":
                raise Ignore("no_zone", f"camera {camera!r}, zones {current!r}")
        event_id = after.get("id")
        if not isinstance(event_id, str) or not event_id:
            raise Reject("bad_event", f"id {event_id!r}")
        start = seconds(after.get("start_time"), "start_time", "bad_event")
        end = None
        if kind == "end":
            end = seconds(after.get("end_time"), "end_time", "bad_event")
            if end < start:
                raise Reject("bad_event", f"end_time {end} before start_time {start}")
        if max(start, start if end is None else end) > t + MAX_AHEAD_S:
            raise Reject("event_future", f"start_time {start:g}, end_time {end}: more than "
                         f"{MAX_AHEAD_S:g} s after the message's time {t:g}")
        return HardDetection(t, oracle, event_id, start, end)


def event(kind: str, event_id: str, camera: str, label: str, start_s: float,
          end_s: float | None, t: float, zone: str | None = None) -> dict[str, Any]:
    """The payload Frigate sends for one event of a tracked object (with the replay's
    ``timestamp``), in ``zone`` if given."""
    zones = [] if zone is None else [zone]
    after = {"id": event_id, "camera": camera, "label": label, "start_time": start_s,
             "end_time": end_s, "false_positive": False, "frame_time": t,
             "current_zones": zones, "entered_zones": zones}
    return {"type": kind, "before": after, "after": after, "timestamp": t}
