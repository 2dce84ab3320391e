"""Refusals of the live service's inputs as a careless or hostile user gives them: every
``[live]`` number bounded (NaN refused), and the teach topic's payloads."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.cli import main
from greenloc.errors import GreenlocError
from greenloc.home.deployment import write_deployment
from greenloc.live.adapters import IGNORED, REASONS, Inbox
from greenloc.live.config import NUMBER_RANGES, LiveConfig, live_config
from greenloc.live.messages import Reject
from greenloc.live.topics import DeviceFilter
from greenloc.settings import flat_keys, flat_values
from tests.live import synth
from tests.live.conftest import free_port

DEP = synth.deployment()
KEYS = flat_keys(LiveConfig)
NUMBERS = sorted(k for k in NUMBER_RANGES if k in KEYS)
WHOLE = {k for k, key in KEYS.items() if key.kind is int}


def _config(key: str, value: object) -> LiveConfig:
    live = {**DEP.live, key: value}
    if key == "away_seconds":  # forget_seconds must be at least away_seconds
        live["forget_seconds"] = NUMBER_RANGES["forget_seconds"][1]
    if key == "forget_seconds":
        live["away_seconds"] = NUMBER_RANGES["away_seconds"][0]
    return live_config(replace(DEP, live=live), "deployment.toml")


def test_every_live_number_has_a_range_holding_its_default() -> None:
    numeric = [k for k, key in KEYS.items() if key.kind in (int, float) and not key.optional]
    assert sorted(numeric) == NUMBERS
    for key in NUMBERS:
        lo, hi = NUMBER_RANGES[key]
        assert lo <= flat_values(LiveConfig())[key] <= hi, key
        assert flat_values(_config(key, lo))[key] == lo


@pytest.mark.parametrize("key", NUMBERS)
def test_live_numbers_outside_their_range_are_refused(key: str) -> None:
    lo, hi = NUMBER_RANGES[key]
    for value in (math.nan, math.inf, -math.inf, 0, -1, hi * 10, 1e15, lo / 10):
        if value == 0 and lo <= 0:
            continue
        with pytest.raises(GreenlocError) as info:
            _config(key, value)
        text = str(info.value)
        assert text.startswith(f"deployment.toml: [live]: {key} must be a number in ") \
            and "\n" not in text, text


@settings(max_examples=60, deadline=None)
@given(key=st.sampled_from([k for k in NUMBERS if k not in WHOLE]),
       value=st.floats(allow_nan=True, allow_infinity=True))
def test_a_live_seconds_key_is_taken_exactly_when_in_its_range(key: str, value: float) -> None:
    lo, hi = NUMBER_RANGES[key]
    if lo <= value <= hi:
        try:
            config = _config(key, value)
        except GreenlocError as exc:  # a rule between two keys, not the range
            assert "at least" in str(exc)
        else:
            assert flat_values(config)[key] == value
    else:
        with pytest.raises(GreenlocError, match=f"{key} must be a number in"):
            _config(key, value)


def test_serve_refuses_confirm_tries_1e15_before_connecting(home: dict[str, Path],
                                                            tmp_path: Path) -> None:
    path = write_deployment(replace(DEP, live={**DEP.live, "confirm_tries": 1e15}),
                            tmp_path / "deployment.toml")
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(path), "--model", str(home["model"]),
        "--broker", f"mqtt://127.0.0.1:{free_port()}", "--state", str(tmp_path / "state"),
        "--device", synth.DEVICE, "--insecure"])
    assert result.exit_code == 2, result.output
    assert result.output.strip() == (f"greenloc: error: {path}: [live]: confirm_tries must be "
                                     "a number in [1, 100], got 1000000000000000.0")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deployment.toml"]


# ----------------------------------------------------------------------------- payloads

HUGE = b"1" + b"0" * 400
"""An integer JSON reads exactly and no float holds."""
NESTED = b'{"a": ' + b"[" * 30_000 + b"]" * 30_000 + b"}"
"""Nested deeper than Python's JSON reader goes (under the 64 KiB payload limit)."""
TEACH = f"greenloc/{synth.DEVICE}/teach"
RSS = f"espresense/devices/{synth.DEVICE}/kitchen-node"


def _inbox(clock: str) -> Inbox:
    dep = synth.deployment(door=True)
    return Inbox(live_config(dep), dep, clock, DeviceFilter((synth.DEVICE,)))  # type: ignore[arg-type]


