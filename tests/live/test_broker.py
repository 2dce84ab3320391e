"""greenloc serve and greenloc replay through a real mosquitto: the batch run's
decisions, a kill -9 and a restart, a broker that goes away."""

from __future__ import annotations

import itertools
import json
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from greenloc.live.checkpoint import safe_name
from greenloc.live.config import LiveConfig
from greenloc.live.publishers import ha_key
from tests.live import synth
from tests.live.conftest import Broker, Observer, greenloc, replay_args, serve_args, stop

N_PLAYS = 20


def plays_csv(state: Path) -> Path:
    return state / "devices" / safe_name(synth.DEVICE) / "plays.csv"


def n_rows(path: Path) -> int:
    if not path.is_file():
        return 0
    return max(0, len(path.read_text().splitlines()) - 1)


def wait_rows(path: Path, n: int, timeout: float, log: Path) -> None:
    deadline = time.monotonic() + timeout
    while n_rows(path) < n:
        if time.monotonic() > deadline:
            raise AssertionError(f"{path}: {n_rows(path)} of {n} plays after {timeout} s; "
                                 f"log:\n{log.read_text()}")
        time.sleep(0.05)


def assert_same_as_batch(live: pd.DataFrame, batch: list[dict[str, Any]]) -> None:
    assert list(live["play"]) == list(range(len(batch)))
    assert list(live["mode"]) == [i["mode"] for i in batch]
    assert list(live["action"]) == [i["action"] for i in batch]
    np.testing.assert_array_equal(live["error_t"].to_numpy(),
                                  np.array([i["error_t"] for i in batch]))
    np.testing.assert_array_equal(live["reward"].to_numpy(),
                                  np.array([i["reward"] for i in batch]))
    assert list(live["n_oracle_labels"]) == [i["n_oracle_labels"] for i in batch]


def start_serve(home: dict[str, Path], broker: Broker, state: Path, tmp_path: Path,
                observer: Observer, log: Path, *extra: str) -> Any:
    before = len(observer.messages.get("greenloc/status", []))
    proc = greenloc(*serve_args(home, broker, state, tmp_path, *extra), log=log)
    observer.wait(lambda: observer.messages.get("greenloc/status", [])[before:].count(b"online")
                  > 0 or proc.poll() is not None, 30, "the service to be online")
    assert proc.poll() is None, log.read_text()
    return proc


@pytest.mark.parametrize("speed", ["100", "200"])
def test_replay_into_serve_gives_the_batch_decisions(speed: str, home: dict[str, Path],
                                                     batch: list[dict[str, Any]],
                                                     make_broker: Any, observe: Any,
                                                     tmp_path: Path) -> None:
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload")
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(home, broker, tmp_path, "--speed", speed), log=rlog)
    assert rep.wait(60) == 0, rlog.read_text()
    wait_rows(plays_csv(state), N_PLAYS, 20, log)
    assert stop(serve, log) == 0, log.read_text()
    observer.wait_offline()
    assert_same_as_batch(pd.read_csv(plays_csv(state)), batch)
    windows = pd.read_csv(plays_csv(state).with_name("locations.csv"))
    assert len(windows) == N_PLAYS * 30 and set(windows["location"]) <= set(synth.LOCATIONS)
    modes = {i["mode"] for i in batch}
    assert modes == {"S1", "S2"}  # the controller switched the cameras both ways
    # the location: JSON at every window, retained; Home Assistant discovery; status
    topic = f"greenloc/{synth.DEVICE}/location"
    locations = [json.loads(p) for p in observer.messages[topic]]
    assert len(locations) == N_PLAYS * 30 - LiveConfig().presence.lag_windows  # the last ones owed
    assert set(locations[0]) >= {"time", "location", "probability", "mode"}
    assert {m["location"] for m in locations} <= set(synth.LOCATIONS)
    late = observe(broker)  # a client that comes later gets the retained state
    discovery = f"homeassistant/sensor/greenloc_testhome/{ha_key(synth.DEVICE)}/config"
    late.wait(lambda: {topic, discovery, "greenloc/status"} <= set(late.messages), 10,
              "the retained messages")
    assert all(late.retained[t] for t in (topic, discovery, "greenloc/status"))
    assert json.loads(late.messages[topic][0]) == locations[-1]
    config = json.loads(late.messages[discovery][0])
    assert config["state_topic"] == topic and config["availability_topic"] == "greenloc/status"
    tracker = discovery.replace("/sensor/", "/device_tracker/").replace("/config",
                                                                         "_presence/config")
    presence = f"greenloc/{synth.DEVICE}/presence"
    late.wait(lambda: {tracker, presence} <= set(late.messages), 10, "the tracker")
    assert json.loads(late.messages[tracker][0])["state_topic"] == presence
    assert late.messages[presence] == [b"not_home"]  # the clean stop
    assert set(locations[-1]["probabilities"]) == set(synth.LOCATIONS)
    assert late.messages["greenloc/status"] == [b"offline"]
    # the detectors were switched as the modes changed
    sequence = [i["mode"] for i in batch]
    expected = [b"ON"] + [b"ON" if b == "S1" else b"OFF"
                          for a, b in itertools.pairwise(sequence) if a != b] + [b"ON"]  # stop
    for camera in ("kitchen_cam", "living_cam"):  # a command sent again is one switch
        sent = observer.messages[f"frigate/{camera}/detect/set"]
        assert [k for k, _ in itertools.groupby(sent)] == expected
    assert "replay:" in rlog.read_text()
    assert json.loads((state / "stats.json").read_text())["lost"] == 0  # none in the gaps


