"""Nobody home, and the service down: a play without a reading of the device is no
controller play (the switches take their safe state while no device is present), and the
plays a stopped service missed are one gap, never processed, no switch toggled for them."""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.home.folder import Intervals, read_tables, write_recording
from greenloc.live.service import read_setup
from tests.live import synth
from tests.live.conftest import greenloc, replay_args, stop, with_live
from tests.live.test_broker import N_PLAYS, plays_csv, start_serve, wait_rows
from tests.live.test_engine import _Loop, _plays
from tests.live.test_teach import T0

SILENCE_S = 300.0


class _ClockedLoop(_Loop):
    """The engine's loop, each switch command kept with the engine's clock when sent."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.commands: list[tuple[float, str, str]] = []
        super().__init__(*args, **kwargs)

    def _publish(self, topic: str, payload: str, *, retain: bool = False,
                 qos: int = 0) -> None:
        if topic.endswith("/detect/set"):
            clock = self.engine.tracking.times.clock_s if hasattr(self, "engine") else None
            self.commands.append((float("-inf") if clock is None else clock, topic, payload))
        super()._publish(topic, payload, retain=retain, qos=qos)

    def wanted_at(self, camera: str, t_s: float) -> str | None:
        """The camera's last command sent at or before ``t_s``."""
        last = None
        for clock, topic, payload in self.commands:
            if clock <= t_s and topic == f"frigate/{camera}/detect/set":
                last = payload
        return last


def _silent(events: list[Any], start_s: float, end_s: float) -> list[Any]:
    """The recording with the wearable silent from ``start_s`` to ``end_s``."""
    return [e for e in events if not (e.kind == "rss" and start_s <= e.t < end_s)]


def _start(loop: _Loop) -> float:
    return float(min(e.t for e in loop.events if e.kind == "tick"))


