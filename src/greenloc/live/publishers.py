"""What the service publishes: estimates, Home Assistant discovery, its status and its
counters (the switches' commands: :mod:`greenloc.live.actuators`).

Each publisher owns one output's topic and payload; all of them send through one
:class:`Publish` callable (the MQTT link's, or a test's).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from greenloc.datasets.deployment import Deployment
from greenloc.live.checkpoint import CheckpointWriter, StateDir, safe_name
from greenloc.live.config import LiveConfig
from greenloc.live.device import WindowEstimate
from greenloc.live.stats import Stats
from greenloc.live.topics import Template


class Publish(Protocol):
    """Sends one message to the broker."""

    def __call__(self, topic: str, payload: str, *, retain: bool = False,
                 qos: int = 0) -> None: ...


def json_record(record: dict[str, Any]) -> dict[str, Any]:
    """A play record with JSON-safe numbers (an infinite ``e(t)`` as None)."""
    out: dict[str, Any] = {}
    for k, v in record.items():
        if isinstance(v, float | np.floating) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, np.generic):
            out[k] = v.item()
        else:
            out[k] = v
    return out


class Estimates:
    """``<base>/<device>/location`` every window and ``<base>/<device>/play`` every play
    (both retained)."""

    def __init__(self, config: LiveConfig, deployment: Deployment, publish: Publish) -> None:
        self.config = config
        self.locations = deployment.locations
        self.publish = publish

    def window(self, device: str, estimate: WindowEstimate, oracles_on: bool) -> None:
        """A window's live estimate (with every location's probability when the estimate
        holds them)."""
        doc: dict[str, Any] = {
            "time": estimate.time_s, "location": self.locations[estimate.location],
            "probability": round(estimate.probability, 6),
            "mode": "S1" if oracles_on else "S2", "play": estimate.play,
            "window": estimate.window}
        if estimate.probabilities is not None:
            doc["probabilities"] = dict(zip(self.locations,
                                            estimate.probabilities.round(6).tolist(),
                                            strict=True))
        if estimate.source is not None:
            doc["source"] = estimate.source
        self.publish(self.config.topic(device, "location"), json.dumps(doc), retain=True)

    def clear(self, device: str) -> None:
        """Remove the device's retained estimate, record and counters from the broker."""
        for leaf in ("location", "play", "stats"):
            self.publish(self.config.topic(device, leaf), "", retain=True, qos=1)

    def play(self, record: dict[str, Any]) -> None:
        """A play's record (as in ``plays.csv``)."""
        self.publish(self.config.topic(record["device"], "play"),
                     json.dumps(json_record(record)), retain=True, qos=1)


class Discovery:
    """Home Assistant's MQTT discovery of each device (retained): a sensor of its location
    (``<prefix>/sensor/greenloc_<device>/config``), a device tracker of its presence
    (``<prefix>/device_tracker/greenloc_<device>/config``) and a select that corrects
    its location (``<prefix>/select/greenloc_<device>/config``: the locations as its
    options, the estimate as its state, a choice sent to ``<base>/<device>/teach``),
    in one Home Assistant device.

    The entity ids are proposed with ``default_entity_id`` (``sensor.greenloc_<device>``,
    ``device_tracker.greenloc_<device>``), not the deprecated ``object_id``; ``unique_id``
    ties each entity to its registry entry. The sensor expires (``expire_after``, Home
    Assistant shows it unavailable) when no estimate comes for ``[live] away_seconds``;
    the tracker reads ``home`` / ``not_home`` from ``<base>/<device>/presence``. Both are
    unavailable while the service is offline (``<base>/status``). :meth:`remove` publishes
    the empty retained configs that delete them.
    """

    COMPONENTS = ("sensor", "device_tracker", "select")

    def __init__(self, config: LiveConfig, deployment: Deployment, publish: Publish) -> None:
        self.config = config
        self.model = deployment.name
        self.locations = list(deployment.locations)
        self.publish = publish
        self.expire_after = max(1, math.ceil(config.away_seconds))
        self.topic = Template(f"{config.discovery_prefix}/{{component}}/{{object_id}}/config")

    def documents(self, device: str) -> list[tuple[str, dict[str, Any]]]:
        """The discovery topic and document of ``device``'s sensor and tracker."""
        object_id = f"greenloc_{safe_name(device)}"
        location = self.config.topic(device, "location")
        common: dict[str, Any] = {"availability_topic": self.config.topic("status"),
                  "payload_available": "online", "payload_not_available": "offline",
                  "json_attributes_topic": location,
                  "device": {"identifiers": [object_id], "name": f"greenloc {device}",
                             "manufacturer": "greenloc", "model": self.model}}
        sensor: dict[str, Any] = {"name": "location", "unique_id": object_id,
                  "default_entity_id": f"sensor.{object_id}", "state_topic": location,
                  "value_template": "{{ value_json.location }}",
                  "expire_after": self.expire_after, "icon": "mdi:map-marker", **common}
        tracker: dict[str, Any] = {"name": "presence", "unique_id": f"{object_id}_presence",
                   "default_entity_id": f"device_tracker.{object_id}",
                   "state_topic": self.config.topic(device, "presence"),
                   "payload_home": "home", "payload_not_home": "not_home",
                   "source_type": "bluetooth_le", "icon": "mdi:account", **common}
        select: dict[str, Any] = {"name": "correct location", "unique_id": f"{object_id}_teach",
                  "default_entity_id": f"select.{object_id}",
                  "command_topic": self.config.topic(device, "teach"),
                  "options": self.locations, "state_topic": location,
                  "value_template": "{{ value_json.location }}", "retain": False,
                  "icon": "mdi:map-marker-check", **common}
        return [(self.topic.fill(component=c, object_id=object_id), doc)
                for c, doc in zip(self.COMPONENTS, (sensor, tracker, select), strict=True)]

    def document(self, device: str) -> tuple[str, dict[str, Any]]:
        """The location sensor's topic and document."""
        return self.documents(device)[0]

    def announce(self, device: str) -> None:
        """Publish ``device``'s discovery."""
        for topic, doc in self.documents(device):
            self.publish(topic, json.dumps(doc), retain=True, qos=1)

    def remove(self, device: str) -> None:
        """Delete ``device``'s entities from Home Assistant (empty retained configs)."""
        for topic, _ in self.documents(device):
            self.publish(topic, "", retain=True, qos=1)