def _reason(clock: str, topic: str, payload: bytes, now_s: float) -> str:
    with pytest.raises(Reject) as info:
        _inbox(clock).parse(topic, payload, now_s)
    assert info.value.reason in REASONS
    return info.value.reason


@pytest.mark.parametrize(("clock", "topic", "payload", "reason"), [
    # numbers no float holds, NaN and infinities (JSON's extensions Python reads)
    ("wall", RSS, b'{"rssi": -' + HUGE + b"}", "non_numeric_rssi"),
    ("wall", RSS, b'{"rssi": NaN}', "non_numeric_rssi"),
    ("wall", RSS, b'{"rssi": -Infinity}', "non_numeric_rssi"),
    ("payload", RSS, b'{"rssi": -60, "timestamp": ' + HUGE + b"}", "bad_timestamp"),
    ("payload", "greenloc/clock", b'{"timestamp": ' + HUGE + b"}", "bad_timestamp"),
    ("payload", "home/pir/upstairs", b'{"state": "ON", "location": "hall", "timestamp": '
     + HUGE + b"}", "bad_timestamp"),
    ("payload", "zigbee2mqtt/front_door", b'{"contact": true, "timestamp": NaN}',
     "bad_timestamp"),
    ("wall", TEACH, b'{"location": "kitchen", "end": ' + HUGE + b"}", "teach_bad_payload"),
    ("wall", TEACH, b'{"location": "kitchen", "start": -' + HUGE + b"}", "teach_bad_payload"),
    ("wall", TEACH, b'{"location": "kitchen", "start": NaN}', "teach_bad_payload"),
    ("wall", "frigate/events", b'{"type": "new", "after": {"id": "e", "camera": "kitchen_cam",'
     b' "label": "person", "start_time": ' + HUGE + b"}}", "bad_event"),
    # JSON nested beyond the reader's depth, on every JSON topic
    ("wall", RSS, NESTED, "malformed_json"),
    ("wall", TEACH, NESTED, "malformed_json"),
    ("wall", "frigate/events", NESTED, "malformed_json"),
    ("wall", "home/pir/upstairs", NESTED, "malformed_json"),
    ("wall", "zigbee2mqtt/front_door", NESTED, "malformed_json"),
    ("payload", "greenloc/clock", NESTED, "malformed_json"),
    # not UTF-8
    ("wall", RSS, b'{"rssi": -60, "x": "\xff\xfe"}', "malformed_json"),
    ("wall", TEACH, b"kitch\xffen", "teach_bad_payload"),
    ("wall", TEACH, b'{"location": "kitch\xffen"}', "malformed_json"),
    # the teach topic: bad JSON, unknown rooms, spans in the future, reversed, too long
    ("wall", TEACH, b'{"location": "kitchen"', "malformed_json"),
    ("wall", TEACH, b'"kitchen', "teach_bad_payload"),
    ("wall", TEACH, b'{"location": ["kitchen"]}', "teach_bad_payload"),
    ("wall", TEACH, b"Kitchen", "teach_unknown_location"),
    ("wall", TEACH, b'{"location": "attic"}', "teach_unknown_location"),
    ("wall", TEACH, b'{"location": "kitchen", "end": 200000}', "teach_future"),
    ("wall", TEACH, b'{"location": "kitchen", "start": 900, "end": 800}', "teach_reversed"),
    ("wall", TEACH, b'{"location": "kitchen", "start": -1e300, "end": 900}', "teach_too_long"),
    ("wall", TEACH, b'{"location": "kitchen", "start": 0, "end": 99000}', "teach_too_long"),
    ("wall", TEACH, b'{"location": "kitchen", "start": true}', "teach_bad_payload"),
    ("payload", TEACH, b"kitchen", "missing_timestamp"),
])
def test_hostile_payloads_are_dropped_by_reason(clock: str, topic: str, payload: bytes,
                                                reason: str) -> None:
    assert _reason(clock, topic, payload, 100_000.0) == reason


def test_a_day_long_correction_is_taken() -> None:
    doc = b'{"location": "hall", "start": 0, "end": 86400}'
    kind, message = _inbox("wall").parse(TEACH, doc, 90_000.0)  # type: ignore[misc]
    assert kind == "teach" and (message.start_s, message.end_s) == (0.0, 86_400.0)


