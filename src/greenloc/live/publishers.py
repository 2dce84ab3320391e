"""What the service publishes: estimates, Home Assistant discovery, its status and its
counters (the switches' commands: :mod:`greenloc.live.actuators`).

Each publisher owns one output's topic and payload; all of them send through one
:class:`Publish` callable (the MQTT link's, or a test's).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
from collections import deque
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, metadata
from typing import Any, Protocol

import numpy as np

from greenloc.home.deployment import Deployment
from greenloc.live.checkpoint import CheckpointWriter, StateDir
from greenloc.live.config import LiveConfig
from greenloc.live.estimate import WindowEstimate
from greenloc.live.stats import Stats
from greenloc.live.topics import Template

_log = logging.getLogger(__name__)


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
        self.coords_m = np.asarray(deployment.coords_m, dtype=np.float64)[:, :2]
        self.floors = deployment.floors
        self.publish = publish

    def position(self, estimate: WindowEstimate) -> dict[str, Any]:
        """``x``, ``y`` (metres, the deployment's frame: the locations' coordinates
        weighted by their probabilities, or the most probable one's when the estimate
        holds none) and ``floor`` (the most probable location's, omitted when the
        deployment names no floor)."""
        if estimate.probabilities is None:
            xy = self.coords_m[estimate.location]
        else:
            p = np.asarray(estimate.probabilities, dtype=np.float64)
            xy = p @ self.coords_m / p.sum()
        doc: dict[str, Any] = {"x": round(float(xy[0]), 3), "y": round(float(xy[1]), 3)}
        if self.floors[estimate.location]:
            doc["floor"] = self.floors[estimate.location]
        return doc

    def window(self, device: str, estimate: WindowEstimate, oracles_on: bool) -> None:
        """A window's live estimate, with its position and floor (and every location's
        probability when the estimate holds them)."""
        doc: dict[str, Any] = {
            "time": estimate.time_s, "location": self.locations[estimate.location],
            "probability": round(estimate.probability, 6),
            "mode": "S1" if oracles_on else "S2", "play": estimate.play,
            "window": estimate.window, **self.position(estimate)}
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


ORIGIN = "greenloc"
"""The ``origin`` name of every discovery config (Home Assistant logs it)."""

_NOT_ID = re.compile(r"[^a-z0-9]+")


def _digest(text: str) -> str:
    return hashlib.blake2b(text.encode("utf-8"), digest_size=4).hexdigest()


def ha_id(text: str) -> str:
    """``text`` as a Home Assistant object id: lower case letters and digits, any other
    run of characters one ``_``, none at either end (a short hash of ``text`` when
    nothing is left)."""
    return _NOT_ID.sub("_", text.lower()).strip("_") or _digest(text)


def ha_key(text: str) -> str:
    """:func:`ha_id`, with a short hash of ``text`` when the id differs from it: two
    texts share a key only by a hash collision (``irk:0a1b`` and ``irk_0a1b`` do share
    an id)."""
    slug = ha_id(text)
    return slug if slug == text else f"{slug}_{_digest(text)}"


def origin() -> dict[str, str]:
    """The discovery's ``origin`` block: name, the package's version and its project URL
    (when the installed package's metadata names one)."""
    try:
        meta = metadata("greenloc")
    except PackageNotFoundError:
        return {"name": ORIGIN, "sw_version": "0.0.0"}
    doc = {"name": ORIGIN, "sw_version": meta["Version"]}
    urls = [u.split(",", 1)[-1].strip() for u in meta.get_all("Project-URL") or []]
    urls += meta.get_all("Home-page") or []
    if urls:
        doc["support_url"] = urls[0]
    return doc


class Discovery:
    """Home Assistant's MQTT discovery of each device (retained), one Home Assistant
    device per device and home: a sensor of its location (``device_class: enum``, the
    locations its ``options``), a device tracker of its presence, a select that corrects
    its location (the locations as its options, the estimate as its state, a choice sent
    to ``<base>/<device>/teach``), and diagnostic sensors of its messages accepted and
    dropped (from ``<base>/<device>/stats``) and, while the service bootstraps, of the
    bootstrap's progress.

    Each config is ``<prefix>/<component>/greenloc_<home>/<device>[_<entity>]/config``,
    ``<home>`` and ``<device>`` as :func:`ha_key` writes them. ``unique_id`` and the
    device's ``identifiers`` name the home (the deployment) and the device, so the same
    device id in two homes is two Home Assistant devices; ``default_entity_id`` proposes
    a readable entity id (``sensor.greenloc_<device>``, :func:`ha_id`), not the
    deprecated ``object_id``. The location sensor expires (``expire_after``) when no
    estimate comes for ``[live] away_seconds``; the tracker reads ``home`` /
    ``not_home`` from ``<base>/<device>/presence``. All are unavailable while the
    service is offline (``<base>/status``). :meth:`remove` publishes the empty retained
    configs that delete them.
    """

    BOOTSTRAP = "bootstrap"
    """The entity of the bootstrap's progress (announced while a bootstrap runs)."""

    def __init__(self, config: LiveConfig, deployment: Deployment, publish: Publish) -> None:
        self.config = config
        self.model = deployment.name
        self.locations = list(deployment.locations)
        self.publish = publish
        self.expire_after = max(1, math.ceil(config.presence.away_seconds))
        self.home = ha_key(deployment.name)
        prefix = config.topics.discovery_prefix
        self.topic = Template(f"{prefix}/{{component}}/greenloc_{self.home}/{{object_id}}/config")
        self.origin = origin()
        self.bootstrap = False
        """Whether the bootstrap's progress is announced (the engine sets it)."""

    def documents(self, device: str) -> list[tuple[str, str, dict[str, Any]]]:
        """``(entity, discovery topic, document)`` of each of ``device``'s entities (the
        bootstrap's whether or not it runs)."""
        key, entity_id = ha_key(device), f"greenloc_{ha_id(device)}"
        uid = f"greenloc_{self.home}_{key}"
        location = self.config.topic(device, "location")
        stats = self.config.topic(device, "stats")
        common: dict[str, Any] = {"availability_topic": self.config.topic("status"),
                  "payload_available": "online", "payload_not_available": "offline",
                  "origin": self.origin,
                  "device": {"identifiers": [uid], "name": f"greenloc {device}",
                             "manufacturer": "greenloc", "model": self.model}}
        shown = {"json_attributes_topic": location, **common}
        counters = {"state_topic": stats, "json_attributes_topic": stats,
                    "entity_category": "diagnostic", **common}
        docs: dict[str, tuple[str, dict[str, Any]]] = {
            "location": ("sensor", {
                "name": "location", "unique_id": uid,
                "default_entity_id": f"sensor.{entity_id}", "state_topic": location,
                "value_template": "{{ value_json.location }}", "device_class": "enum",
                "options": self.locations, "expire_after": self.expire_after,
                "icon": "mdi:map-marker", **shown}),
            "presence": ("device_tracker", {
                "name": "presence", "unique_id": f"{uid}_presence",
                "default_entity_id": f"device_tracker.{entity_id}",
                "state_topic": self.config.topic(device, "presence"),
                "payload_home": "home", "payload_not_home": "not_home",
                "source_type": "bluetooth_le", "icon": "mdi:account", **shown}),
            "teach": ("select", {
                "name": "correct location", "unique_id": f"{uid}_teach",
                "default_entity_id": f"select.{entity_id}",
                "command_topic": self.config.topic(device, "teach"),
                "options": self.locations, "state_topic": location,
                "value_template": "{{ value_json.location }}", "retain": False,
                "icon": "mdi:map-marker-check", **shown}),
            "accepted": ("sensor", {
                "name": "messages accepted", "unique_id": f"{uid}_accepted",
                "default_entity_id": f"sensor.{entity_id}_messages_accepted",
                "value_template": "{{ value_json.accepted_total }}",
                "json_attributes_template": "{{ value_json.accepted | tojson }}",
                "state_class": "total_increasing", "icon": "mdi:message-check",
                **counters}),
            "dropped": ("sensor", {
                "name": "messages dropped", "unique_id": f"{uid}_dropped",
                "default_entity_id": f"sensor.{entity_id}_messages_dropped",
                "value_template": "{{ value_json.dropped_total }}",
                "json_attributes_template": "{{ value_json.dropped | tojson }}",
                "state_class": "total_increasing", "icon": "mdi:message-alert",
                **counters}),
            self.BOOTSTRAP: ("sensor", {
                "name": "bootstrap", "unique_id": f"{uid}_bootstrap",
                "default_entity_id": f"sensor.{entity_id}_bootstrap",
                "value_template": "{{ value_json.bootstrap.percent }}",
                "json_attributes_template": "{{ value_json.bootstrap | tojson }}",
                "unit_of_measurement": "%", "state_class": "measurement",
                "icon": "mdi:school", **counters})}
        return [(entity, self.topic.fill(component=component, object_id=key if
                                         entity == "location" else f"{key}_{entity}"), doc)
                for entity, (component, doc) in docs.items()]

    def announce(self, device: str) -> None:
        """Publish ``device``'s discovery (without a bootstrap, the empty config that
        deletes a bootstrap entity an earlier run announced)."""
        for entity, topic, doc in self.documents(device):
            shown = entity != self.BOOTSTRAP or self.bootstrap
            self.publish(topic, json.dumps(doc) if shown else "", retain=True, qos=1)

    def remove(self, device: str) -> None:
        """Delete ``device``'s entities from Home Assistant (empty retained configs)."""
        for _, topic, _ in self.documents(device):
            self.publish(topic, "", retain=True, qos=1)


HOME, AWAY, GONE = "home", "not_home", "gone"


class Presence:
    """Each device's presence, from the time it was last heard (an RSS reading):
    announced (discovery, then ``home``) once it has shown enough evidence (readings from
    ``[live] announce_nodes`` access points, or ``announce_readings`` readings in all,
    within ``announce_seconds``: a stray reading creates nothing), ``not_home`` after
    ``[live] away_seconds`` of silence (its estimates are no longer published, so the
    sensor expires, and the tracker says ``not_home``), and gone after ``[live]
    forget_seconds``: its Home Assistant entities and retained messages are removed.
    Evidence again brings it back (discovery again).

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
    n_aps : int
        The deployment's access points (``announce_nodes`` is capped at this many).
    """

    def __init__(self, config: LiveConfig, discovery: Discovery, estimates: Estimates,
                 publish: Publish, n_aps: int) -> None:
        self.config = config
        self.away_s = config.presence.away_seconds
        self.forget_s = config.presence.forget_seconds
        self.announce_aps = max(1, min(config.presence.announce_nodes, n_aps))
        self.announce_readings = config.presence.announce_readings
        self.announce_s = config.presence.announce_seconds
        self.discovery = discovery
        self.estimates = estimates
        self.publish = publish
        self.heard: dict[str, float] = {}
        """Device -> the time of its last reading (the messages' clock)."""
        self.state: dict[str, str] = {}
        self.evident: set[str] = set()
        """The devices that showed enough evidence to be announced (since they were
        gone)."""
        self.known: set[str] = set()
        """Devices an earlier run may have announced (the state folder's): removed when
        gone even if this run never announced them."""
        self._recent: dict[str, deque[tuple[float, int]]] = {}

    def hear(self, device: str, ap: int, t_s: float) -> None:
        """A reading of ``device`` at access point ``ap`` at ``t_s``."""
        self.heard[device] = t_s
        if device in self.evident:
            return
        recent = self._recent.setdefault(device, deque())
        recent.append((t_s, ap))
        while recent[0][0] <= t_s - self.announce_s:
            recent.popleft()
        if len(recent) >= self.announce_readings or \
                len({a for _, a in recent}) >= self.announce_aps:
            self.evident.add(device)
            del self._recent[device]

    def status(self, device: str, now_s: float) -> str:
        """``home``, ``not_home`` or ``gone`` at ``now_s``."""
        silent = now_s - self.heard.setdefault(device, now_s)
        return HOME if silent < self.away_s else AWAY if silent < self.forget_s else GONE

    def update(self, device: str, now_s: float) -> bool:
        """Move ``device``'s presence to ``now_s`` (publishing any change, announcing it
        once it is evident); whether it is home (announced or not: :meth:`shown`)."""
        new = self.status(device, now_s)
        old = self.state.get(device)
        if new == old:
            return new == HOME
        if new == GONE:
            self.state[device] = GONE
            self.evident.discard(device)
            self._recent.pop(device, None)
            if old is not None or device in self.known:
                self.forget(device)
                _log.info(f"device {device!r} silent for {self.forget_s:g} s: removed from "
                          "Home Assistant")
            return False
        if old in (None, GONE):
            if device not in self.evident:
                return new == HOME  # not announced yet
            self.discovery.announce(device)
        self.state[device] = new
        self.send(device)
        if old is not None:
            _log.info(f"device {device!r} {'back' if new == HOME else 'away'}" +
                      ("" if new == HOME else f" (silent for {self.away_s:g} s)"))
        return new == HOME

    def shown(self, device: str) -> bool:
        """Whether ``device`` is announced and home (its estimates are published)."""
        return self.state.get(device) == HOME

    def forget(self, device: str) -> None:
        """Remove ``device``'s entities and retained messages from the broker."""
        self.discovery.remove(device)
        self.estimates.clear(device)
        self.publish(self.config.topic(device, "presence"), "", retain=True, qos=1)

    def send(self, device: str) -> None:
        """Publish the device's presence (retained)."""
        state = self.state.get(device, HOME)
        if state != GONE:
            self.publish(self.config.topic(device, "presence"), state, retain=True, qos=1)

    def present(self, devices: list[str]) -> list[str]:
        """The devices announced and not gone (home or away)."""
        return [d for d in devices if self.state.get(d) in (HOME, AWAY)]

    def leave(self, devices: list[str]) -> None:
        """A clean stop: ``not_home`` (retained) for each of ``devices`` announced, or
        known from the state folder, and not gone."""
        for device in devices:
            if self.state.get(device) in (HOME, AWAY) or (
                    device in self.known and device not in self.state):
                self.state[device] = AWAY
                self.send(device)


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
                 writer: CheckpointWriter, publish: Publish) -> None:
        self.config = config
        self.stats = stats
        self.state = state
        self.writer = writer
        self.publish = publish
        self.bootstrap: Callable[[], dict[str, Any]] | None = None
        """The bootstrap's progress, shown in every device's counters (None: no
        bootstrap)."""
        self._logged: dict[str, int] = {}
        """The dropped counts of the last line logged."""

    def report(self, devices: list[str]) -> None:
        """Publish each device's counters (and the bootstrap's progress) and store the
        service's; the accepted and dropped counts are logged when messages were dropped
        since the last line."""
        extra = {} if self.bootstrap is None else {
            "bootstrap": with_percent(self.bootstrap())}
        for device in devices:
            self.publish(self.config.topic(device, "stats"),
                         json.dumps(self.stats.summary(device) | extra), retain=True)
        summary = self.stats.summary()
        snapshot = self.stats.snapshot()
        self.writer.call(lambda: self.state.write_stats(snapshot))
        if summary["dropped"] != self._logged:
            self._logged = summary["dropped"]
            _log.info(f"messages accepted {summary['accepted']}, dropped {summary['dropped']}")


def with_percent(progress: dict[str, Any]) -> dict[str, Any]:
    """The bootstrap's progress with ``percent``: 100 once done, else the larger of its
    time's share of ``max_seconds`` and the covered locations' mean share of the
    windows each needs (``needs``: ``min_windows``, or ``weak_windows`` for a location
    only weak sensors cover; each share capped at 1), below 100."""
    if progress.get("done"):
        return progress | {"percent": 100.0}
    counts = progress.get("windows", {})
    needs = progress.get("needs", {})
    need = progress.get("min_windows") or 1
    shares = [min(1.0, n / max(1, needs.get(name, need))) for name, n in counts.items()]
    by_windows = sum(shares) / len(shares) if shares else 0.0
    by_time = progress.get("seconds", 0.0) / (progress.get("max_seconds") or math.inf)
    return progress | {"percent": min(99.9, round(100.0 * max(by_windows, by_time), 1))}
