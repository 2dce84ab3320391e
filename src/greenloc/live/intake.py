"""The messages in: read, checked, journaled, folded into the tracking core.

:class:`Intake` takes each message the broker delivers (topic, payload, the broker's
redelivery flag, the time of arrival): a switch's state goes to the switches; any
other is read by the adapters' :class:`~greenloc.live.adapters.Inbox`, checked (its
time, a correction's device and span, room for a new device), journaled before the
broker is acknowledged, and folded in; a bad one is counted and dropped, never
raised. On start :meth:`Intake.replay` folds the journal's messages in again.
:class:`SequenceGaps` counts the numbered messages lost on the way.
"""

from __future__ import annotations

import json
import logging
import math

from greenloc.live.actuators import Switchboard
from greenloc.live.adapters import Inbox
from greenloc.live.journal import HEADER, Dedup, Journal, decode, digest, encode
from greenloc.live.messages import (
    MAX_PAYLOAD_BYTES,
    ClockTick,
    Correction,
    Ignore,
    Message,
    Reject,
    RssReading,
    span_text,
)
from greenloc.live.publishers import Presence
from greenloc.live.stats import Stats
from greenloc.live.tracking import Tracking

MAX_NUMBERED_TOPICS = 100_000
"""Most topics whose ``seq`` numbers are followed (a sender inventing topics, with
``--device '*'``, cannot grow the memory without bound)."""

_log = logging.getLogger(__name__)

class SequenceGaps:
    """The numbered messages (``seq``, per topic, as greenloc replay sends them) that
    never arrived.

    Parameters
    ----------
    stats : Stats
        Counts them in all (``lost``).
    """

    def __init__(self, stats: Stats) -> None:
        self.stats = stats
        self.last: dict[str, int] = {}
        """Topic -> the last ``seq`` a numbering sender sent on it."""
        self.in_play = 0
        """Messages lost since the last play booked (:meth:`take`)."""

    def count(self, topic: str, payload: bytes) -> None:
        """A message: the numbers skipped are messages lost on the way (by the broker,
        say, when its queue for the service overflows). A number at or below the last
        is a redelivery or a sender that started again."""
        if len(payload) > MAX_PAYLOAD_BYTES:
            return  # the inbox drops it (too_large)
        try:
            seq = json.loads(payload).get("seq")
        except (ValueError, AttributeError, UnicodeDecodeError, RecursionError):
            return  # not a numbered JSON object (or nested deeper than the reader goes)
        if isinstance(seq, bool) or not isinstance(seq, int):
            return
        last = self.last.get(topic)
        if last is None or seq > last:
            if last is not None and seq > last + 1:
                lost = seq - last - 1
                self.stats.lost += lost
                self.in_play += lost
            if last is None and len(self.last) >= MAX_NUMBERED_TOPICS:
                del self.last[next(iter(self.last))]  # the topic numbered longest ago
            self.last[topic] = seq
        elif seq <= 1:
            self.last[topic] = seq  # the sender started again (a redelivery is ignored)

    def take(self) -> int:
        """The messages lost since the last call."""
        lost, self.in_play = self.in_play, 0
        return lost