HOME, AWAY, GONE = "home", "not_home", "gone"


class Presence:
    """Each device's presence, from the time it was last heard (an RSS reading):
    ``home``, ``not_home`` after ``[live] away_seconds`` of silence (its estimates are no
    longer published, so the sensor expires, and the tracker says ``not_home``), and gone
    after ``[live] forget_seconds``: its Home Assistant entities and retained messages are
    removed. A reading brings it back (discovery again).

    Parameters
    ----------
    config : LiveConfig
        The times and the topics.
    discovery : Discovery
        Announces and removes the devices' entities.
    estimates : Estimates
        Clears a gone device's retained messages.
    publish : Publish
        Sends to the broker.
    log : callable
        Takes one line of log text.
    """

    def __init__(self, config: LiveConfig, discovery: Discovery, estimates: Estimates,
                 publish: Publish, log: Callable[[str], None]) -> None:
        self.config = config
        self.away_s = config.away_seconds
        self.forget_s = config.forget_seconds
        self.discovery = discovery
        self.estimates = estimates
        self.publish = publish
        self.log = log
        self.heard: dict[str, float] = {}
        """Device -> the time of its last reading (the messages' clock)."""
        self.state: dict[str, str] = {}

    def status(self, device: str, now_s: float) -> str:
        """``home``, ``not_home`` or ``gone`` at ``now_s``."""
        silent = now_s - self.heard.setdefault(device, now_s)
        return HOME if silent < self.away_s else AWAY if silent < self.forget_s else GONE

    def update(self, device: str, now_s: float) -> bool:
        """Move ``device``'s presence to ``now_s`` (publishing any change); whether it is
        home (its estimate is published)."""
        new = self.status(device, now_s)
        old = self.state.get(device)
        if new == old:
            return new == HOME
        self.state[device] = new
        if new == GONE:
            self.discovery.remove(device)
            self.estimates.clear(device)
            self.publish(self.config.topic(device, "presence"), "", retain=True, qos=1)
            self.log(f"device {device!r} silent for {self.forget_s:g} s: removed from Home "
                     "Assistant")
            return False
        if old in (None, GONE):
            self.discovery.announce(device)
        self.send(device)
        if old is not None:
            self.log(f"device {device!r} {'back' if new == HOME else 'away'}" +
                     ("" if new == HOME else f" (silent for {self.away_s:g} s)"))
        return new == HOME

    def send(self, device: str) -> None:
        """Publish the device's presence (retained)."""
        state = self.state.get(device, HOME)
        if state != GONE:
            self.publish(self.config.topic(device, "presence"), state, retain=True, qos=1)

    def present(self, devices: list[str]) -> list[str]:
        """The devices that are not gone."""
        return [d for d in devices if self.state.get(d) != GONE]


class Status:
    """``<base>/status``: ``online``, and ``offline`` on a clean stop and as the last will
    (retained)."""

    def __init__(self, config: LiveConfig, publish: Publish) -> None:
        self.topic = config.topic("status")
        self.publish = publish

    def online(self) -> None:
        """The service is up."""
        self.publish(self.topic, "online", retain=True, qos=1)

    @property
    def offline(self) -> tuple[str, str]:
        """(topic, payload) of the last will and of a clean stop."""
        return self.topic, "offline"


class Counters:
    """The counters: ``<base>/<device>/stats`` (retained), ``stats.json`` and the log."""

    def __init__(self, config: LiveConfig, stats: Stats, state: StateDir,
                 writer: CheckpointWriter, publish: Publish,
                 log: Callable[[str], None]) -> None:
        self.config = config
        self.stats = stats
        self.state = state
        self.writer = writer
        self.publish = publish
        self.log = log
        self.bootstrap: Callable[[], dict[str, Any]] | None = None
        """The bootstrap's progress, shown in every device's counters (None: no
        bootstrap)."""

    def report(self, devices: list[str]) -> None:
        """Publish each device's counters (and the bootstrap's progress) and store the
        service's."""
        extra = {} if self.bootstrap is None else {"bootstrap": self.bootstrap()}
        for device in devices:
            self.publish(self.config.topic(device, "stats"),
                         json.dumps(self.stats.summary(device) | extra), retain=True)
        summary = self.stats.summary()
        snapshot = self.stats.snapshot()
        self.writer.call(lambda: self.state.write_stats(snapshot))
        if summary["dropped"]:
            self.log(f"messages accepted {summary['accepted']}, dropped {summary['dropped']}")
