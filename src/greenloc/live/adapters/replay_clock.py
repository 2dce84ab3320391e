"""greenloc's own clock ticks: a replay's time, read with the payload clock only.

``greenloc replay`` sends ``{"timestamp": t}`` on ``greenloc/clock`` (``[live]
clock_topic``) at every window's end, so that the service closes windows when no
reading comes.
"""

from __future__ import annotations

from typing import Any

from greenloc.live.config import LiveConfig
from greenloc.live.messages import ClockTick, json_object, message_time
from greenloc.live.topics import Template

KIND = "clock"
"""The counter of the accepted messages."""

REASONS: dict[str, str] = {}
"""A tick has only the generic reasons."""


class ReplayClock:
    """Reads the clock ticks.

    Parameters
    ----------
    config : LiveConfig
        The clock's topic.
    """

    kind = KIND

    def __init__(self, config: LiveConfig) -> None:
        self.topic = Template(config.topics.clock_topic)

    def subscriptions(self) -> list[str]:
        """The clock's topic."""
        return [self.topic.text]

    def claims(self, slots: dict[str, str]) -> bool:
        """The clock's topic is the replay's."""
        return True

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> ClockTick:
        """The tick, or :class:`~greenloc.live.messages.Reject`."""
        return ClockTick(message_time(json_object(payload), "payload", now_s))


def tick(t: float) -> dict[str, Any]:
    """The payload of one tick."""
    return {"timestamp": t}