class Intake:
    """Every message into the tracking core, through the journal.

    Parameters
    ----------
    inbox : Inbox
        Reads the messages (the adapters, the clock, the devices).
    tracking : Tracking
        The tracking core.
    journal : Journal
        Takes each accepted message before it is folded in.
    switches : Switchboard
        Takes the switches' states.
    presence : Presence
        Hears each reading.
    stats : Stats
        Counts the messages accepted, ignored and dropped.
    gaps : SequenceGaps
        Counts the numbered messages lost on the way.
    max_devices : int
        Most devices tracked (``[live] max_devices``).
    """

    def __init__(self, inbox: Inbox, tracking: Tracking, journal: Journal,
                 switches: Switchboard, presence: Presence, stats: Stats,
                 gaps: SequenceGaps, max_devices: int) -> None:
        self.inbox = inbox
        self.tracking = tracking
        self.journal = journal
        self.switches = switches
        self.presence = presence
        self.stats = stats
        self.gaps = gaps
        self.max_devices = max_devices
        self._dedup = Dedup()

    def handle(self, topic: str, payload: bytes, dup: bool, now_s: float) -> None:
        """Take one message; a bad one is counted and dropped, never raised."""
        if topic in self.switches.by_state:
            clock = self.tracking.times.clock_s
            self.switches.state(topic, payload, now_s if self.inbox.clock == "wall" else
                                -math.inf if clock is None else clock)
            return
        if b'"seq"' in payload:
            self.gaps.count(topic, payload)
        try:
            parsed = self.inbox.parse(topic, payload, now_s)
            if parsed is None:
                return
            kind, message = parsed
            key = digest(topic, payload)
            if dup and key in self._dedup:
                raise Reject("duplicate", "already in the journal")
            self._check(message)
            self._check_room(message)
        except Ignore as exc:
            self.stats.ignore(exc.reason)
            return
        except Reject as exc:
            self.stats.drop(exc.reason, exc.detail, topic, exc.device)
            return
        self.tracking.clock_to(message)
        self.journal.write([key, encode(message)])
        self._dedup.remember(key)
        self._ingest(message)
        if isinstance(message, RssReading | Correction):
            if isinstance(message, RssReading):
                self.presence.hear(message.device, message.ap, message.t)
            self.stats.accept(kind, message.device)
        else:
            self.stats.accept(kind)

    def replay(self) -> None:
        """The journal's messages again, as they were taken (the devices whose
        checkpoint is older than its first segment go on from there, logged)."""
        first = True
        for _, line in self.journal.read():
            if line[0] == HEADER:
                if first:
                    for device, lost, play in self.tracking.restore(line[1]):
                        _log.info(f"device {device}: the journal holds no message of plays "
                                  f"{lost}-{play - 1} (lost); it goes on from play {play}")
                first = False
                continue
            first = False
            key, item = line
            self._dedup.remember(key)
            message = decode(item)
            try:
                self._check(message)
            except Reject:
                continue
            self.tracking.clock_to(message)
            self._ingest(message)
            if isinstance(message, RssReading):
                self.presence.hear(message.device, message.ap, message.t)

    def _check(self, message: Message) -> None:
        """Refuse a message that breaks a time rule; a correction of a device not
        tracked, or whose span ends before the device's open play (its earlier plays are
        learned), or dated too far ahead of the payload clock."""
        tracking = self.tracking
        if not isinstance(message, Correction):
            play = applied = None  # a reading or a tick of a play already applied
            if tracking.grid is not None and isinstance(message, RssReading | ClockTick):
                play = tracking.grid.window_of(message.t) // tracking.play_windows
                track = tracking.tracks.get(message.device) \
                    if isinstance(message, RssReading) else None
                applied = track.open_play if track is not None else tracking.open_play
            tracking.times.check(message, play, applied)
            return
        device = message.device
        self.tracking.times.check_jump(message.t, device)
        track = self.tracking.tracks.get(device)
        grid = self.tracking.grid
        if track is None or grid is None:
            raise Reject("teach_unknown_device", f"device {device!r} is not tracked: no "
                         "reading of it yet", device)
        if message.end_s <= grid.play_start(track.open_play):
            raise Reject("teach_applied", f"span {span_text(message.start_s, message.end_s)} "
                         f"ends before play {track.open_play}, the first not yet learned",
                         device)

    def _check_room(self, message: Message) -> None:
        """Refuse a reading of a new device beyond ``max_devices``."""
        tracks = self.tracking.tracks
        if isinstance(message, RssReading) and message.device not in tracks \
                and len(tracks) >= self.max_devices:
            raise Reject("device_limit", f"device {message.device!r}: already "
                         f"{len(tracks)} devices (max_devices)", message.device)

    def _ingest(self, message: Message) -> None:
        """Fold a message in (checked by :meth:`_check`); a correction's span from the
        device's open play on (the plays before are learned, and the clock may have
        ended a play since the check)."""
        if not isinstance(message, Correction):
            self.tracking.ingest(message)
            return
        track, grid = self.tracking.tracks[message.device], self.tracking.grid
        assert grid is not None
        start = max(message.start_s, grid.play_start(track.open_play))
        if start < message.end_s:
            track.corrections.add(start, message.end_s, message.location)
