"""The switches without a broker: commands, confirmations, retries, the timeline of the
confirmed states, and the home's energy split among its devices."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.energy import deployment_energy_model, oracle_energy_j
from greenloc.errors import GreenlocError
from greenloc.home.deployment import write_deployment
from greenloc.live.actuators import (
    Booking,
    Switchboard,
    build_switches,
    check_own_topics,
    service_topics,
    share_energy,
)
from greenloc.live.config import live_config
from greenloc.live.stats import Stats
from greenloc.live.switches import Actuator, actuators
from tests.live import synth
from tests.live.test_broker import assert_same_as_batch
from tests.live.test_engine import _Loop, _plays

TASMOTA = Actuator("switch", "cmnd/plug_kitchen/POWER", "ON", "OFF", "stat/plug_kitchen/POWER",
                   "ON", "OFF", "")
ZIGBEE = Actuator("switch", "zigbee2mqtt/plug_living/set", '{"state": "ON"}',
                  '{"state": "OFF"}', "zigbee2mqtt/plug_living", "ON", "OFF", "state")


class _Sent(list[tuple[str, str]]):
    def __call__(self, topic: str, payload: str, *, retain: bool = False, qos: int = 0) -> None:
        self.append((topic, payload))


def _board(live: dict[str, Any] | None = None,
           actuators: dict[str, Actuator] | None = None) -> tuple[Switchboard, _Sent, list[str]]:
    dep = synth.deployment(actuators=actuators)
    if live is not None:
        dep = replace(dep, live={**dep.live, **live})
    sent, lines = _Sent(), []
    return Switchboard(live_config(dep), dep, sent, lines.append, Stats()), sent, \
        lines


def test_a_command_counts_when_its_state_confirms_it() -> None:
    board, sent, lines = _board()
    board.switch(False, now_s=0.0)
    assert sent == [("frigate/kitchen_cam/detect/set", "OFF"),
                    ("frigate/living_cam/detect/set", "OFF")]
    assert board.subscriptions() == ["frigate/kitchen_cam/detect/state",
                                     "frigate/living_cam/detect/state"]
    assert board.state("frigate/kitchen_cam/detect/state", b"OFF", 100.0)
    assert not board.state("frigate/events", b"{}", 100.0)  # not a state topic
    assert list(board.pending) == ["living_cam"] and not any("confirmed" in x for x in lines)
    assert board.state("frigate/living_cam/detect/state", b"OFF", 100.5)
    assert lines[-1] == "switches off: confirmed" and board.stats.switches["confirmed"] == 2
    board.switch(False, now_s=1.0)  # the same state: nothing sent
    assert len(sent) == 2
    # the play [90, 110): on until each camera confirmed off, then off
    assert board.on_seconds(90.0, 110.0) == {"camera:kitchen": (10.0, 0),
                                            "camera:living": (10.5, 0)}
    assert board.on_seconds(110.0, 140.0) == {"camera:kitchen": (0.0, 0),
                                             "camera:living": (0.0, 0)}
    board.switch(True, now_s=2.0)
    board.state("frigate/kitchen_cam/detect/state", b"ON", 150.0)
    assert board.on_seconds(140.0, 170.0)["camera:kitchen"] == (20.0, 1)  # one switch-on
    assert board.on_seconds(140.0, 170.0)["camera:living"] == (0.0, 0)  # not confirmed yet
    board.prune(140.0)
    assert board.timeline["kitchen_cam"] == [(100.0, False), (150.0, True)]


def test_an_unconfirmed_command_is_sent_again_then_counted_and_booked_as_before() -> None:
    board, sent, lines = _board({"confirm_seconds": 2.0, "confirm_tries": 3})
    board.switch(False, now_s=0.0)
    board.state("frigate/kitchen_cam/detect/state", b"OFF", 10.0)
    for now in (1.0, 2.5, 4.0, 4.6, 6.6):
        board.check(now)
    living = [p for t, p in sent if t == "frigate/living_cam/detect/set"]
    assert living == ["OFF", "OFF", "OFF"]  # 3 tries, 2 s apart, then given up
    assert dict(board.stats.switches) == {"confirmed": 1, "retried": 2, "unconfirmed": 1}
    assert board.take_unconfirmed() == 1 and board.take_unconfirmed() == 0
    warning = [x for x in lines if "unconfirmed" in x]
    assert len(warning) == 1 and "frigate/living_cam/detect/state" in warning[0]
    assert "booked as unknown, so on" in warning[0] and "ACL" in warning[0]
    assert board.on_seconds(20.0, 50.0) == {"camera:kitchen": (0.0, 0),
                                           "camera:living": (30.0, 0)}
    assert not board.pending
    # a state the switch reports that is neither of its states is counted, not taken
    board.state("frigate/living_cam/detect/state", b"MAYBE", 60.0)
    assert board.stats.ignored["switch_other_state"] == 1 and board.confirmed["living_cam"] is None


def test_plugs_never_and_exclude_make_the_switches() -> None:
    board, sent, _ = _board(actuators={"camera:kitchen": TASMOTA, "camera:living": ZIGBEE})
    board.switch(False, now_s=0.0)
    assert sent == [("cmnd/plug_kitchen/POWER", "OFF"),
                    ("zigbee2mqtt/plug_living/set", '{"state": "OFF"}')]
    assert board.state("zigbee2mqtt/plug_living", b'{"state": "OFF", "power": 0.4}', 5.0)
    assert board.state("stat/plug_kitchen/POWER", b"OFF", 5.0)
    assert board.confirmed == {"cmnd/plug_kitchen/POWER": False,
                               "zigbee2mqtt/plug_living/set": False}
    assert board.safe_commands() == [("cmnd/plug_kitchen/POWER", "ON"),
                                     ("zigbee2mqtt/plug_living/set", '{"state": "ON"}')]
    never, sent, _ = _board(actuators={"camera:living": Actuator("never")})
    never.switch(False, now_s=0.0)
    assert sent == [("frigate/kitchen_cam/detect/set", "OFF")]
    assert [s.oracles for s in never.switches] == [("camera:kitchen",)]
    camera, sent, _ = _board({"exclude": ["camera:kitchen"]},
                             {"camera:living": Actuator("frigate_camera")})
    camera.switch(False, now_s=0.0)
    assert sent == [("frigate/living_cam/enabled/set", "OFF")]
    assert camera.subscriptions() == ["frigate/living_cam/enabled/state"]


def test_one_camera_is_switched_one_way() -> None:
    dep = synth.deployment(actuators={"camera:living": Actuator("frigate_camera")})
    dep = replace(dep, live={**dep.live, "camera_sensor": {"cam": "camera:kitchen"},
                             "camera_zones": {"cam": {"sofa": "camera:living"}}})
    with pytest.raises(GreenlocError, match="name different actuators"):
        build_switches(live_config(dep), dep)
    for key, value in (("confirm_seconds", 0), ("confirm_tries", 1.5)):
        with pytest.raises(GreenlocError, match=key):
            live_config(replace(dep, live={key: value}))


def test_the_home_energy_is_split_by_the_documented_rule() -> None:
    energy = deployment_energy_model(synth.deployment().oracles, len(synth.APS))
    kitchen, living, pir = energy.oracles
    play_s = 30.0
    booking = Booking({"camera:kitchen": (0.0, 0), "camera:living": (12.0, 1)}, lost=3,
                      unconfirmed=1)
    shares = share_energy(energy, play_s, booking, ["a", "b", "c"], ["b", "c"], first=False)
    oracle_j = (oracle_energy_j(kitchen, play_s, 0.0, 0)
                + oracle_energy_j(living, play_s, 12.0, 1)
                + oracle_energy_j(pir, play_s, play_s, 0))  # the PIR: never switched
    always_j = energy.always_on_w * play_s
    assert shares["a"]["energy_j"] == pytest.approx(always_j / 3)  # asked for nothing
    assert shares["b"]["energy_j"] == pytest.approx(always_j / 3 + oracle_j / 2)
    assert sum(s["energy_j"] for s in shares.values()) == pytest.approx(always_j + oracle_j)
    assert [s["home_energy_j"] for s in shares.values()] == [
        pytest.approx(always_j + oracle_j)] * 3
    assert {(s["n_devices"], s["lost"], s["unconfirmed"]) for s in shares.values()} == {(3, 3, 1)}
    assert shares["a"]["energy_rss_only_j"] == pytest.approx(
        energy.rss_only_baseline_j(play_s) / 3)
    nobody = share_energy(energy, play_s, booking, ["a", "b"], [], first=True)
    assert nobody["a"]["energy_j"] == pytest.approx((always_j + oracle_j) / 2)  # on anyway
    assert nobody["a"]["energy_always_on_j"] == pytest.approx(
        ((energy.always_on_w + energy.oracle_active_w) * play_s + energy.oracle_switch_on_j) / 2)


def test_unconfirmed_switches_book_the_cameras_on(home: dict[str, Path],
                                                  batch: list[dict[str, Any]],
                                                  tmp_path: Path) -> None:
    """Nobody answers: the decisions are the batch run's, every play is booked with the
    cameras on, and the switches wait (no confirmation)."""
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    loop.echo = False
    loop.run(loop.events)
    loop.engine.close()
    plays = _plays(tmp_path / "state")
    assert_same_as_batch(plays, batch)
    energy = deployment_energy_model(synth.deployment().oracles, len(synth.APS))
    on_j = (energy.always_on_w + energy.oracle_active_w) * synth.PLAY_S
    np.testing.assert_allclose(plays["home_energy_j"], on_j)
    assert loop.engine.stats.switches["confirmed"] == 0 and loop.engine.switches.pending


def test_confirmed_switches_book_the_batch_energy(home: dict[str, Path],
                                                  batch: list[dict[str, Any]],
                                                  tmp_path: Path) -> None:
    """Frigate answers at once: the live booking is the batch run's energy (one device,
    the cameras off exactly in S2), but for the first play's switch-on: the service found
    the cameras on."""
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    loop.run(loop.events)
    loop.engine.close()
    plays = _plays(tmp_path / "state")
    dep = synth.deployment()
    energy = deployment_energy_model(dep.oracles, len(synth.APS))
    from greenloc.energy import play_energy
    expected = play_energy(energy, plays["play_seconds"],
                           np.where(plays["oracles_on"], plays["play_seconds"], 0.0)).total_j
    expected[0] -= energy.oracle_switch_on_j  # found on
    np.testing.assert_allclose(plays["energy_j"], expected, rtol=1e-12)
    np.testing.assert_allclose(plays["home_energy_j"], plays["energy_j"])
    assert set(plays["n_devices"]) == {1} and plays["unconfirmed"].sum() == 0
    assert loop.engine.stats.switches["confirmed"] > 0


def test_two_devices_share_the_home_energy(home: dict[str, Path], tmp_path: Path) -> None:
    twin = "apple:1005:9-26"
    loop = _Loop(home, tmp_path / "state", ("*",), twin=twin)
    loop.run(loop.events)
    loop.engine.close()
    a, b = _plays(tmp_path / "state"), _plays(tmp_path / "state", twin)
    both = pd.merge(a, b, on="play", suffixes=("_a", "_b"))
    assert len(both) == len(a) == len(b) > 0
    np.testing.assert_allclose(both["home_energy_j_a"], both["home_energy_j_b"])
    np.testing.assert_allclose(both["energy_j_a"] + both["energy_j_b"], both["home_energy_j_a"])
    assert set(a["n_devices"]) == {2}


def test_a_deployment_with_plugs_is_written_and_read(tmp_path: Path) -> None:
    from greenloc.home.deployment import read_deployment
    dep = synth.deployment(actuators={"camera:kitchen": TASMOTA, "camera:living": ZIGBEE})
    again = read_deployment(write_deployment(dep, tmp_path / "deployment.toml"))
    assert list(actuators(again).values()) == [TASMOTA, ZIGBEE, Actuator("never")]


def test_serve_refuses_a_camera_switched_two_ways_before_writing(home: dict[str, Path],
                                                                 tmp_path: Path) -> None:
    from greenloc.live.service import read_setup
    dep = synth.deployment(actuators={"camera:living": Actuator("frigate_camera")})
    dep = replace(dep, live={**dep.live, "camera_sensor": {"cam": "camera:kitchen"},
                             "camera_zones": {"cam": {"sofa": "camera:living"}}})
    path = write_deployment(dep, tmp_path / "deployment.toml")
    with pytest.raises(GreenlocError) as info:
        read_setup(path, home["model"])
    assert str(info.value).startswith(f"{path}: [[oracles]]: the oracles of Frigate camera")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deployment.toml"]


def _plug(command: str, state: str) -> Actuator:
    return Actuator("switch", command, "ON", "OFF", state, "ON", "OFF", "")


def _refused(actuators: dict[str, Actuator], live: dict[str, Any] | None = None,
             door: bool = False) -> str:
    dep = synth.deployment(door=door, actuators=actuators)
    dep = replace(dep, live={**dep.live, **(live or {})})
    with pytest.raises(GreenlocError) as info:
        build_switches(live_config(dep), dep, "deployment.toml: [[oracles]]")
    text = str(info.value)
    assert "\n" not in text and text.startswith("deployment.toml: [[oracles]]: "), text
    return text


def test_no_topic_is_one_switchs_command_and_anothers_state() -> None:
    text = _refused({"camera:kitchen": _plug("cmnd/a/POWER", "stat/a/POWER"),
                     "camera:living": _plug("stat/a/POWER", "stat/b/POWER")})
    assert "oracle camera:living: actuator command_topic: command topic 'stat/a/POWER' is " \
        "also the state topic of oracle camera:kitchen: actuator state_topic" in text
    # a plug's command on a Frigate camera's state topic, and the reverse
    text = _refused({"camera:living": _plug("frigate/kitchen_cam/detect/state", "stat/b/POWER")})
    assert "command topic 'frigate/kitchen_cam/detect/state'" in text
    assert "Frigate camera 'kitchen_cam'" in text and "[live] detect_state_topic" in text
    text = _refused({"camera:living": _plug("cmnd/b/POWER", "frigate/kitchen_cam/detect/set")})
    assert "state topic 'frigate/kitchen_cam/detect/set' is also the command topic" in text
    # two switches' commands on one topic (a plug and a Frigate camera), two states on one
    assert "two switches' command" in _refused(
        {"camera:living": _plug("frigate/kitchen_cam/detect/set", "stat/b/POWER")})
    assert "used by two switches" in _refused(
        {"camera:kitchen": _plug("cmnd/a/POWER", "stat/x/POWER"),
         "camera:living": _plug("cmnd/b/POWER", "stat/x/POWER")})
    # Frigate's templates made to collide
    text = _refused({"camera:living": Actuator("frigate_camera")},
                    {"detect_state_topic": "f/{camera}/living_cam",
                     "enabled_topic": "f/kitchen_cam/{camera}"})
    assert "Frigate camera 'living_cam' (camera:living, actuator 'frigate_camera', [live] " \
        "enabled_topic): command topic 'f/kitchen_cam/living_cam' is also the state topic " \
        "of Frigate camera 'kitchen_cam'" in text


@pytest.mark.parametrize(("topic", "purpose"), [
    ("greenloc/status", "the service's status topic"),
    ("greenloc/irk:0a1b2c3d/play", "play topic of a device"),
    ("greenloc/other/location", "location topic of a device"),
    ("greenloc/x/stats", "stats topic"),
    ("greenloc/x/presence", "presence topic"),
    ("greenloc/anyone/teach", "its teach messages (greenloc/+/teach)"),
    ("homeassistant/switch/plug/config", "discovery topics (homeassistant/#)"),
    ("homeassistant", "discovery topics"),
    ("frigate/events", "its camera messages"),
    ("espresense/devices/someone/kitchen-node", "its rss messages (espresense/devices/+/+)"),
    ("home/pir/anything", "its pir messages (home/pir/+)"),
    ("greenloc/clock", "its clock messages"),
])
@pytest.mark.parametrize("role", ["command", "state"])
def test_no_switch_topic_is_one_the_service_uses_otherwise(topic: str, purpose: str,
                                                           role: str) -> None:
    plug = _plug(topic, "stat/b/POWER") if role == "command" else _plug("cmnd/b/POWER", topic)
    text = _refused({"camera:living": plug})
    assert f"oracle camera:living: actuator {role}_topic: {role} topic {topic!r} is taken: " \
        in text
    assert purpose in text, text


def test_switch_topics_follow_the_live_templates() -> None:
    # the door contact's topic (Zigbee2MQTT), a moved base topic and discovery prefix
    assert "its door messages (zigbee2mqtt/front_door)" in _refused(
        {"camera:living": _plug("cmnd/b/POWER", "zigbee2mqtt/front_door")}, door=True)
    assert "the service's status topic" in _refused(
        {"camera:living": _plug("home/gl/status", "stat/b/POWER")}, {"base_topic": "home/gl"})
    assert "discovery topics (ha/#)" in _refused(
        {"camera:living": _plug("cmnd/b/POWER", "ha/x")}, {"discovery_prefix": "ha"})
    # a Frigate state template that lands on the RSS topics
    assert "[live] detect_state_topic" in _refused(
        {}, {"detect_state_topic": "espresense/devices/{camera}/x"})
    # other plugs of Zigbee2MQTT beside a door contact are fine, as are the defaults
    dep = synth.deployment(door=True, actuators={"camera:living": ZIGBEE})
    assert len(build_switches(live_config(dep), dep)) == 2
    assert "greenloc/+/teach" in [f for f, _ in service_topics(live_config(dep), dep)]


def test_serve_and_replay_refuse_a_switch_answering_for_another_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    from click.testing import CliRunner

    from greenloc.cli import main
    from tests.live.conftest import free_port
    dep = synth.deployment(actuators={"camera:kitchen": _plug("cmnd/a/POWER", "stat/a/POWER"),
                                      "camera:living": _plug("stat/a/POWER", "stat/b/POWER")})
    path = write_deployment(dep, tmp_path / "deployment.toml")
    url = f"mqtt://127.0.0.1:{free_port()}"  # no broker at all: refused before connecting
    for args in (["serve", "--model", str(home["model"]), "--state", str(tmp_path / "state"),
                  "--device", synth.DEVICE],
                 ["replay", "--recording", str(home["recording"]), "--device", synth.DEVICE]):
        result = CliRunner().invoke(main, [*args, "--deployment", str(path), "--broker", url,
                                           "--insecure"])
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"greenloc: error: {path}: [[oracles]]: "
                                                       "oracle camera:living: actuator "
                                                       "command_topic"), result.output
        assert sorted(p.name for p in tmp_path.iterdir()) == ["deployment.toml"]


@pytest.mark.parametrize(("live", "words"), [
    ({"base_topic": "home/pir"}, ("the service's status topic (home/pir/status) meets a "
                                  "topic the service reads for its pir messages (home/pir/+)",)),
    ({"base_topic": "espresense/devices"}, ("location topic of a device", "its rss messages")),
    ({"base_topic": "frigate", "camera_topic": "frigate/status"}, ("its camera messages",)),
    ({"discovery_prefix": "frigate"}, ("discovery topics (frigate/#)", "its camera messages")),
    ({"discovery_prefix": "espresense"}, ("discovery topics", "its rss messages")),
    ({"clock_topic": "greenloc/status"}, ("status topic", "its clock messages")),
    ({"door_topic": "greenloc/{sensor}/play", "door_sensor": {"irk": "door:front"}},
     ("play topic", "its door messages")),
])
def test_the_service_reads_none_of_its_own_topics(live: dict[str, Any],
                                                  words: tuple[str, ...]) -> None:
    dep = synth.deployment(door=True)
    dep = replace(dep, live={**dep.live, **live})
    with pytest.raises(GreenlocError) as info:
        check_own_topics(live_config(dep), dep, "deployment.toml: [live]")
    text = str(info.value)
    assert text.startswith("deployment.toml: [live]: ") and "\n" not in text
    for word in words:
        assert word in text, text


def test_the_default_topics_and_a_moved_base_are_fine() -> None:
    for live in ({}, {"base_topic": "home/greenloc"}, {"discovery_prefix": "ha"}):
        dep = synth.deployment(door=True)
        dep = replace(dep, live={**dep.live, **live})
        check_own_topics(live_config(dep), dep, "deployment.toml: [live]")


def test_serve_and_replay_refuse_own_topics_before_connecting(home: dict[str, Path],
                                                              tmp_path: Path) -> None:
    from click.testing import CliRunner

    from greenloc.cli import main
    from tests.live.conftest import free_port
    dep = synth.deployment()
    dep = replace(dep, live={**dep.live, "base_topic": "home/pir"})
    path = write_deployment(dep, tmp_path / "deployment.toml")
    url = f"mqtt://127.0.0.1:{free_port()}"
    for args in (["serve", "--model", str(home["model"]), "--state", str(tmp_path / "state"),
                  "--device", synth.DEVICE],
                 ["replay", "--recording", str(home["recording"]), "--device", synth.DEVICE]):
        result = CliRunner().invoke(main, [*args, "--deployment", str(path), "--broker", url,
                                           "--insecure"])
        assert result.exit_code == 2, result.output
        assert result.output.startswith(f"greenloc: error: {path}: [live]: the service's "
                                        "status topic (home/pir/status)"), result.output
        assert len(result.output.strip().splitlines()) == 1
        assert sorted(p.name for p in tmp_path.iterdir()) == ["deployment.toml"]


_LEVELS = st.sampled_from(["cmnd", "stat", "a", "b", "greenloc", "status", "frigate",
                           "events", "home", "pir", "upstairs", "zigbee2mqtt"])
_TOPICS = st.lists(_LEVELS, min_size=1, max_size=3).map("/".join)


@settings(max_examples=150, deadline=None)
@given(topics=st.lists(_TOPICS, min_size=4, max_size=4))
def test_accepted_switches_never_share_or_take_a_topic(topics: list[str]) -> None:
    """Whatever the plugs' topics: either refused in one line, or no topic is both a
    command and a state, none is two switches', none meets a topic of the service."""
    from greenloc.live.topics import filter_matches
    kitchen, living = _plug(topics[0], topics[1]), _plug(topics[2], topics[3])
    if topics[0] == topics[1] or topics[2] == topics[3]:
        return  # one plug's own command = its state: the deployment's check refuses it
    dep = synth.deployment(actuators={"camera:kitchen": kitchen, "camera:living": living})
    config = live_config(dep)
    try:
        switches = build_switches(config, dep)
    except GreenlocError as exc:
        assert "\n" not in str(exc)
        return
    commands = [s.command_topic for s in switches]
    states = [s.state_topic for s in switches]
    assert not set(commands) & set(states)
    assert len(set(states)) == len(states) and len(set(commands)) == len(commands)
    for topic in commands + states:
        assert not any(filter_matches(f, topic) for f, _ in service_topics(config, dep))
