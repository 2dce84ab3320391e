"""What the service says reads well: correction spans as times, a payload-clock drop that
names the way out, a switch turned by someone else, a camera whose actuator is never."""

from __future__ import annotations

import json
from dataclasses import replace
from datetime import datetime

import pytest

from greenloc.live.actuators import Switchboard, build_switches
from greenloc.live.adapters import REASONS, Inbox
from greenloc.live.config import live_config
from greenloc.live.messages import Reject, clock_text, message_time, span_text
from greenloc.live.stats import Stats
from greenloc.live.switches import Actuator
from greenloc.live.topics import DeviceFilter
from tests.live import synth

T_S = 1_798_040_000.0
"""A Unix time (December 2026): what the wall clock gives."""


def test_clock_text_is_a_date_for_unix_times_and_seconds_before() -> None:
    assert clock_text(T_S) == datetime.fromtimestamp(T_S).isoformat(sep=" ",
                                                                     timespec="seconds")
    assert clock_text(T_S + 0.25).endswith(".250")
    assert clock_text(12.5) == "12.5 s"
    assert span_text(T_S, T_S + 10.0) == f"{clock_text(T_S)} to {clock_text(T_S + 10.0)}"


def test_a_correction_span_is_logged_as_times_not_as_exponents() -> None:
    dep = synth.deployment()
    inbox = Inbox(live_config(dep), dep, "wall", DeviceFilter((synth.DEVICE,)))
    payload = json.dumps({"location": "kitchen", "start": T_S - 5.0, "end": T_S + 60.0})
    with pytest.raises(Reject) as exc:
        inbox.parse(f"greenloc/{synth.DEVICE}/teach", payload.encode(), T_S)
    assert exc.value.reason == "teach_future"
    assert "e+09" not in exc.value.detail
    assert clock_text(T_S - 5.0) in exc.value.detail and clock_text(T_S) in exc.value.detail


def test_a_message_without_timestamp_suggests_the_wall_clock() -> None:
    with pytest.raises(Reject) as exc:
        message_time({"rssi": -60}, "payload", T_S)
    assert exc.value.reason == "missing_timestamp"
    assert "--clock wall" in exc.value.detail and "--clock wall" in REASONS["missing_timestamp"]
    assert message_time({"rssi": -60}, "wall", T_S) == T_S


def _board() -> tuple[Switchboard, list[str]]:
    dep = synth.deployment()
    lines: list[str] = []
    return Switchboard(live_config(dep), dep, lambda *a, **k: None, lines.append,
                       Stats()), lines


def test_a_state_the_service_did_not_command_is_logged() -> None:
    board, lines = _board()
    state = "frigate/kitchen_cam/detect/state"
    board.switch(False, now_s=0.0)
    board.state(state, b"OFF", 10.0)  # its command confirmed: not a surprise
    board.state(state, b"OFF", 11.0)  # the same state again
    assert not any("not by the service" in ln for ln in lines)
    board.state(state, b"ON", 20.0)  # a user turns detection back on in Frigate
    surprise = [ln for ln in lines if "not by the service" in ln]
    assert surprise == [f"kitchen_cam turned on on {state}, not by the service (a user, or "
                        "the device itself): booked on from now; the service switches it at "
                        "its next change"]
    assert board.timeline["kitchen_cam"][-1] == (20.0, True)  # booked as it is


def test_a_first_state_report_is_not_a_surprise() -> None:
    board, lines = _board()
    board.state("frigate/kitchen_cam/detect/state", b"ON", 1.0)  # retained, at start
    assert not any("not by the service" in ln for ln in lines)


def test_a_camera_whose_actuator_is_never_is_not_switched() -> None:
    dep = synth.deployment(actuators={"camera:kitchen": Actuator("never")})
    names = {o for s in build_switches(live_config(dep), dep) for o in s.oracles}
    assert names == {"camera:living"}
    both = replace(dep, live={**dep.live, "exclude": ["camera:living"]})
    assert build_switches(live_config(both), both) == []
