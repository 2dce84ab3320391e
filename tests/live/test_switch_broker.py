"""The switches through a real mosquitto: a camera that answers (the test plays Frigate),
one that does not, Tasmota and Zigbee2MQTT plugs, a camera never switched with two
devices in the home, and a command the broker's ACL denies."""

from __future__ import annotations

import itertools
import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import paho.mqtt.client as paho
import pandas as pd
import pytest
from paho.mqtt.enums import CallbackAPIVersion

from greenloc.energy import deployment_energy_model, play_energy
from greenloc.live.checkpoint import safe_name
from greenloc.live.switches import Actuator
from tests.live import synth
from tests.live.conftest import (
    ACL,
    USERS,
    Broker,
    Observer,
    greenloc,
    replay_args,
    stop,
)
from tests.live.test_actuators import TASMOTA, ZIGBEE
from tests.live.test_broker import N_PLAYS, assert_same_as_batch, start_serve, wait_rows

TWIN = "apple:1005:9-26"
FAST = {"confirm_seconds": 0.3, "confirm_tries": 2, "stats_seconds": 0.5}
"""Switches given up quickly (a play lasts 0.3 s at speed 100), counters published often."""
LATE_S = 3.0
"""How late (payload seconds) a switch may be booked at least: the answer's round trip
through the broker, 30 ms of wall time at speed 100 (see :func:`_late_s`)."""
SPEED = 100
"""The replay's speed (payload seconds per wall second)."""


@dataclass
class Run:
    """What a serve and replay run left."""

    plays: pd.DataFrame
    observer: Observer
    state: Path
    log: str

    def sent(self, topic: str) -> list[bytes]:
        return self.observer.messages.get(topic, [])


@pytest.fixture
def client() -> Iterator[Callable[[Broker, Callable[[Any, paho.MQTTMessage], None], str],
                                  paho.Client]]:
    """An admin client of the test (a camera, a mirror) with its own callback."""
    made: list[paho.Client] = []

    def make(broker: Broker, on_message: Callable[[Any, paho.MQTTMessage], None],
             topic: str) -> paho.Client:
        ready = threading.Event()
        c = paho.Client(CallbackAPIVersion.VERSION2, client_id=f"test-client{len(made)}")
        c.username_pw_set("admin", USERS["admin"])
        c.on_message = lambda cl, _u, m: on_message(cl, m)
        c.on_subscribe = lambda *_: ready.set()
        c.on_connect = lambda cl, *_: cl.subscribe(topic, 1)
        c.connect("127.0.0.1", broker.port)
        c.loop_start()
        assert ready.wait(10), "the test's client did not subscribe"
        made.append(c)
        return c

    yield make
    for c in made:
        c.loop_stop()
        c.disconnect()


def _run(home: dict[str, Path], broker: Broker, observer: Observer, tmp_path: Path,
         replay: tuple[str, ...] = (), serve: tuple[str, ...] = ()) -> Run:
    state, log = tmp_path / "state", tmp_path / "serve.log"
    proc = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload",
                       *serve)
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(home, broker, tmp_path, "--speed", str(SPEED), *replay),
                   log=rlog)
    try:
        assert rep.wait(90) == 0, rlog.read_text()
        path = state / "devices" / safe_name(synth.DEVICE) / "plays.csv"
        wait_rows(path, N_PLAYS, 20, log)
    finally:
        code = stop(proc, log)
        stop(rep, rlog)
    assert code == 0, log.read_text()
    observer.wait_offline()
    return Run(pd.read_csv(path), observer, state, log.read_text())


def _late_s(observer: Observer, switches: dict[str, str], unanswered_first: int = 0) -> float:
    """How late (payload seconds) the service may book its switches: the slowest answer's
    round trip the observer saw (from a command topic's message to its answer topic's,
    ``switches``; the first ``unanswered_first`` commands have none), twice over and at
    the replay's speed, and :data:`LATE_S` at least (a loaded machine's broker can take
    100 ms, ten payload seconds)."""
    trips = [answer - command for command_topic, answer_topic in switches.items()
             for command, answer in zip(observer.arrived[command_topic][unanswered_first:],
                                        observer.arrived[answer_topic], strict=False)]
    return max([LATE_S, *(2 * SPEED * trip for trip in trips)])


def _energy(dep_actuators: dict[str, Actuator] | None = None) -> Any:
    return deployment_energy_model(synth.deployment(actuators=dep_actuators).oracles,
                                   len(synth.APS))


def _switched(plays: pd.DataFrame, energy: Any) -> np.ndarray:
    """The joules of each play with the oracles off exactly in S2 (found on at start)."""
    play_s = plays["play_seconds"].to_numpy()
    expected = play_energy(energy, play_s, np.where(plays["oracles_on"], play_s, 0.0)).total_j
    expected[0] -= energy.oracle_switch_on_j if plays["oracles_on"].iloc[0] else 0.0
    return np.asarray(expected)


