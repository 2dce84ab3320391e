"""The user's corrections: ``<base>/<device>/teach`` (Home Assistant's select, or any
client).

A payload is either a location name alone (``kitchen``: the device's wearer is
there now, and was for the last ``[live] teach_seconds``), which is what the Home
Assistant select of the device sends, or a JSON object::

    {"location": "kitchen", "start": 1700000000.0, "end": 1700000060.0,
     "timestamp": 1700000065.0}

``location`` is required; ``start`` and ``end`` (seconds, the messages' clock) are
the span, ``end`` defaulting to the message's time and ``start`` to ``end`` minus
``teach_seconds``; ``timestamp`` is the message's time with ``--clock payload`` (a
correction there needs it: a location name alone is refused, ``missing_timestamp``).

Refused, counted by reason and never learned: an unknown location
(``teach_unknown_location``), a span that ends (or starts) after the message's
time (``teach_future``), a span whose start is not before its end
(``teach_reversed``), a span longer than a day (``teach_too_long``), more than
``[live] teach_per_minute`` corrections of one device in 60 s (``teach_flood``), a
payload that is neither a name nor such an object (``teach_bad_payload``). The
tracking core refuses, in turn, a correction of a device it does not track
(``teach_unknown_device``) and one whose span ends before the device's first play
that is not yet learned (``teach_applied``).
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any

from greenloc.home.deployment import Deployment
from greenloc.live.config import LiveConfig
from greenloc.live.messages import (
    Clock,
    Correction,
    Reject,
    clock_text,
    json_object,
    message_time,
    seconds,
    span_text,
)
from greenloc.live.topics import DeviceFilter, Template

KIND = "teach"
"""The counter of the accepted corrections."""

REASONS: dict[str, str] = {
    "teach_bad_payload": "a correction is neither a location name nor a JSON object with "
                         "location",
    "teach_unknown_location": "a correction names a location the deployment does not have",
    "teach_future": "a correction's span ends or starts after the message's time",
    "teach_reversed": "a correction's span does not start before it ends",
    "teach_too_long": "a correction's span is longer than a day",
    "teach_flood": "more corrections of one device than teach_per_minute in 60 s (or of "
                   "more than 10000 devices)",
    "teach_unknown_device": "a correction of a device the service does not track (yet)",
    "teach_applied": "a correction's span ends before the device's plays still to learn",
}
"""Why a correction is refused."""

MAX_SPAN_S = 86_400.0
"""The longest span a correction may give (a longer one is a slip: milliseconds, or a
start of 0)."""
FLOOD_WINDOW_S = 60.0
"""The stretch of the messages' clock ``[live] teach_per_minute`` counts over."""
MAX_FLOOD_DEVICES = 10_000
"""Most devices whose recent corrections are remembered (``--device '*'``: a sender
inventing ids cannot grow it without bound); beyond, the quiet ones are forgotten."""


class Teach:
    """Reads the corrections of the devices the service localises.

    Parameters
    ----------
    config : LiveConfig
        The base topic, ``teach_seconds`` and ``teach_per_minute``.
    deployment : Deployment
        The locations.
    clock : {"wall", "payload"}
        Where time comes from.
    devices : DeviceFilter
        The devices to localise (a correction of another device is not the service's).
    """

    kind = KIND

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock,
                 devices: DeviceFilter) -> None:
        self.topic = Template(f"{config.topics.base_topic}/{{device}}/teach")
        self.clock: Clock = clock
        self.devices = devices
        self.locations = deployment.locations
        self.span_s = config.presence.teach_seconds
        self.per_minute = config.presence.teach_per_minute
        self._recent: dict[str, deque[float]] = {}

    def subscriptions(self) -> list[str]:
        """Every device's teach topic."""
        return [self.topic.fill(device="+")]

    def claims(self, slots: dict[str, str]) -> bool:
        """The teach topics are the service's own."""
        return True

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> Correction | None:
        """The correction, None for a device that is not the service's, or
        :class:`~greenloc.live.messages.Reject`."""
        device = slots["device"]
        if not self.devices(device):
            return None
        try:
            correction = self._read(device, payload, now_s)
        except Reject as exc:
            exc.device = device
            raise
        self._flood(correction)
        return correction

    def _read(self, device: str, payload: bytes, now_s: float) -> Correction:
        text = payload.strip()
        doc: dict[str, Any] | None = None
        if text.startswith(b"{"):
            doc = json_object(payload)
            where = doc.get("location")
        else:
            try:
                where = json.loads(text) if text.startswith(b'"') else text.decode("utf-8")
            except (ValueError, UnicodeDecodeError):
                where = None
        if not isinstance(where, str) or not where:
            raise Reject("teach_bad_payload", f"no location name in {payload[:80]!r}")
        if where not in self.locations:
            raise Reject("teach_unknown_location",
                         f"{where!r} is not a location ({', '.join(self.locations)})")
        t = message_time(doc, self.clock, now_s)
        doc = doc or {}
        end = t if doc.get("end") is None else seconds(doc["end"], "end", "teach_bad_payload")
        start = (end - self.span_s if doc.get("start") is None
                 else seconds(doc["start"], "start", "teach_bad_payload"))
        if end > t or start > t:
            raise Reject("teach_future", f"span {span_text(start, end)} ends after the "
                         f"message's time {clock_text(t)}")
        if start >= end:
            raise Reject("teach_reversed", f"span {span_text(start, end)} does not start before it "
                         "ends")
        if end - start > MAX_SPAN_S:
            raise Reject("teach_too_long", f"span of {end - start:g} s, more than "
                         f"{MAX_SPAN_S:g} s")
        return Correction(t, device, self.locations.index(where), start, end)

    def _flood(self, correction: Correction) -> None:
        """Refuse a correction beyond ``teach_per_minute`` in the last 60 s of the device."""
        if correction.device not in self._recent and len(self._recent) >= MAX_FLOOD_DEVICES:
            self._recent = {d: q for d, q in self._recent.items()
                            if q and q[-1] > correction.t - FLOOD_WINDOW_S}
            if len(self._recent) >= MAX_FLOOD_DEVICES:
                raise Reject("teach_flood", f"corrections of {len(self._recent)} devices in "
                             f"the last {FLOOD_WINDOW_S:g} s", correction.device)
        recent = self._recent.setdefault(correction.device, deque())
        while recent and recent[0] <= correction.t - FLOOD_WINDOW_S:
            recent.popleft()
        if len(recent) >= self.per_minute:
            raise Reject("teach_flood", f"{len(recent)} corrections in the last "
                         f"{FLOOD_WINDOW_S:g} s (teach_per_minute {self.per_minute})",
                         correction.device)
        recent.append(correction.t)


def correction(location: str, start_s: float | None = None, end_s: float | None = None,
               t: float | None = None) -> dict[str, Any]:
    """The JSON payload of a correction (``t``: its ``timestamp``, for the payload clock)."""
    doc: dict[str, Any] = {"location": location}
    for key, value in (("start", start_s), ("end", end_s), ("timestamp", t)):
        if value is not None:
            doc[key] = value
    return doc
