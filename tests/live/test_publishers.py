"""The publishers: each output's topic and payload."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.live.checkpoint import CheckpointWriter, StateDir
from greenloc.live.config import LiveConfig, live_config
from greenloc.live.estimate import WindowEstimate
from greenloc.live.publishers import (
    Counters,
    Discovery,
    Estimates,
    Presence,
    Status,
    ha_id,
    ha_key,
    json_record,
    with_percent,
)
from greenloc.live.stats import Stats
from tests.live import synth
from tests.live.logcapture import live_log


class _Sent(list[tuple[str, str, bool, int]]):
    def __call__(self, topic: str, payload: str, *, retain: bool = False, qos: int = 0) -> None:
        self.append((topic, payload, retain, qos))


def test_estimates_discovery_and_status() -> None:
    dep = synth.deployment()
    cfg = replace(live_config(dep), base_topic="home/greenloc", discovery_prefix="ha")
    sent = _Sent()
    Estimates(cfg, dep, sent).window("irk:1", WindowEstimate(3, 7, 1234.0, 2, 0.91234567),
                                     oracles_on=False)
    topic, payload, retain, _ = sent.pop()
    assert (topic, retain) == ("home/greenloc/irk:1/location", True)
    # no probabilities: the most probable location's coordinates (hall), no floor named
    assert json.loads(payload) == {"time": 1234.0, "location": "hall", "probability": 0.912346,
                                   "mode": "S2", "play": 3, "window": 7, "x": 5.0, "y": 4.0}
    Discovery(cfg, dep, sent).announce("irk:1")
    docs = {t.split("/")[-2]: (t, json.loads(p) if p else None) for t, p, *_ in sent}
    key = ha_key("irk:1")
    assert set(docs) == {key, *(f"{key}_{e}" for e in ("presence", "teach", "accepted",
                                                         "dropped", "bootstrap"))}
    assert docs[f"{key}_bootstrap"][1] is None  # no bootstrap: an earlier one's deleted
    select_topic, select = docs[f"{key}_teach"]
    assert select_topic == f"ha/select/greenloc_testhome/{key}_teach/config"
    assert select["command_topic"] == "home/greenloc/irk:1/teach"
    assert select["options"] == list(synth.LOCATIONS)
    assert select["state_topic"] == "home/greenloc/irk:1/location"
    sensor_topic, sensor = docs[key]
    tracker_topic, tracker = docs[f"{key}_presence"]
    assert sensor_topic == f"ha/sensor/greenloc_testhome/{key}/config"
    assert tracker_topic == f"ha/device_tracker/greenloc_testhome/{key}_presence/config"
    assert sensor["state_topic"] == sensor["json_attributes_topic"] == \
        "home/greenloc/irk:1/location"
    assert sensor["availability_topic"] == "home/greenloc/status"
    assert sensor["expire_after"] == 30 and sensor["default_entity_id"] == "sensor.greenloc_irk_1"
    assert (sensor["device_class"], sensor["options"]) == ("enum", list(synth.LOCATIONS))
    assert sensor["unique_id"] == f"greenloc_testhome_{key}"
    assert sensor["device"]["identifiers"] == [f"greenloc_testhome_{key}"]
    assert sensor["device"]["model"] == "testhome"
    assert sensor["origin"]["name"] == "greenloc" and sensor["origin"]["sw_version"]
    assert tracker["state_topic"] == "home/greenloc/irk:1/presence"
    assert (tracker["payload_home"], tracker["payload_not_home"]) == ("home", "not_home")
    for entity in ("accepted", "dropped"):
        _, doc = docs[f"{key}_{entity}"]
        assert doc["entity_category"] == "diagnostic"
        assert doc["state_topic"] == "home/greenloc/irk:1/stats"
        assert doc["value_template"] == f"{{{{ value_json.{entity}_total }}}}"
    status = Status(cfg, sent)
    status.online()
    assert sent.pop() == ("home/greenloc/status", "online", True, 1)
    assert status.offline == ("home/greenloc/status", "offline")


def test_position_is_the_posterior_weighted_coordinates_and_the_floor() -> None:
    dep = replace(synth.deployment(), floors=("ground", "ground", "first", "first"))
    sent = _Sent()
    p = np.array([0.5, 0.25, 0.25, 0.0])
    Estimates(live_config(dep), dep, sent).window(
        "d", WindowEstimate(0, 1, 10.0, 0, 0.5, p), oracles_on=True)
    doc = json.loads(sent.pop()[1])
    # 0.5 (0, 0) + 0.25 (5, 0) + 0.25 (5, 4)
    assert (doc["x"], doc["y"], doc["floor"]) == (2.5, 1.0, "ground")
    assert doc["probabilities"]["kitchen"] == 0.5


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4).filter(lambda w: sum(w) > 1e-3))
def test_position_lies_within_the_locations_box(weights: list[float]) -> None:
    dep = synth.deployment()
    sent = _Sent()
    p = np.array(weights) / sum(weights)
    Estimates(live_config(dep), dep, sent).window(
        "d", WindowEstimate(0, 1, 10.0, int(p.argmax()), float(p.max()), p), oracles_on=True)
    doc = json.loads(sent.pop()[1])
    x, y = synth.COORDS[:, 0], synth.COORDS[:, 1]
    assert x.min() - 1e-3 <= doc["x"] <= x.max() + 1e-3
    assert y.min() - 1e-3 <= doc["y"] <= y.max() + 1e-3
    assert "floor" not in doc  # the deployment names none
    assert doc["x"] == pytest.approx(float(p @ x), abs=1e-3)


def test_home_assistant_ids() -> None:
    assert ha_id("irk:0A1b-2c3D") == "irk_0a1b_2c3d"
    assert ha_id("__a..b__") == "a_b"
    assert ha_id("::") and set(ha_id("::")) <= set("0123456789abcdef")
    assert ha_key("kitchen_tag") == "kitchen_tag"  # already an id: as it is
    assert ha_key("irk:0a") != ha_key("irk_0a") and ha_key("irk:0a").startswith("irk_0a_")


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=40))
def test_any_device_id_gives_valid_home_assistant_ids(device: str) -> None:
    assert HA_ENTITY_ID.match(f"sensor.greenloc_{ha_id(device)}_messages_accepted")
    assert HA_TOPIC_ID.match(ha_key(device))
    assert ha_key(device) == device or ha_key(device).startswith(ha_id(device) + "_")


def test_one_device_in_two_homes_is_two_home_assistant_devices() -> None:
    sent = _Sent()
    for name in ("flat", "cottage"):
        dep = replace(synth.deployment(), name=name)
        Discovery(live_config(dep), dep, sent).announce("irk:1")
    docs = [json.loads(p) for _, p, *_ in sent if p]
    assert len({d["unique_id"] for d in docs}) == len(docs)
    assert len({t for t, *_ in sent}) == len(sent)
    assert len({d["device"]["identifiers"][0] for d in docs}) == 2
    # the entity ids stay readable (Home Assistant numbers a clash)
    assert {d["default_entity_id"] for d in docs if d["name"] == "location"} == {
        "sensor.greenloc_irk_1"}


def test_bootstrap_progress_is_a_diagnostic_entity(tmp_path: Path) -> None:
    dep = synth.deployment()
    sent = _Sent()
    discovery = Discovery(live_config(dep), dep, sent)
    discovery.bootstrap = True
    discovery.announce("d")
    boot = next(json.loads(p) for t, p, *_ in sent if t.endswith("_bootstrap/config"))
    assert boot["entity_category"] == "diagnostic" and boot["unit_of_measurement"] == "%"
    assert boot["value_template"] == "{{ value_json.bootstrap.percent }}"
    sent.clear()
    counters = Counters(live_config(dep), Stats(), StateDir(tmp_path / "s"),
                        CheckpointWriter(), sent)
    progress = {"done": False, "seconds": 60.0, "max_seconds": 600.0, "min_windows": 10,
                "windows": {"kitchen": 10, "living": 2}}
    counters.bootstrap = lambda: progress
    counters.report(["d"])
    counters.writer.close()
    assert json.loads(sent[-1][1])["bootstrap"]["percent"] == 60.0  # (1 + 0.2) / 2
    assert with_percent(progress | {"seconds": 540.0})["percent"] == 90.0  # time's share
    assert with_percent(progress | {"windows": {"kitchen": 50}})["percent"] == 99.9
    assert with_percent(progress | {"done": True})["percent"] == 100.0
    # a room only weak sensors cover needs its own (smaller) count
    weak = progress | {"needs": {"kitchen": 10, "living": 4}}
    assert with_percent(weak)["percent"] == 75.0  # (1 + 2 / 4) / 2


def test_dropped_counts_are_logged_only_when_they_change(tmp_path: Path) -> None:
    sent, lines = _Sent(), live_log()
    stats = Stats(clock=lambda: 0.0)
    counters = Counters(live_config(synth.deployment()), stats, StateDir(tmp_path / "s"),
                        CheckpointWriter(), sent)
    counters.report(["d"])
    assert not lines  # nothing dropped
    stats.drop("missing_rssi", "no rssi field", "espresense/devices/d/n", "d")
    lines.clear()
    for _ in range(5):
        stats.accept("rss", "d")
        counters.report(["d"])
    assert [ln for ln in lines if ln.startswith("messages")] == [
        "messages accepted {'rss': 1}, dropped {'missing_rssi': 1}"]
    stats.drop("missing_rssi", "no rssi field", "espresense/devices/d/n", "d")
    counters.report(["d"])
    counters.writer.close()
    assert lines[-1] == "messages accepted {'rss': 5}, dropped {'missing_rssi': 2}"


def test_records_and_counters(tmp_path: Path) -> None:
    record = json_record({"device": "d", "error_t": math.inf, "n": np.int64(3),
                          "reward": np.float64(-1.0)})
    assert record == {"device": "d", "error_t": None, "n": 3, "reward": -1.0}
    assert all(type(v) in (str, int, float, type(None)) for v in record.values())
    sent, lines = _Sent(), live_log()
    stats = Stats()
    stats.accept("rss", "d")
    stats.drop("missing_rssi", "no rssi field", "espresense/devices/d/n", "d")
    state, writer = StateDir(tmp_path / "state"), CheckpointWriter()
    Counters(live_config(synth.deployment()), stats, state, writer, sent).report(["d"])
    writer.close()
    topic, payload, retain, _ = sent.pop()
    assert topic == "greenloc/d/stats" and retain
    assert json.loads(payload) == {"accepted": {"rss": 1}, "dropped": {"missing_rssi": 1},
                                   "accepted_total": 1, "dropped_total": 1,
                                   "service": {"accepted": {"rss": 1},
                                               "dropped": {"missing_rssi": 1},
                                               "ignored": {}, "lost": 0,
                                               "switches": {"confirmed": 0, "retried": 0,
                                                            "unconfirmed": 0}}}
    assert json.loads((tmp_path / "state" / "stats.json").read_text())["dropped"] == {
        "missing_rssi": 1}
    assert lines[-1].startswith("messages accepted")


# Home Assistant's documented MQTT discovery options (home-assistant.io/integrations/
# sensor.mqtt/ and device_tracker.mqtt/, and the device's keys), without the deprecated
# object_id (replaced by default_entity_id, "<domain>.<id>", from Home Assistant 2025.10)
_COMMON = {"availability", "availability_mode", "availability_template", "availability_topic",
           "default_entity_id", "device", "enabled_by_default", "encoding", "entity_category",
           "entity_picture", "icon", "json_attributes_template", "json_attributes_topic",
           "name", "origin", "payload_available", "payload_not_available", "platform", "qos",
           "state_topic", "unique_id", "value_template"}
HA_SCHEMA = {
    "sensor": _COMMON | {"device_class", "expire_after", "force_update",
                         "last_reset_value_template", "options", "state_class",
                         "suggested_display_precision", "unit_of_measurement"},
    "device_tracker": _COMMON | {"payload_home", "payload_not_home", "payload_reset",
                                 "source_type"},
    # home-assistant.io/integrations/select.mqtt/
    "select": _COMMON | {"command_template", "command_topic", "optimistic", "options",
                         "retain"},
}
HA_REQUIRED = {"sensor": {"state_topic"}, "device_tracker": {"state_topic"},
               "select": {"command_topic", "options"}}
HA_DEVICE = {"configuration_url", "connections", "hw_version", "identifiers", "manufacturer",
             "model", "model_id", "name", "serial_number", "suggested_area", "sw_version",
             "via_device"}
SOURCE_TYPES = {"gps", "router", "bluetooth", "bluetooth_le"}
HA_ORIGIN = {"name", "sw_version", "support_url"}  # name required
# homeassistant.core.valid_entity_id: lower case letters, digits and single underscores,
# none at either end, in the domain and the object id
HA_ENTITY_ID = re.compile(r"^(?!.+__)(?!_)[\da-z_]+(?<!_)\.(?!_)[\da-z_]+(?<!_)$")
HA_TOPIC_ID = re.compile(r"^[a-zA-Z0-9_-]+$")  # a discovery topic's node id and object id


def test_discovery_follows_home_assistants_documented_schema() -> None:
    dep = synth.deployment()
    sent = _Sent()
    discovery = Discovery(live_config(dep), dep, sent)
    discovery.bootstrap = True
    devices = ("irk:0a1b2c3d", "apple:1005:9-26", "a b/c", "Tag-Kitchen", "irk_0a1b2c3d")
    for device in devices:
        discovery.announce(device)
    assert len(sent) == 6 * len(devices)
    ids = set()
    for topic, payload, retain, qos in sent:
        prefix, component, node_id, object_id, leaf = topic.split("/")
        assert (prefix, leaf, retain, qos) == ("homeassistant", "config", True, 1)
        assert HA_TOPIC_ID.match(node_id) and HA_TOPIC_ID.match(object_id)
        doc = json.loads(payload)
        assert "object_id" not in doc  # deprecated
        assert set(doc) <= HA_SCHEMA[component], set(doc) - HA_SCHEMA[component]
        assert HA_REQUIRED[component] <= set(doc)
        assert HA_ENTITY_ID.match(doc["default_entity_id"]), doc["default_entity_id"]
        assert doc["default_entity_id"].split(".")[0] == component
        assert set(doc["device"]) <= HA_DEVICE and doc["device"]["identifiers"]
        assert set(doc["origin"]) <= HA_ORIGIN and doc["origin"]["name"] == "greenloc"
        assert doc["unique_id"] not in ids
        ids.add(doc["unique_id"])
        assert doc.get("entity_category", "diagnostic") == "diagnostic"
        if doc.get("device_class") == "enum":  # a state among the options, not a number
            assert doc["options"] == list(synth.LOCATIONS)
            assert not {"unit_of_measurement", "state_class"} & set(doc)
        if component == "sensor" and "entity_category" not in doc:
            assert isinstance(doc["expire_after"], int) and doc["expire_after"] > 0
            assert doc["device_class"] == "enum"
        elif component == "device_tracker":
            assert doc["source_type"] in SOURCE_TYPES
        elif component == "select":
            assert doc["options"] == list(synth.LOCATIONS) and doc["retain"] is False
    sent.clear()
    discovery.remove("irk:0a1b2c3d")
    assert [(p, r) for _, p, r, _ in sent] == [("", True)] * 6


def _presence(cfg: LiveConfig, sent: _Sent) -> Presence:
    dep = synth.deployment()
    return Presence(cfg, Discovery(cfg, dep, sent), Estimates(cfg, dep, sent), sent,
                    len(dep.ap_names))


def _configs(sent: _Sent) -> list[str]:
    return [t for t, *_ in sent if t.endswith("/config")]


def test_a_silent_device_goes_away_then_is_removed() -> None:
    cfg = replace(live_config(synth.deployment()), away_seconds=30.0, forget_seconds=100.0)
    sent, lines = _Sent(), live_log()
    presence = _presence(cfg, sent)
    presence.hear("d", 0, 0.0)
    presence.hear("d", 1, 0.5)
    assert presence.update("d", 1.0) and presence.shown("d")
    assert len(_configs(sent)) == 6
    assert sent[-1][:3] == ("greenloc/d/presence", "home", True)
    sent.clear()
    assert presence.update("d", 29.0) and not sent  # nothing changes
    assert not presence.update("d", 30.5) and not presence.shown("d")
    assert sent == [("greenloc/d/presence", "not_home", True, 1)]
    sent.clear()
    assert not presence.update("d", 100.5)
    assert len(_configs(sent)) == 6
    assert {t for t, *_ in sent} - set(_configs(sent)) == {
        "greenloc/d/location", "greenloc/d/play", "greenloc/d/stats", "greenloc/d/presence"}
    assert all(p == "" and r for _, p, r, _ in sent)
    assert presence.present(["d", "e"]) == []
    sent.clear()
    presence.hear("d", 2, 500.0)
    assert presence.update("d", 501.0) and not sent  # one reading: not yet evidence
    presence.hear("d", 3, 503.0)
    assert presence.update("d", 504.0)  # two access points within 5 s: announced again
    assert len(_configs(sent)) == 6 and presence.present(["d"]) == ["d"]
    assert any("removed from Home Assistant" in line for line in lines)


def test_a_stray_reading_creates_no_entity() -> None:
    cfg = live_config(synth.deployment())
    assert (cfg.presence.announce_nodes, cfg.presence.announce_readings,
            cfg.presence.announce_seconds) == (2, 3, 5.0)
    sent = _Sent()
    presence = _presence(cfg, sent)
    presence.hear("stray", 0, 0.0)
    assert presence.update("stray", 1.0)  # home (its track asks), but not shown
    presence.hear("stray", 0, 2.0)  # the same access point again: two readings, one AP
    presence.hear("stray", 1, 10.0)  # another one, but 8 s after the last
    for t in (3.0, 11.0, 40.0, cfg.presence.forget_seconds + 20.0):
        presence.update("stray", t)
    assert not sent and not presence.shown("stray")
    assert presence.present(["stray"]) == []
    # a device of the state folder is removed when gone even if this run never showed it
    presence.known.add("old")
    presence.update("old", 0.0)
    presence.update("old", cfg.presence.forget_seconds)
    assert len(_configs(sent)) == 6 and "greenloc/old/presence" in {t for t, *_ in sent}


def test_three_readings_of_one_access_point_announce_a_device() -> None:
    cfg = live_config(synth.deployment())
    sent = _Sent()
    presence = _presence(cfg, sent)
    for t in (0.0, 1.0, 4.5):  # a wearable that only the study's node hears
        assert not presence.shown("d")
        presence.hear("d", 3, t)
        presence.update("d", t + 0.5)
    assert presence.shown("d") and len(_configs(sent)) == 6


def test_one_access_point_is_enough_where_the_home_has_one() -> None:
    dep = synth.deployment()
    cfg = live_config(dep)
    sent: _Sent = _Sent()
    presence = Presence(cfg, Discovery(cfg, dep, sent), Estimates(cfg, dep, sent), sent,
                        n_aps=1)
    presence.hear("d", 0, 0.0)
    assert presence.update("d", 1.0) and presence.shown("d")


def test_a_clean_stop_leaves_every_device_not_home() -> None:
    cfg = live_config(synth.deployment())
    sent = _Sent()
    presence = _presence(cfg, sent)
    for d in ("a", "b"):
        presence.hear(d, 0, 0.0)
        presence.hear(d, 1, 0.1)
        presence.update(d, 1.0)
    presence.hear("stray", 0, 0.0)
    presence.update("stray", 1.0)
    presence.known.add("resumed")  # known from the state folder, not heard since
    sent.clear()
    presence.leave(["a", "b", "stray", "resumed"])
    assert sent == [(f"greenloc/{d}/presence", "not_home", True, 1)
                    for d in ("a", "b", "resumed")]


def test_the_devices_counted_one_by_one_are_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("greenloc.live.stats.MAX_DROPPING_DEVICES", 3)
    stats = Stats()
    for k in range(10):  # a sender inventing ids past max_devices
        stats.drop("device_limit", "too many", "espresense/devices/x/n", f"x{k}")
    stats.drop("device_limit", "too many", "espresense/devices/x/n", "x1")
    assert set(stats.device_dropped) == {"x0", "x1", "x2"}
    assert stats.device_dropped["x1"]["device_limit"] == 2
    assert stats.dropped["device_limit"] == 11  # the service's totals count every one