def _commands(batch: list[dict[str, Any]], on: bytes = b"ON", off: bytes = b"OFF"
              ) -> list[bytes]:
    """The commands a switch gets: on at the start, at each change, on at the stop."""
    modes = [i["mode"] for i in batch]
    return [on] + [on if b == "S1" else off for a, b in itertools.pairwise(modes)
                   if a != b] + [on]


def test_a_camera_that_answers_confirms_and_the_energy_is_booked(
        home: dict[str, Path], batch: list[dict[str, Any]], make_broker: Any, observe: Any,
        client: Any, tmp_path: Path) -> None:
    """The test plays Frigate: it reads detect/set and answers on detect/state."""
    broker = make_broker()
    observer = observe(broker)

    def camera(c: paho.Client, m: paho.MQTTMessage) -> None:
        c.publish(m.topic.replace("/set", "/state"), m.payload, qos=1, retain=True)

    client(broker, camera, "frigate/+/detect/set")
    run = _run(home, broker, observer, tmp_path, replay=("--no-answer",))
    assert_same_as_batch(run.plays, batch)
    cams = ("kitchen_cam", "living_cam")
    # the camera answers the last command (the safe state) after the service is offline
    run.observer.wait(lambda: all(len(run.sent(f"frigate/{c}/detect/state"))
                                  >= len(_commands(batch)) for c in cams),
                      10, "the camera's answers")
    for cam in cams:
        assert run.sent(f"frigate/{cam}/detect/set") == _commands(batch)  # none sent again
        assert run.sent(f"frigate/{cam}/detect/state") == _commands(batch)
    assert run.plays["unconfirmed"].sum() == 0
    stats = json.loads((run.state / "stats.json").read_text())
    assert stats["switches"]["confirmed"] >= 2 * (len(_commands(batch)) - 1)
    assert stats["switches"]["unconfirmed"] == 0
    energy = _energy()
    # booked from the camera's answer on: at most the answer's round trip late
    late_s = _late_s(run.observer, {f"frigate/{c}/detect/set": f"frigate/{c}/detect/state"
                                    for c in cams})
    late_j = late_s * (energy.oracle_active_w - energy.oracle_standby_w)
    np.testing.assert_allclose(run.plays["energy_j"], _switched(run.plays, energy), atol=late_j)
    s2 = run.plays["mode"] == "S2"
    assert s2.any() and (run.plays["energy_j"][s2] < run.plays["energy_always_on_j"][s2]).all()
    assert "switches off: confirmed" in run.log


def test_a_camera_that_never_answers_is_retried_counted_and_booked_on(
        batch: list[dict[str, Any]], make_broker: Any, observe: Any, tmp_path: Path) -> None:
    home = synth.write_home(tmp_path / "home", live={**synth.deployment().live, **FAST})
    broker = make_broker()
    observer = observe(broker)
    run = _run(home, broker, observer, tmp_path, replay=("--no-answer",))
    assert_same_as_batch(run.plays, batch)
    sent = run.sent("frigate/kitchen_cam/detect/set")
    assert len(sent) > len(_commands(batch))  # sent again
    assert run.plays["unconfirmed"].sum() > 0
    stats = json.loads((run.state / "stats.json").read_text())
    assert stats["switches"]["retried"] > 0 and stats["switches"]["unconfirmed"] > 0
    assert stats["switches"]["confirmed"] == 0
    reported = json.loads(run.sent(f"greenloc/{synth.DEVICE}/stats")[-1])
    assert reported["service"]["switches"]["unconfirmed"] > 0
    energy = _energy()
    on_j = (energy.always_on_w + energy.oracle_active_w) * synth.PLAY_S
    np.testing.assert_allclose(run.plays["home_energy_j"], on_j)  # never confirmed off
    assert "unconfirmed" in run.log and ": confirmed" not in run.log


def test_tasmota_and_zigbee2mqtt_plugs(batch: list[dict[str, Any]], make_broker: Any,
                                       observe: Any, tmp_path: Path) -> None:
    plugs = {"camera:kitchen": TASMOTA, "camera:living": ZIGBEE}
    home = synth.write_home(tmp_path / "home", actuators=plugs)
    broker = make_broker()
    observer = observe(broker)
    run = _run(home, broker, observer, tmp_path)
    assert_same_as_batch(run.plays, batch)
    assert run.sent("cmnd/plug_kitchen/POWER") == _commands(batch)
    # the replay answers while it runs: not the service's first command, nor its last
    assert run.sent("stat/plug_kitchen/POWER") == _commands(batch)[1:-1]
    on, off = b'{"state": "ON"}', b'{"state": "OFF"}'
    assert run.sent("zigbee2mqtt/plug_living/set") == _commands(batch, on, off)
    assert run.sent("zigbee2mqtt/plug_living") == _commands(batch, on, off)[1:-1]
    assert not any(t.startswith("frigate/") and t != "frigate/events"
                   for t in observer.messages)
    assert run.plays["unconfirmed"].sum() == 0
    energy = _energy(plugs)
    kitchen = energy.oracles[0]
    assert (kitchen.standby_w, kitchen.switch_on_j) == pytest.approx((5.0125, 87.5))  # a plug
    late_s = _late_s(observer, {"cmnd/plug_kitchen/POWER": "stat/plug_kitchen/POWER",
                                "zigbee2mqtt/plug_living/set": "zigbee2mqtt/plug_living"},
                     unanswered_first=1)
    np.testing.assert_allclose(run.plays["energy_j"], _switched(run.plays, energy),
                               atol=late_s * (energy.oracle_active_w - energy.oracle_standby_w))


