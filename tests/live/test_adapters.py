"""The adapters: each convention's payloads read, checked and refused with their reason;
the inbox's dispatch; topics, devices, the broker's address and the credentials; the
[live] table."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Oracle
from greenloc.live.adapters import IGNORED, REASONS, Inbox
from greenloc.live.config import live_config
from greenloc.live.messages import (
    ClockTick,
    HardDetection,
    Ignore,
    Reject,
    RssReading,
    WeakState,
)
from greenloc.live.mqtt import parse_broker, read_credentials
from greenloc.live.topics import DeviceFilter, Template
from tests.live import synth


def _inbox(clock: str = "payload", door: bool = False) -> Inbox:
    dep = synth.deployment(door=door)
    return Inbox(live_config(dep), dep, clock, DeviceFilter((synth.DEVICE,)))  # type: ignore[arg-type]


RSS = f"espresense/devices/{synth.DEVICE}/kitchen-node"
DOOR = "zigbee2mqtt/front_door"


@pytest.mark.parametrize(("topic", "payload", "reason"), [
    (RSS, b"[1, 2]", "malformed_json"),
    (RSS, b'{"rssi": -50', "malformed_json"),
    (f"espresense/devices/{synth.DEVICE}/attic", b'{"rssi": -50, "timestamp": 1}',
     "unknown_node"),
    (RSS, b'{"timestamp": 1}', "missing_rssi"),
    (RSS, b'{"rssi": true, "timestamp": 1}', "non_numeric_rssi"),
    (RSS, b'{"rssi": NaN, "timestamp": 1}', "non_numeric_rssi"),
    (RSS, b'{"rssi": 0.5, "timestamp": 1}', "rss_out_of_range"),
    (RSS, b'{"rssi": -130.5, "timestamp": 1}', "rss_out_of_range"),
    (RSS, b'{"rssi": -50}', "missing_timestamp"),
    (RSS, b'{"rssi": -50, "timestamp": "now"}', "bad_timestamp"),
    (RSS, b"{" + b" " * 70_000 + b"}", "too_large"),
    ("frigate/events", b'{"type": "gone", "after": {}, "timestamp": 1}', "bad_event"),
    ("frigate/events", b'{"type": "new", "after": {"camera": "attic"}, "timestamp": 1}',
     "unknown_camera"),
    ("frigate/events", b'{"type": "end", "after": {"camera": "kitchen_cam", "id": "a", '
     b'"label": "person", "start_time": 5, "end_time": 4}, "timestamp": 1}', "bad_event"),
    ("home/pir/cellar", b"ON", "unknown_sensor"),
    ("home/pir/upstairs", b"MAYBE", "bad_payload"),
    ("home/pir/upstairs", b'{"state": "ON", "timestamp": 1}', "no_location"),
    ("home/pir/upstairs", b'{"state": "ON", "location": "kitchen", "timestamp": 1}',
     "unknown_location"),
    (DOOR, b"open", "malformed_json"),
    (DOOR, b'{"battery": 97, "timestamp": 1}', "missing_contact"),
    (DOOR, b'{"contact": "false", "timestamp": 1}', "missing_contact"),
    (DOOR, b'{"contact": false}', "missing_timestamp"),
])
def test_each_bad_message_has_its_reason(topic: str, payload: bytes, reason: str) -> None:
    with pytest.raises(Reject) as info:
        _inbox(door=True).parse(topic, payload, 0.0)
    assert info.value.reason == reason
    assert reason in REASONS


def test_good_messages_parse_into_generic_messages() -> None:
    p = _inbox(door=True)
    kind, rss = p.parse(RSS, b'{"id": "x", "rssi": -61.5, "distance": 2.1, "timestamp": 12.5}',
                        0.0) or (None, None)
    assert kind == "rss" and rss == RssReading(12.5, synth.DEVICE, 0, -61.5, "kitchen-node")
    assert p.parse("espresense/devices/someone-else/kitchen-node", b"{}", 0.0) is None
    event = {"type": "new", "timestamp": 3, "after": {"camera": "living_cam", "id": "a",
                                                       "label": "person", "start_time": 2.5}}
    assert p.parse("frigate/events", json.dumps(event).encode(), 0.0) == (
        "camera", HardDetection(3.0, 1, "a", 2.5, None))
    event["after"]["label"] = "car"  # type: ignore[index]
    with pytest.raises(Ignore) as ignored:
        p.parse("frigate/events", json.dumps(event).encode(), 0.0)
    assert ignored.value.reason == "other_label" and ignored.value.reason in IGNORED
    assert p.parse("home/pir/upstairs", b'{"state": "ON", "location": "bedroom", '
                   b'"timestamp": 4}', 0.0) == ("pir", WeakState(4.0, 2, True, 3))
    assert p.parse("greenloc/clock", b'{"timestamp": 9}', 0.0) == ("clock", ClockTick(9.0))
    assert p.parse("some/other/topic", b"{}", 0.0) is None
    wall = _inbox("wall").parse("home/pir/upstairs", b"OFF", 99.0)
    assert wall == ("pir", WeakState(99.0, 2, False, 2))
    assert _inbox("wall").parse("greenloc/clock", b'{"timestamp": 9}', 0.0) is None


def test_a_door_contact_is_a_momentary_weak_state() -> None:
    p = _inbox(door=True)
    # Zigbee2MQTT's whole state: contact true while closed, false when open
    doc = {"battery": 91, "contact": False, "linkquality": 120, "voltage": 2985,
           "timestamp": 5.0}
    assert p.parse(DOOR, json.dumps(doc).encode(), 0.0) == (
        "door", WeakState(5.0, 3, True, 2, synth.DOOR_HOLD_S))
    closed = p.parse(DOOR, b'{"contact": true, "timestamp": 6}', 0.0)
    assert closed == ("door", WeakState(6.0, 3, False, 2, synth.DOOR_HOLD_S))
    # only the deployment's doors are subscribed to (every Zigbee device publishes there)
    assert "zigbee2mqtt/front_door" in p.subscriptions()
    assert "zigbee2mqtt/+" not in p.subscriptions()
    with pytest.raises(Reject) as info:
        p.parse("zigbee2mqtt/kitchen_plug", b'{"state": "ON", "timestamp": 1}', 0.0)
    assert info.value.reason == "unknown_sensor"


def test_two_conventions_may_share_a_template() -> None:
    dep = synth.deployment(door=True)
    cfg = replace(live_config(dep), pir_topic="zigbee2mqtt/{sensor}")
    inbox = Inbox(cfg, dep, "payload", DeviceFilter((synth.DEVICE,)))
    assert inbox.parse("zigbee2mqtt/front_door", b'{"contact": false, "timestamp": 1}',
                       0.0) == ("door", WeakState(1.0, 3, True, 2, synth.DOOR_HOLD_S))
    assert inbox.parse("zigbee2mqtt/upstairs", b'{"state": "OFF", "timestamp": 1}',
                       0.0) == ("pir", WeakState(1.0, 2, False, 2))
    with pytest.raises(Reject) as info:  # nobody's: the first convention refuses it
        inbox.parse("zigbee2mqtt/garage", b"ON", 0.0)
    assert info.value.reason == "unknown_sensor"


def test_subscriptions_follow_the_deployment() -> None:
    assert _inbox().subscriptions() == [f"espresense/devices/{synth.DEVICE}/+",
                                        "frigate/events", "home/pir/+", "greenloc/clock",
                                        "greenloc/+/teach"]
    assert _inbox("wall", door=True).subscriptions() == [
        f"espresense/devices/{synth.DEVICE}/+", "frigate/events", "home/pir/+",
        "zigbee2mqtt/front_door", "greenloc/+/teach"]
    dep = synth.deployment()
    wild = Inbox(live_config(dep), dep, "wall", DeviceFilter(("irk:*",)))
    assert wild.subscriptions()[0] == "espresense/devices/+/+"


def test_topics_devices_broker_and_credentials(tmp_path: Path) -> None:
    t = Template("espresense/devices/{device}/{node}")
    assert t.match("espresense/devices/a:b/kitchen".split("/")) == {"device": "a:b",
                                                                    "node": "kitchen"}
    assert t.match("espresense/rooms/a/b".split("/")) is None
    assert t.fill(device="+", node="+") == "espresense/devices/+/+"
    wild = DeviceFilter(("irk:*",))
    assert wild("irk:1") and not wild("apple:1") and not wild.literal
    with pytest.raises(GreenlocError, match="no device"):
        DeviceFilter(())
    assert parse_broker("mqtts://example.org").port == 8883
    for bad in ("http://x", "mqtt://u:p@x:1", "mqtt://x:99999"):
        with pytest.raises(GreenlocError):
            parse_broker(bad)
    pw = tmp_path / "pw"
    pw.write_text("s3cret\nignored\n")
    creds = read_credentials("u", pw, insecure=False)
    assert creds.password == "s3cret" and "s3cret" not in repr(creds)
    pw.write_text("")
    with pytest.raises(GreenlocError, match="empty"):
        read_credentials("u", pw, insecure=False)
    with pytest.raises(GreenlocError, match="insecure"):
        read_credentials("u", pw, insecure=True)


def test_live_table_is_checked() -> None:
    dep = synth.deployment(door=True)
    for live, message in (({"rss_topic": "espresense/{device}"}, "must hold {node}"),
                          ({"node_ap": {"n": "ap9"}}, "not an access point"),
                          ({"colour": 1}, "unknown key"),
                          ({"pir_hit_prob": 1.5}, "pir_hit_prob"),
                          ({"door_topic": "zigbee2mqtt/doors"}, "must hold {sensor}"),
                          ({"door_sensor": {"front": "pir:upstairs"}}, "sensor 'door'"),
                          ({"pir_sensor": {"front": "door:front"}}, "sensor 'pir'"),
                          ({"door_hold_seconds": 0}, "door_hold_seconds"),
                          ({"away_seconds": -1}, "away_seconds"),
                          ({"away_seconds": 60, "forget_seconds": 30}, "at least"),
                          ({"silence_warning_seconds": "x"}, "silence_warning_seconds"),
                          ({"camera_zones": {"cam": {"z": "pir:upstairs"}}}, "hard oracle"),
                          ({"camera_zones": ["x"]}, "camera_zones")):
        with pytest.raises(GreenlocError, match=message):
            live_config(replace(dep, live=live))
    assert live_config(replace(dep, live={})).readings.door_hold_seconds == 10.0
    cfg = live_config(replace(dep, live={"away_seconds": 12, "forget_seconds": 60,
                                         "silence_warning_seconds": 5}))
    assert (cfg.presence.away_seconds, cfg.presence.forget_seconds,
            cfg.readings.silence_warning_seconds) == (12, 60, 5)
    for oracle, message in ((Oracle("door:x", "weak", ("hall", "kitchen"), sensor="door"),
                             "covers 2 locations"),
                            (Oracle("door:y", "hard", ("hall",), sensor="door"),
                             "hard door")):
        with pytest.raises(GreenlocError, match=message):
            live_config(replace(dep, oracles=(*dep.oracles, oracle), live={}))


@pytest.mark.parametrize(("payload", "on"), [
    (b"ON", True), (b"OFF", False), (b"on", True), (b"off", False),
    (b'{"state": "on", "location": "hall", "timestamp": 1}', True),
    (b'{"state": "OFF", "timestamp": 1}', False),
    (b'{"occupancy": true, "location": "hall", "battery": 80, "timestamp": 1}', True),
    (b'{"occupancy": false, "illuminance": 12, "timestamp": 1}', False),
])
def test_pir_states_in_every_convention(payload: bytes, on: bool) -> None:
    dep = synth.deployment()
    dep = replace(dep, oracles=(*dep.oracles[:2], Oracle("pir:upstairs", "weak", ("hall",))))
    p = Inbox(live_config(dep), dep, "wall", DeviceFilter((synth.DEVICE,)))
    assert p.parse("home/pir/upstairs", payload, 1.0) == ("pir", WeakState(1.0, 2, on, 2))


def test_zigbee2mqtt_occupancy_sensors() -> None:
    dep = synth.deployment(door=True)
    cfg = replace(live_config(dep), occupancy_sensor={"hall_motion": "pir:upstairs"})
    inbox = Inbox(cfg, dep, "payload", DeviceFilter((synth.DEVICE,)))
    assert "zigbee2mqtt/hall_motion" in inbox.subscriptions()
    assert "zigbee2mqtt/+" not in inbox.subscriptions()
    doc = {"battery": 100, "illuminance": 3, "occupancy": True, "location": "bedroom",
           "linkquality": 90, "timestamp": 2.0}
    assert inbox.parse("zigbee2mqtt/hall_motion", json.dumps(doc).encode(), 0.0) == (
        "pir", WeakState(2.0, 2, True, 3))
    assert inbox.parse("zigbee2mqtt/hall_motion", b'{"occupancy": false, "timestamp": 3}',
                       0.0) == ("pir", WeakState(3.0, 2, False, 2))
    assert inbox.parse("zigbee2mqtt/front_door", b'{"contact": true, "timestamp": 3}',
                       0.0) is not None  # the doors on the same template still read
    with pytest.raises(Reject) as info:
        inbox.parse("zigbee2mqtt/hall_motion", b'{"battery": 99, "timestamp": 4}', 0.0)
    assert info.value.reason == "missing_occupancy" and "missing_occupancy" in REASONS
    with pytest.raises(GreenlocError, match="sensor 'pir'"):
        live_config(replace(dep, live={"occupancy_sensor": {"x": "door:front"}}))


def test_frigate_zones_map_to_their_own_oracles() -> None:
    dep = synth.deployment()
    cfg = replace(live_config(replace(dep, live={
        "camera_sensor": {"kitchen_cam": "camera:kitchen"},
        "camera_zones": {"kitchen_cam": {"living_zone": "camera:living"}}})))
    inbox = Inbox(cfg, dep, "payload", DeviceFilter((synth.DEVICE,)))

    def event(kind: str, zones: list[str], label: str = "person", **more: object) -> bytes:
        after = {"camera": "kitchen_cam", "id": "e1", "label": label, "start_time": 1.0,
                 "end_time": 9.0 if kind == "end" else None, "current_zones": zones, **more}
        return json.dumps({"type": kind, "after": after, "timestamp": 2.0}).encode()

    assert inbox.parse("frigate/events", event("new", ["living_zone"]), 0.0) == (
        "camera", HardDetection(2.0, 1, "e1", 1.0, None))
    assert inbox.parse("frigate/events", event("update", ["porch", "living_zone"]), 0.0)[1] \
        == HardDetection(2.0, 1, "e1", 1.0, None)  # type: ignore[index]
    assert inbox.parse("frigate/events", event("end", []), 0.0)[1] == HardDetection(
        2.0, 0, "e1", 1.0, 9.0)  # type: ignore[index]  # no listed zone: the camera's own
    for label, more, reason in (("dog", {}, "other_label"),
                                ("person", {"false_positive": True}, "false_positive")):
        with pytest.raises(Ignore) as info:
            inbox.parse("frigate/events", event("new", [], label, **more), 0.0)
        assert info.value.reason == reason
    from greenloc.live.actuators import Switchboard
    from greenloc.live.stats import Stats
    sent: list[tuple[str, str]] = []
    Switchboard(cfg, dep, lambda t, p, **_: sent.append((t, p)), lambda _l: None,
                Stats()).switch(True, 0.0)
    assert sent == [("frigate/kitchen_cam/detect/set", "ON")]  # the zone is no camera
    with pytest.raises(GreenlocError, match="both a camera"):
        live_config(replace(dep, live={"camera_sensor": {"x": "camera:living"},
                                       "camera_zones": {"k": {"z": "camera:living"}}}))


def test_a_detection_that_moves_between_zones() -> None:
    from greenloc.live.windowing import OracleTracker

    dep = synth.deployment()
    tracker = OracleTracker(dep)
    tracker.hard(HardDetection(1.0, 0, "e", 1.0, None))  # in the kitchen
    tracker.hard(HardDetection(4.0, 1, "e", 1.0, None))  # moved to the living room's zone
    tracker.hard(HardDetection(7.0, 1, "e", 1.0, 8.0))  # ended there
    tracker.hard(HardDetection(10.0, 1, "f", 10.0, None))  # another, in the zone
    tracker.hard(HardDetection(12.0, None, "f", 10.0, None))  # left every listed zone
    start, end, _ = tracker.intervals(0, 20.0)
    assert (start.tolist(), end.tolist()) == ([1.0], [4.0])
    start, end, _ = tracker.intervals(1, 20.0)
    assert (start.tolist(), end.tolist()) == ([4.0, 10.0], [8.0, 12.0])


def test_live_table_errors_name_the_file() -> None:
    dep = synth.deployment()
    with pytest.raises(GreenlocError, match=r"^home/deployment\.toml: \[live\]: unknown key"):
        live_config(replace(dep, live={"colour": "red"}), "home/deployment.toml")