def test_a_door_contact_through_mosquitto(door_home: dict[str, Path],
                                          door_batch: list[dict[str, Any]], make_broker: Any,
                                          observe: Any, tmp_path: Path) -> None:
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(door_home, broker, state, tmp_path, observer, log, "--clock", "payload")
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(door_home, broker, tmp_path, "--speed", "100"), log=rlog)
    assert rep.wait(60) == 0, rlog.read_text()
    wait_rows(plays_csv(state), N_PLAYS, 20, log)
    assert stop(serve, log) == 0, log.read_text()
    assert_same_as_batch(pd.read_csv(plays_csv(state)), door_batch)
    doors = observer.messages["zigbee2mqtt/front_door"]
    assert len(doors) > 2 and {json.loads(p)["contact"] for p in doors} == {True, False}
    stats = json.loads((state / "stats.json").read_text())
    assert stats["accepted"]["door"] == len(doors) and stats["dropped"] == {}


def test_kill_9_and_restart_lose_no_play_and_apply_none_twice(home: dict[str, Path],
                                                              batch: list[dict[str, Any]],
                                                              make_broker: Any, observe: Any,
                                                              tmp_path: Path) -> None:
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload")
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(home, broker, tmp_path, "--speed", "50"), log=rlog)
    wait_rows(plays_csv(state), 6, 30, log)
    serve.send_signal(signal.SIGKILL)
    assert serve.wait(10) == -signal.SIGKILL
    killed_at = n_rows(plays_csv(state))
    assert killed_at < N_PLAYS
    serve = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload")
    assert rep.wait(90) == 0, rlog.read_text()
    wait_rows(plays_csv(state), N_PLAYS, 30, log)
    assert stop(serve, log) == 0, log.read_text()

    live = pd.read_csv(plays_csv(state))
    assert len(live) == N_PLAYS  # none applied twice
    assert_same_as_batch(live, batch)
    assert "1 device(s) resumed" in log.read_text()


def test_broker_restart_is_survived(home: dict[str, Path], batch: list[dict[str, Any]],
                                    make_broker: Any, observe: Any, tmp_path: Path) -> None:
    broker = make_broker(persistence=True)
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload")
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(home, broker, tmp_path, "--speed", "50"), log=rlog)
    wait_rows(plays_csv(state), 5, 30, log)
    broker.stop()
    time.sleep(1.0)
    broker.start()
    assert rep.wait(90) == 0, rlog.read_text()
    wait_rows(plays_csv(state), N_PLAYS, 30, log)
    assert stop(serve, log) == 0
    text = log.read_text()
    assert "lost the broker" in text and "(again" in text
    assert_same_as_batch(pd.read_csv(plays_csv(state)), batch)