def test_a_switch_state_nested_too_deep_is_ignored() -> None:
    from greenloc.live.actuators import Switchboard
    from greenloc.live.stats import Stats
    from greenloc.live.switches import Actuator

    zigbee = Actuator("switch", "zigbee2mqtt/plug/set", '{"state": "ON"}', '{"state": "OFF"}',
                      "zigbee2mqtt/plug", "ON", "OFF", "state")
    dep = synth.deployment(actuators={"camera:living": zigbee})
    lines: list[str] = []
    board = Switchboard(live_config(dep), dep, lambda *a, **k: None, lines.append,
                        Stats())
    assert board.state("zigbee2mqtt/plug", NESTED, 1.0)
    assert board.stats.ignored["switch_other_state"] == 1


@settings(max_examples=200, deadline=None)
@given(payload=st.one_of(st.binary(max_size=300), st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(["rssi", "timestamp", "location", "start", "end", "state",
                         "contact", "type", "after", "camera", "label", "start_time",
                         "end_time", "id", "occupancy"]), inner, max_size=6),
    max_leaves=20).map(lambda doc: json.dumps(doc).encode())),
       topic=st.sampled_from([RSS, TEACH, "frigate/events", "home/pir/upstairs",
                              "zigbee2mqtt/front_door", "greenloc/clock"]),
       clock=st.sampled_from(["wall", "payload"]))
def test_any_payload_is_a_message_or_a_reason(payload: bytes, topic: str, clock: str) -> None:
    try:
        _inbox(clock).parse(topic, payload, 100_000.0)
    except Reject as exc:
        assert exc.reason in REASONS or exc.reason in IGNORED


def _event(kind: str, start_s: float, end_s: float | None) -> bytes:
    after = {"id": "e1", "camera": "kitchen_cam", "label": "person", "start_time": start_s,
             "end_time": end_s}
    return json.dumps({"type": kind, "after": after}).encode()


@pytest.mark.parametrize(("kind", "start_s", "end_s"), [
    ("new", 100_000.0 + 1e6, None), ("update", 100_061.0, None),
    ("end", 99_000.0, 1e15), ("end", 99_000.0, 100_120.0)])
def test_a_camera_event_dated_ahead_is_refused(kind: str, start_s: float,
                                               end_s: float | None) -> None:
    """An end far ahead would mark the person in the camera's view for every window to
    come."""
    assert _reason("wall", "frigate/events", _event(kind, start_s, end_s),
                   100_000.0) == "event_future"


def test_a_camera_event_a_little_ahead_is_taken() -> None:
    parsed = _inbox("wall").parse("frigate/events", _event("end", 99_000.0, 100_030.0),
                                  100_000.0)
    assert parsed is not None and parsed[1].end_s == 100_030.0  # type: ignore[union-attr]


@pytest.mark.parametrize("payload", [b"not json", b"[1, 2]", NESTED, b'{"end_s": "30"}',
                                     b'{"end_s": true}', b'{"end_s": NaN}',
                                     b'{"end_s": ' + HUGE + b"}", b"\xff\xfe", b'{"x": 1}'])
def test_a_replay_takes_no_garbage_for_a_play_record(payload: bytes) -> None:
    """Anyone may publish on <base>/<device>/play: the replay's network thread must not
    die of it, nor take it for a play's end."""
    from greenloc.live.replay import play_end

    assert play_end(payload) is None
    assert play_end(b'{"end_s": 1030, "play": 1}') == 1030.0


def test_corrections_of_invented_devices_do_not_grow_the_flood_memory() -> None:
    from greenloc.live.adapters import teach

    dep = synth.deployment()
    adapter = teach.Teach(live_config(dep), dep, "wall", DeviceFilter(("*",)))
    cap = teach.MAX_FLOOD_DEVICES
    for i in range(cap):
        adapter.parse({"device": f"x{i}"}, b"kitchen", 1000.0)
    with pytest.raises(Reject) as info:  # 10 000 devices within 60 s: a flood
        adapter.parse({"device": "one-more"}, b"kitchen", 1001.0)
    assert info.value.reason == "teach_flood"
    adapter.parse({"device": "later"}, b"kitchen", 1061.0)  # the quiet ones forgotten
    assert len(adapter._recent) == 1
