"""Counters of the service, and a log that does not flood."""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from greenloc.live.adapters import REASONS

SWITCH_COUNTS = ("confirmed", "retried", "unconfirmed")
"""The switch counters (``stats.json``, ``<base>/<device>/stats``)."""

LOG_EVERY_S = 10.0
"""A reason is logged at most once per this many seconds (with the count since)."""

MAX_DROPPING_DEVICES = 10_000
"""Most devices whose dropped messages are counted one by one; beyond, their drops
count in the service's totals only (a sender inventing ids past ``max_devices`` cannot
grow the counters, or ``stats.json``, without bound)."""

_log = logging.getLogger(__name__)


class Stats:
    """Messages accepted per kind, dropped per reason, per device and in all."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.accepted: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()
        self.device_accepted: dict[str, Counter[str]] = {}
        self.device_dropped: dict[str, Counter[str]] = {}
        self.ignored: Counter[str] = Counter()
        self.taught: Counter[str] = Counter()
        """Device -> windows its plays learned from the user's corrections."""
        self.lost = 0
        """Messages a sender numbered (``seq``) that never arrived: the gaps."""
        self.switches: Counter[str] = Counter()
        """Switch commands ``confirmed`` by their state topic, sent again (``retried``) and
        given up (``unconfirmed``: booked from the last confirmed state)."""
        self._clock = clock
        self._last_log: dict[str, float] = {}
        self._unlogged: Counter[str] = Counter()

    def accept(self, kind: str, device: str | None = None) -> None:
        """One message of ``kind`` taken."""
        self.accepted[kind] += 1
        if device is not None:
            self.device_accepted.setdefault(device, Counter())[kind] += 1

    def drop(self, reason: str, detail: str, topic: str, device: str | None = None) -> None:
        """One message dropped; logged unless ``reason`` was logged in the last
        :data:`LOG_EVERY_S` seconds."""
        self.dropped[reason] += 1
        if device is not None and (device in self.device_dropped or
                                   len(self.device_dropped) < MAX_DROPPING_DEVICES):
            self.device_dropped.setdefault(device, Counter())[reason] += 1
        now = self._clock()
        last = self._last_log.get(reason)
        if last is not None and now - last < LOG_EVERY_S:
            self._unlogged[reason] += 1
            return
        more = self._unlogged.pop(reason, 0)
        since = f" ({more} more since the last line)" if more else ""
        _log.info(f"dropped a message on {topic}: {REASONS[reason]}: {detail}{since}")
        self._last_log[reason] = now

    def teach(self, device: str, windows: int) -> None:
        """``windows`` windows of a play of ``device`` labelled by corrections."""
        if windows:
            self.taught[device] += windows

    def ignore(self, reason: str) -> None:
        """One well-formed message of no use to the service (not logged)."""
        self.ignored[reason] += 1

    def summary(self, device: str | None = None) -> dict[str, Any]:
        """The counters as JSON-ready data (a device's own, with its totals
        ``accepted_total`` and ``dropped_total``, and the service's)."""
        doc: dict[str, Any] = {"accepted": dict(self.accepted), "dropped": dict(self.dropped),
                               "ignored": dict(self.ignored), "lost": self.lost,
                               "switches": {k: self.switches[k] for k in SWITCH_COUNTS}}
        if device is None:
            return doc
        accepted = self.device_accepted.get(device, Counter())
        dropped = self.device_dropped.get(device, Counter())
        own: dict[str, Any] = {"accepted": dict(accepted), "dropped": dict(dropped),
                               "accepted_total": accepted.total(),
                               "dropped_total": dropped.total()}
        if self.taught.get(device):
            own["taught_windows"] = self.taught[device]
        return {**own, "service": doc}

    def snapshot(self) -> dict[str, Any]:
        """Every counter, the devices' too (what ``stats.json`` holds)."""
        devices = sorted(set(self.device_accepted) | set(self.device_dropped)
                         | set(self.taught))
        return {**self.summary(), "devices": {
            d: {"accepted": dict(self.device_accepted.get(d, {})),
                "dropped": dict(self.device_dropped.get(d, {})),
                "taught_windows": self.taught.get(d, 0)} for d in devices}}

    def restore(self, doc: dict[str, Any]) -> None:
        """Back to a :meth:`snapshot` (a restart goes on counting); a damaged or foreign
        one is ignored."""
        try:
            accepted, dropped = _counter(doc["accepted"]), _counter(doc["dropped"])
            ignored = _counter(doc.get("ignored", {}))
            lost = int(doc.get("lost", 0))
            switches = _counter(doc.get("switches", {}))
            devices = doc.get("devices", {})
            dev_acc = {str(d): _counter(c["accepted"]) for d, c in devices.items()}
            dev_drop = {str(d): _counter(c["dropped"]) for d, c in devices.items()}
            taught = Counter({str(d): int(c.get("taught_windows", 0))
                              for d, c in devices.items()})
        except (AttributeError, KeyError, TypeError, ValueError):
            return
        self.accepted, self.dropped, self.ignored, self.lost = accepted, dropped, ignored, lost
        self.switches = switches
        self.device_accepted = {d: c for d, c in dev_acc.items() if c}
        self.device_dropped = {d: c for d, c in dev_drop.items() if c}
        self.taught = +taught


def _counter(counts: dict[str, Any]) -> Counter[str]:
    """A counter of ``stats.json`` (reason -> count), its keys and counts checked by
    type (a wrong one raises, and :meth:`Stats.restore` ignores the file)."""
    return Counter({str(k): int(v) for k, v in counts.items()})
