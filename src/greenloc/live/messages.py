"""The service's messages below the adapters, in the deployment's terms.

An adapter (:mod:`greenloc.live.adapters`) turns one MQTT convention's payload
into one of four generic messages; nothing past the adapters knows a topic, a
payload field or a sensor brand:

* :class:`RssReading`: a device heard at an access point;
* :class:`HardDetection`: a hard oracle (a camera) saw the person, from
  ``start_s``, until ``end_s`` once the detection ended;
* :class:`WeakState`: a weak oracle's state (a PIR, a door contact, ...);
* :class:`ClockTick`: only time (a replay's clock);
* :class:`Correction`: the user says where the person wearing a device is (a hard
  label for the windows of its span).

A message that breaks a rule raises :class:`Reject` with a reason: the generic
ones are :data:`REASONS`, each adapter adds its own
(:data:`greenloc.live.adapters.REASONS` holds them all). The helpers here read
the parts of a payload every convention shares: a JSON object, and with the
payload clock its ``timestamp``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

MAX_PAYLOAD_BYTES = 64 * 1024
"""Largest payload read, in bytes; a bigger one is dropped unread."""

Clock = Literal["wall", "payload"]
CLOCKS: tuple[Clock, ...] = ("wall", "payload")

REASONS: dict[str, str] = {
    "too_large": f"payload over {MAX_PAYLOAD_BYTES} bytes",
    "malformed_json": "payload is not a JSON object",
    "unknown_location": "a weak sensor names a location its oracle does not cover",
    "no_location": "a weak sensor covering several locations sent no location",
    "missing_timestamp": "payload clock: message without a timestamp field (real sensors "
                         "send none: serve them with --clock wall)",
    "bad_timestamp": "timestamp is not a finite number of seconds",
    "time_backwards": "timestamp before the previous one of the same source",
    "time_jump": "timestamp too far ahead of the service's clock",
    "already_applied": "message of a play that is already applied",
    "duplicate": "a broker's redelivery of a message already taken",
    "device_limit": "a new device beyond max_devices",
}
"""Why a message is dropped, whatever its convention (the keys are the counters' names)."""


class Reject(Exception):
    """A message the service drops.

    Parameters
    ----------
    reason : str
        A key of :data:`greenloc.live.adapters.REASONS` (the counter's name).
    detail : str
        What was wrong, for the log.
    device : str, optional
        The device the message was about (its counters get it too).
    """

    def __init__(self, reason: str, detail: str, device: str | None = None) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
        self.device = device


class Ignore(Reject):
    """A well-formed message the service has no use for (another label, a false
    positive, ...): counted under its reason among the ignored, not logged."""


@dataclass(slots=True)
class RssReading:
    """One RSS reading of ``device`` at access point ``ap`` (index), heard by ``node``."""

    t: float
    device: str
    ap: int
    rss_dbm: float
    node: str


@dataclass(slots=True)
class HardDetection:
    """A hard oracle's detection ``event_id`` of the person from ``start_s``; ended at
    ``end_s`` when ``end_s`` is not None. ``oracle`` None: the detection is in no oracle's
    view any more (it left a camera's zones); one open elsewhere is closed."""

    t: float
    oracle: int | None
    event_id: str
    start_s: float
    end_s: float | None


@dataclass(slots=True)
class WeakState:
    """A weak oracle's state at ``t``: ``on`` (active) or off, at location ``location``
    (a state index).

    With ``hold_s`` None the sensor is active from an ``on`` to the next ``off`` (a
    PIR). With ``hold_s`` set it is momentary: every change of ``on`` marks the person
    at ``location`` for ``hold_s`` seconds (a door contact opened or closed); a
    sensor's first state only sets what a change is measured from.
    """

    t: float
    oracle: int
    on: bool
    location: int
    hold_s: float | None = None


@dataclass(slots=True)
class ClockTick:
    """A replay's clock: no data, only time."""

    t: float


@dataclass(slots=True)
class Correction:
    """A user's correction at ``t``: ``device``'s wearer was at ``location`` (a state
    index) from ``start_s`` to ``end_s`` (``start_s < end_s <= t``)."""

    t: float
    device: str
    location: int
    start_s: float
    end_s: float


Message = RssReading | HardDetection | WeakState | ClockTick | Correction


def finite_number(value: object) -> float | None:
    """A JSON value as a finite float; None for anything else (a bool, a string, NaN, an
    infinity, an integer too large for a float)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def seconds(value: object, what: str, reason: str) -> float:
    """``value`` as a finite number of seconds, or :class:`Reject` with ``reason``."""
    number = finite_number(value)
    if number is None:
        raise Reject(reason, f"{what} is {repr(value)[:40]}, not a finite number of seconds")
    return number


EPOCH_FROM_S = 1e8
"""A time at or after this (1973) reads as a date; an earlier one as seconds (a clock
that starts at 0, a test's or a recording's)."""


def clock_text(t_s: float) -> str:
    """A time of the messages' clock as people read it: the local date and time
    (milliseconds when it has a fraction), or ``<t> s`` before :data:`EPOCH_FROM_S`."""
    if not math.isfinite(t_s) or t_s < EPOCH_FROM_S:
        return f"{t_s:g} s"
    spec = "seconds" if float(t_s).is_integer() else "milliseconds"
    return datetime.fromtimestamp(t_s).isoformat(sep=" ", timespec=spec)


def span_text(start_s: float, end_s: float) -> str:
    """A span of the messages' clock: ``<start> to <end>`` (:func:`clock_text`)."""
    return f"{clock_text(start_s)} to {clock_text(end_s)}"


def message_time(doc: dict[str, Any] | None, clock: Clock, now_s: float) -> float:
    """The message's time: ``now_s`` (wall clock) or the payload's ``timestamp``."""
    if clock == "wall":
        return now_s
    if doc is None or "timestamp" not in doc:
        raise Reject("missing_timestamp", "no timestamp field: --clock payload needs one (a "
                     "replay's); real sensors send none: run serve with --clock wall")
    return seconds(doc["timestamp"], "timestamp", "bad_timestamp")


def json_object(payload: bytes) -> dict[str, Any]:
    """The payload as a JSON object, or :class:`Reject` (``malformed_json``)."""
    try:
        doc = json.loads(payload)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise Reject("malformed_json", f"not JSON ({str(exc)[:80]})") from None
    if not isinstance(doc, dict):
        raise Reject("malformed_json", f"JSON {type(doc).__name__}, not an object")
    return doc


def weak_location(where: object, covers: tuple[int, ...], locations: tuple[str, ...],
                  sensor: str, on: bool) -> int:
    """The location index a weak sensor reports: the one it covers, or the one its
    payload names (``where``, None when it names none) among those it covers."""
    if where is None:
        if len(covers) != 1 and on:
            raise Reject("no_location", f"sensor {sensor!r} covers {len(covers)} locations")
        return covers[0]
    location = locations.index(where) if isinstance(where, str) and where in locations \
        else -1
    if location not in covers:
        raise Reject("unknown_location", f"sensor {sensor!r} does not cover {where!r}")
    return location
