"""Message adapters: one MQTT convention each, in; the generic messages out.

An adapter knows its topic template, the fields of its payloads and their
rules, and the names its sensors have on the broker; it turns a payload into
one :data:`~greenloc.live.messages.Message` (or None: not the service's, such as
another label or another device), or raises
:class:`~greenloc.live.messages.Reject` with one of its reasons. Past the
adapters the service knows only access points, hard oracles and weak oracles.

==================  ===========================  ==================================
module              convention                   message
==================  ===========================  ==================================
``espresense``      ESPresense nodes             :class:`RssReading`
``frigate``         Frigate person events        :class:`HardDetection`
``binary_sensor``   Home Assistant binary (PIR)  :class:`WeakState` (level)
``zigbee_contact``  Zigbee2MQTT door contacts    :class:`WeakState` (``hold_s``)
``zigbee_occupancy`` Zigbee2MQTT motion sensors  :class:`WeakState` (level)
``replay_clock``    greenloc replay's clock      :class:`ClockTick`
``teach``           a user's corrections         :class:`Correction`
==================  ===========================  ==================================

A new convention is one more module with a class following :class:`Adapter`
(and its ``[live]`` keys in :mod:`greenloc.live.config`), added to
:meth:`Inbox.__init__`; a sender for ``greenloc replay`` beside it.
"""

from __future__ import annotations

from typing import Protocol

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.adapters import (
    binary_sensor,
    espresense,
    frigate,
    replay_clock,
    teach,
    zigbee_contact,
    zigbee_occupancy,
)
from greenloc.live.config import DOOR, PIR, LiveConfig, oracle_names
from greenloc.live.messages import CLOCKS, MAX_PAYLOAD_BYTES, Clock, Message, Reject
from greenloc.live.messages import REASONS as GENERIC_REASONS
from greenloc.live.topics import DeviceFilter, Template

REASONS: dict[str, str] = {**GENERIC_REASONS, **espresense.REASONS, **frigate.REASONS,
                           **binary_sensor.REASONS, **zigbee_contact.REASONS,
                           **zigbee_occupancy.REASONS,
                           **replay_clock.REASONS, **teach.REASONS}
"""Every reason a message is dropped for (the keys are the counters' names)."""
IGNORED: dict[str, str] = {
    **frigate.IGNORED,
    "switch_other_state": "a message on a switch's state topic that is neither of its states"}
"""Every reason a well-formed message is of no use (counted as ignored, not logged)."""


class Adapter(Protocol):
    """One MQTT convention's reader.

    Attributes
    ----------
    kind : str
        The counter of the messages it accepts (``rss``, ``camera``, ...).
    topic : Template
        The topics it reads.
    """

    kind: str
    topic: Template

    def subscriptions(self) -> list[str]:
        """The topic filters to subscribe to."""
        ...

    def claims(self, slots: dict[str, str]) -> bool:
        """Whether a topic of its template (its placeholders' values) is one of its
        sensors' (two conventions may share a template, such as Zigbee2MQTT's)."""
        ...

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> Message | None:
        """The message, None when it is not the service's, or :class:`Reject`."""
        ...


class Inbox:
    """Turns (topic, payload) into a message through the adapter of its topic.

    Parameters
    ----------
    config : LiveConfig
        Topics and name maps.
    deployment : Deployment
        Access points and oracles.
    clock : {"wall", "payload"}
        Where time comes from (the clock ticks are read with the payload clock only).
    devices : DeviceFilter
        The devices to localise.
    """

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock,
                 devices: DeviceFilter) -> None:
        if clock not in CLOCKS:
            raise GreenlocError(f"clock must be 'wall' or 'payload', got {clock!r}")
        self.clock: Clock = clock
        self.devices = devices
        adapters: list[Adapter] = [espresense.EspresenseRss(config, deployment, clock, devices),
                                   frigate.FrigateEvents(config, deployment, clock)]
        if oracle_names(deployment, PIR):
            adapters.append(binary_sensor.BinarySensors(config, deployment, clock))
        if config.names.occupancy_sensor:
            adapters.append(zigbee_occupancy.ZigbeeOccupancy(config, deployment, clock))
        if oracle_names(deployment, DOOR):
            adapters.append(zigbee_contact.ZigbeeContacts(config, deployment, clock))
        if clock == "payload":
            adapters.append(replay_clock.ReplayClock(config))
        adapters.append(teach.Teach(config, deployment, clock, devices))
        self.adapters = tuple(adapters)
        self.last_message: dict[str, float] = {}
        """Adapter kind -> the time its topics last brought a message (good or bad)."""

    def subscriptions(self) -> list[str]:
        """The topic filters the service reads."""
        return [topic for a in self.adapters for topic in a.subscriptions()]

    def parse(self, topic: str, payload: bytes, now_s: float) -> tuple[str, Message] | None:
        """(the adapter's kind, the message), or None for a topic or a message that is
        not the service's; :class:`Reject` for a bad one.

        The first adapter whose template matches and that claims the topic reads it;
        when none claims it, the first whose template matches rejects it.
        """
        if len(payload) > MAX_PAYLOAD_BYTES:
            raise Reject("too_large", f"{len(payload)} bytes on {topic}")
        parts = topic.split("/")
        first: tuple[Adapter, dict[str, str]] | None = None
        for adapter in self.adapters:
            slots = adapter.topic.match(parts)
            if slots is None:
                continue
            if adapter.claims(slots):
                first = adapter, slots
                break
            first = first or (adapter, slots)
        if first is None:
            return None
        adapter, slots = first
        self.last_message[adapter.kind] = now_s
        message = adapter.parse(slots, payload, now_s)
        return None if message is None else (adapter.kind, message)