@pytest.mark.parametrize("safe", ["on", "off"])
def test_a_silent_wearable_puts_the_cameras_in_their_safe_state_within_a_play(
        home: dict[str, Path], tmp_path: Path, safe: str) -> None:
    cameras = tuple(synth.CAMERAS)
    live = {} if safe == "on" else {"safe_state": {o: "off" for o in synth.CAMERAS.values()}}
    loop = _ClockedLoop(with_live(home, tmp_path, **live), tmp_path / "state",
                        (synth.DEVICE,))
    t0 = _start(loop)
    silence = t0 + 4 * synth.PLAY_S + 7.0  # inside a play
    loop.run(_silent(loop.events, silence, silence + SILENCE_S))
    loop.engine.close()
    command = "ON" if safe == "on" else "OFF"
    for camera in cameras:  # from one play after it starts to its end: the safe state
        for k in range(int(SILENCE_S)):
            t = silence + synth.PLAY_S + k
            if t < silence + SILENCE_S:
                assert loop.wanted_at(camera, t) == command, (camera, t)
    plays = _plays(tmp_path / "state")
    inside = (plays["start_s"] >= silence) & (plays["end_s"] <= silence + SILENCE_S)
    assert inside.sum() >= int(SILENCE_S // synth.PLAY_S) - 1
    assert (plays.loc[inside, "mode"] == "away").all()
    assert (plays.loc[inside, "n_packets"] == 0).all()
    # the wearable back: controller plays again, and nothing was learned while away
    after = plays["start_s"] >= silence + SILENCE_S + synth.PLAY_S
    assert plays.loc[after, "mode"].isin(["S1", "S2"]).all() and after.any()
    track = loop.engine.tracks[synth.DEVICE]
    assert track.localiser.plays_done == int((plays["mode"] != "away").sum())
    assert track.plays_logged == len(plays)
    # the away plays' energy: the cameras' confirmed states, booked to the device
    assert (plays.loc[inside, "energy_j"] > 0).all()
    assert (plays.loc[inside, "oracles_on"] == False).all()  # noqa: E712


def test_without_safe_when_away_the_cameras_follow_the_controller(
        home: dict[str, Path], tmp_path: Path) -> None:
    loop = _ClockedLoop(with_live(home, tmp_path, safe_when_away=False),
                        tmp_path / "state", (synth.DEVICE,))
    t0 = _start(loop)
    silence = t0 + 4 * synth.PLAY_S + 7.0
    loop.run(_silent(loop.events, silence, silence + SILENCE_S))
    loop.engine.close()
    assert not any("safe state" in line for line in loop.logged)
    plays = _plays(tmp_path / "state")
    assert (plays["mode"] == "away").any()  # still no controller play without readings


def test_a_restart_over_a_gap_logs_one_gap_and_toggles_no_switch(
        home: dict[str, Path], tmp_path: Path) -> None:
    state = tmp_path / "state"
    loop = _ClockedLoop(home, state, (synth.DEVICE,))
    t0 = _start(loop)
    stop = t0 + 5 * synth.PLAY_S + 11.0
    back = stop + 8 * synth.PLAY_S + 3.0  # the service is down for eight plays and more
    loop.run([e for e in loop.events if e.t < stop])
    loop.engine.close()
    before = _plays(state)
    loop.commands.clear()
    loop.engine = loop.make(state, (synth.DEVICE,))
    rest = [e for e in loop.events if e.t >= back]
    first_rss = min(e.t for e in rest if e.kind == "rss")
    loop.run(rest)
    loop.engine.close()
    plays = _plays(state)
    new = plays.iloc[len(before):]
    gaps = new[new["mode"] == "gap"]
    assert len(gaps) == 1
    gap = gaps.iloc[0]
    assert gap["start_s"] <= stop + synth.PLAY_S and gap["end_s"] >= back - synth.PLAY_S
    assert gap["n_packets"] == 0
    # no play inside the gap was processed; until the wearable's first reading after it
    # the cameras were only ever asked for their safe state (where the stop left them),
    # and then once for the controller's mode
    outside = (new["start_s"] >= gap["end_s"]) | (new["end_s"] <= gap["start_s"])
    assert outside.sum() == len(new) - 1
    early = [payload for clock, _, payload in loop.commands if clock < first_rss]
    assert set(early) <= {"ON"}
    at_return = [payload for clock, _, payload in loop.commands if clock == first_rss]
    assert len(at_return) <= len(synth.CAMERAS)


def test_read_setup_refuses_a_safe_when_away_that_is_not_a_boolean(
        home: dict[str, Path], tmp_path: Path) -> None:
    bad = with_live(home, tmp_path, safe_when_away="yes")
    with pytest.raises(GreenlocError, match=r"\[live\]: safe_when_away must be true or false"):
        read_setup(bad["deployment"], bad["model"])


# ------------------------------------------------------------------ through mosquitto


def _write_part(home: dict[str, Path], folder: Path, keep: Callable[[np.ndarray], np.ndarray],
                start_s: float | None = None, end_s: float | None = None) -> dict[str, Path]:
    """``home`` with its test recording cut to the packets and intervals ``keep`` passes
    (by time), spanning ``start_s`` to ``end_s`` where given, written to ``folder``."""
    tables = read_tables(home["recording"])
    rows = keep(tables.rss.t_s)
    rss = replace(tables.rss, t_s=tables.rss.t_s[rows], rss_dbm=tables.rss.rss_dbm[rows],
                  origin=None)

    def cut(iv: Intervals | None) -> Intervals | None:
        if iv is None:
            return None
        k = keep(iv.start_s) & keep(iv.end_s)
        return replace(iv, start_s=iv.start_s[k], end_s=iv.end_s[k], location=iv.location[k],
                       sensor=None if iv.sensor is None else iv.sensor[k], origin=None)

    part = replace(tables, rss=rss, oracles=cut(tables.oracles), labels=cut(tables.labels),
                   corrections=cut(tables.corrections))
    if start_s is not None or end_s is not None:
        part = replace(part, start_s=start_s, end_s=end_s)
    write_recording(part, folder)
    return {**home, "recording": folder}


@pytest.fixture
def reap() -> Iterator[list[subprocess.Popen[bytes]]]:
    """The processes a test starts, killed at its end if still running (a failed
    assertion must not leave a service reconnecting for ever)."""
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def _commands(order: list[tuple[str, bytes]], camera: str) -> list[bytes]:
    return [p for t, p in order if t == f"frigate/{camera}/detect/set"]


def test_a_silence_replayed_through_mosquitto_puts_the_cameras_in_their_safe_state(
        home: dict[str, Path], make_broker: Any, observe: Any, tmp_path: Path,
        reap: list[subprocess.Popen[bytes]]) -> None:
    silence = T0 + 4 * synth.PLAY_S + 7.0
    silent = _write_part(home, tmp_path / "silent",
                         lambda t: ~((t >= silence) & (t < silence + SILENCE_S)))
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(silent, broker, state, tmp_path, observer, log, "--clock", "payload")
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(silent, broker, tmp_path, "--speed", "200"), log=rlog)
    reap += [serve, rep]
    assert rep.wait(120) == 0, rlog.read_text()
    plays = plays_csv(state)
    wait_rows(plays, N_PLAYS, 30, log)
    assert stop(serve, log) == 0, log.read_text()
    observer.wait_offline()
    # at each play record from the one that holds silence + one play to the silence's
    # end, every camera's last command is its safe state (on)
    checked = 0
    for i, (topic, payload) in enumerate(observer.order):
        if not topic.endswith("/play"):
            continue
        record = json.loads(payload)
        if record["end_s"] > silence + synth.PLAY_S and \
                record["start_s"] < silence + SILENCE_S - synth.PLAY_S:
            checked += 1
            for camera in synth.CAMERAS:
                assert _commands(observer.order[:i], camera)[-1:] == [b"ON"], (camera, record)
    assert checked >= int(SILENCE_S // synth.PLAY_S) - 2
    rows = pd.read_csv(plays)
    inside = (rows["start_s"] >= silence) & (rows["end_s"] <= silence + SILENCE_S)
    assert inside.any() and (rows.loc[inside, "mode"] == "away").all()


def test_a_restart_over_a_gap_through_mosquitto_toggles_no_switch(
        home: dict[str, Path], make_broker: Any, observe: Any, tmp_path: Path,
        reap: list[subprocess.Popen[bytes]]) -> None:
    t0 = T0
    stop_s = t0 + 5 * synth.PLAY_S + 11.0
    back_s = t0 + 14 * synth.PLAY_S  # a replay starts on a play of the service's grid
    end_s = t0 + N_PLAYS * synth.PLAY_S
    first = _write_part(home, tmp_path / "first", lambda t: t < stop_s, t0, stop_s)
    second = _write_part(home, tmp_path / "second", lambda t: t >= back_s, back_s, end_s)
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(first, broker, state, tmp_path, observer, log, "--clock", "payload")
    rep = greenloc(*replay_args(first, broker, tmp_path, "--speed", "200"),
                   log=tmp_path / "replay1.log")
    reap += [serve, rep]
    assert rep.wait(120) == 0, (tmp_path / "replay1.log").read_text()
    time.sleep(1.0)
    assert stop(serve, log) == 0, log.read_text()  # its cameras to their safe state
    observer.wait_offline()
    rows_before = len(pd.read_csv(plays_csv(state)))
    mark = len(observer.order)
    serve = start_serve(second, broker, state, tmp_path, observer, log, "--clock", "payload")
    rep = greenloc(*replay_args(second, broker, tmp_path, "--speed", "200"),
                   log=tmp_path / "replay2.log")
    reap += [serve, rep]
    assert rep.wait(120) == 0, (tmp_path / "replay2.log").read_text()
    time.sleep(1.0)
    assert stop(serve, log) == 0, log.read_text()
    observer.wait_offline()
    after = observer.order[mark:]
    # until the wearable's first play after the gap is processed, the cameras were only
    # ever asked for their safe state, where the stop had left them
    first_record = next(i for i, (t, p) in enumerate(after)
                        if t.endswith("/play") and json.loads(p)["mode"] in ("S1", "S2"))
    for camera in synth.CAMERAS:
        assert set(_commands(after[:first_record], camera)) <= {b"ON"}
    new = pd.read_csv(plays_csv(state)).iloc[rows_before:]
    assert list(new["mode"]).count("gap") == 1
    gap = new[new["mode"] == "gap"].iloc[0]
    assert gap["end_s"] - gap["start_s"] >= 7 * synth.PLAY_S