def test_a_camera_never_switched_and_two_devices_in_one_home(
        make_broker: Any, observe: Any, client: Any, tmp_path: Path) -> None:
    """The living room's camera is never switched (always on, booked on); a second
    wearable (the test mirrors the first one's readings) shares the home's energy."""
    never = {"camera:living": Actuator("never")}
    home = synth.write_home(tmp_path / "home", actuators=never)
    broker = make_broker()
    observer = observe(broker)

    def mirror(c: paho.Client, m: paho.MQTTMessage) -> None:
        c.publish(m.topic.replace(synth.DEVICE, TWIN), m.payload, qos=1)

    client(broker, mirror, f"espresense/devices/{synth.DEVICE}/+")
    run = _run(home, broker, observer, tmp_path, serve=("--device", TWIN))
    assert not any(t.startswith("frigate/living_cam/") for t in observer.messages)
    assert run.sent("frigate/kitchen_cam/detect/set")
    twin = pd.read_csv(run.state / "devices" / safe_name(TWIN) / "plays.csv")
    both = pd.merge(run.plays, twin, on="play", suffixes=("", "_twin"))
    assert len(both) >= N_PLAYS - 1 and set(both["n_devices"]) == {2}
    np.testing.assert_allclose(both["home_energy_j"], both["home_energy_j_twin"])
    np.testing.assert_allclose(both["energy_j"] + both["energy_j_twin"], both["home_energy_j"])
    energy = _energy(never)
    living = energy.oracles[1]
    assert living.standby_w == living.active_w == 4.0 and living.switch_on_j == 0.0
    floor = (energy.always_on_w + living.active_w + energy.oracles[2].active_w
             + energy.oracles[0].standby_w) * synth.PLAY_S
    assert (both["home_energy_j"] >= floor - 1e-9).all()  # the living room's 4 W always


def test_a_command_the_acl_denies_is_unconfirmed_and_reported(
        batch: list[dict[str, Any]], make_broker: Any, observe: Any, tmp_path: Path) -> None:
    home = synth.write_home(tmp_path / "home", live={**synth.deployment().live, **FAST})
    acl = ACL.replace("topic write frigate/+/detect/set\n", "", 1)
    assert acl != ACL
    # a bounded queue, as in docs/live.md: with none (0), mosquitto 2.0.11 closes the
    # connection of a client whose publication it denies
    broker = make_broker(acl=acl, queue=100_000)
    observer = observe(broker)
    run = _run(home, broker, observer, tmp_path)
    assert_same_as_batch(run.plays, batch)
    assert not run.sent("frigate/kitchen_cam/detect/set")  # the broker dropped them
    assert run.plays["unconfirmed"].sum() > 0
    stats = json.loads((run.state / "stats.json").read_text())
    assert stats["switches"]["unconfirmed"] > 0 and stats["switches"]["confirmed"] == 0
    reported = json.loads(run.sent(f"greenloc/{synth.DEVICE}/stats")[-1])
    assert reported["service"]["switches"]["unconfirmed"] > 0
    warnings = [line for line in run.log.splitlines() if "unconfirmed" in line]
    assert warnings and all("the ACL" in line for line in warnings)
    assert "switches off: confirmed" not in run.log  # never "cameras off" as done
    energy = _energy()
    np.testing.assert_allclose(run.plays["home_energy_j"],
                               (energy.always_on_w + energy.oracle_active_w) * synth.PLAY_S)


def test_a_broker_that_drops_the_service_at_each_denied_command_is_named_once(
        make_broker: Any, observe: Any, tmp_path: Path) -> None:
    """mosquitto with no queue bound closes the connection of a client whose publication
    its ACL denies: the service reconnects in a loop, says the likely cause once, and
    still stops at once on SIGTERM."""
    home = synth.write_home(tmp_path / "home", live={**synth.deployment().live, **FAST})
    broker = make_broker(acl=ACL.replace("topic write frigate/+/detect/set\n", "", 1))
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    proc = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload")
    try:
        deadline = time.monotonic() + 30
        while "times in a row" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        started = time.monotonic()
    finally:
        code = stop(proc, log)
    text = log.read_text()
    assert text.count("times in a row: a broker that drops a client for a publication its "
                      "ACL denies") == 1, text
    assert code == 0 and time.monotonic() - started < 10, text
