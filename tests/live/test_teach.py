"""The user's corrections (``<base>/<device>/teach``): read and refused by reason, learned
as hard labels in S1 and S2, journalled (a crash and a resume learn them once), counted;
the same as ``greenloc run`` with the same corrections in ``corrections.csv``; through
mosquitto with the Home Assistant select's topics."""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import paho.mqtt.client as paho
import pandas as pd
import pytest
from paho.mqtt.enums import CallbackAPIVersion

from greenloc.energy import deployment_energy_model
from greenloc.home.deployment import read_deployment
from greenloc.live.adapters import REASONS, Inbox
from greenloc.live.adapters.teach import correction
from greenloc.live.config import live_config
from greenloc.live.messages import Correction, Reject
from greenloc.live.publishers import ha_key
from greenloc.live.topics import DeviceFilter
from greenloc.observations import symmetric_weak_table
from greenloc.offline.run import run_command
from tests.live import synth
from tests.live.conftest import USERS, greenloc, password_file, stop
from tests.live.test_bootstrap import assert_same_as_run
from tests.live.test_broker import assert_same_as_batch
from tests.live.test_engine import _Loop, _plays

TEACH = f"greenloc/{synth.DEVICE}/teach"
T0 = 1000.0
"""The test recording's start (its first play's)."""


def _inbox(clock: str = "payload", **live: Any) -> Inbox:
    dep = synth.deployment()
    cfg = replace(live_config(dep), **live)
    return Inbox(cfg, dep, clock, DeviceFilter((synth.DEVICE,)))  # type: ignore[arg-type]


def _json(**doc: Any) -> bytes:
    return json.dumps(doc).encode()


@pytest.mark.parametrize(("payload", "reason"), [
    (b"attic", "teach_unknown_location"),
    (_json(location="attic", timestamp=10.0), "teach_unknown_location"),
    (_json(location="kitchen", start=5.0, end=12.0, timestamp=10.0), "teach_future"),
    (_json(location="kitchen", start=11.0, timestamp=10.0), "teach_future"),
    (_json(location="kitchen", start=8.0, end=8.0, timestamp=10.0), "teach_reversed"),
    (_json(location="kitchen", start=9.0, end=7.0, timestamp=10.0), "teach_reversed"),
    (_json(start=1.0, timestamp=10.0), "teach_bad_payload"),
    (_json(location="kitchen", start="then", timestamp=10.0), "teach_bad_payload"),
    (b"", "teach_bad_payload"),
    (b"kitchen", "missing_timestamp"),  # the payload clock needs a timestamp
    (_json(location="kitchen"), "missing_timestamp"),
])
def test_each_bad_correction_has_its_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(Reject) as exc:
        _inbox().parse(TEACH, payload, 0.0)
    assert exc.value.reason == reason and reason in REASONS
    assert exc.value.device == synth.DEVICE  # the device's counters get it


def test_corrections_parse_with_their_span() -> None:
    wall = _inbox("wall", teach_seconds=20.0)
    assert wall.parse(TEACH, b"kitchen", 100.0) == (
        "teach", Correction(100.0, synth.DEVICE, 0, 80.0, 100.0))  # a name: the last 20 s
    assert wall.parse(TEACH, b'"hall"', 101.0) == (
        "teach", Correction(101.0, synth.DEVICE, 2, 81.0, 101.0))
    payload = _inbox().parse(TEACH, json.dumps(correction("living", 40.0, 55.0, 60.0)).encode(),
                             0.0)
    assert payload == ("teach", Correction(60.0, synth.DEVICE, 1, 40.0, 55.0))
    assert _inbox().parse(TEACH, _json(location="bedroom", start=50.0, timestamp=60.0),
                          0.0) == ("teach", Correction(60.0, synth.DEVICE, 3, 50.0, 60.0))
    assert _inbox().parse("greenloc/other/teach", b"kitchen", 0.0) is None  # not ours


def test_a_flood_of_corrections_is_refused() -> None:
    inbox = _inbox("wall", teach_per_minute=3)
    for t in (0.0, 1.0, 2.0):
        assert inbox.parse(TEACH, b"kitchen", t) is not None
    with pytest.raises(Reject) as exc:
        inbox.parse(TEACH, b"kitchen", 30.0)
    assert exc.value.reason == "teach_flood"
    assert inbox.parse(TEACH, b"kitchen", 60.5) is not None  # the first left the minute


def test_teach_keys_are_range_checked() -> None:
    from greenloc.errors import GreenlocError

    dep = synth.deployment()
    for key, value in (("teach_seconds", 0), ("teach_seconds", "10"),
                       ("teach_per_minute", 2.5), ("teach_per_minute", -1)):
        with pytest.raises(GreenlocError, match=key):
            live_config(replace(dep, live={**dep.live, key: value}))


# ------------------------------------------------------------------ the engine


def _cut(loop: _Loop, t: float) -> int:
    """Index of the first event at or after ``t``."""
    return next(i for i, e in enumerate(loop.events) if e.t >= t)


def _teach(loop: _Loop, doc: dict[str, Any]) -> None:
    loop.engine.handle(TEACH, json.dumps(doc).encode(), False, 0.0)


def _play_in(batch: list[dict[str, Any]], mode: str) -> int:
    """A play in ``mode`` (not the first) whose next play is S1 (so that e(t) follows)."""
    return next(k for k in range(2, len(batch) - 1)
                if batch[k]["mode"] == mode and batch[k + 1]["mode"] == "S1")


def _run_with(home: dict[str, Path], state: Path, k: int, docs: list[dict[str, Any]],
              crash: bool = False) -> _Loop:
    """The replay into an engine, ``docs`` sent 20 s into play ``k`` (then, with
    ``crash``, the engine killed 3 events later and resumed)."""
    loop = _Loop(home, state, (synth.DEVICE,))
    cut = _cut(loop, T0 + 30.0 * k + 20.0)
    loop.run(loop.events[:cut])
    for doc in docs:
        _teach(loop, doc)
    if crash:
        loop.run(loop.events[cut:cut + 3])
        loop.engine.writer.flush()
        loop.engine.state.release()
        loop.engine = loop.make(state, (synth.DEVICE,))
        cut += 3
    loop.run(loop.events[cut:])
    loop.engine.close()
    return loop


def test_a_correction_in_s1_is_a_hard_label_and_survives_a_crash(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    k = _play_in(batch, "S1")
    start = T0 + 30.0 * k
    doc = correction("bedroom", start + 5.0, start + 19.5, start + 19.5)
    loop = _run_with(home, tmp_path / "a", k, [doc])
    plays = _plays(tmp_path / "a")
    assert_same_as_batch(plays.iloc[:k], batch[:k])  # nothing changes before it
    # windows 5 to 19 of play k: 15 windows, every one now labelled
    assert plays.loc[k, "n_oracle_labels"] >= 15
    assert plays.loc[k, "n_oracle_labels"] >= batch[k]["n_oracle_labels"]
    assert plays.loc[k, "error_t"] != batch[k]["error_t"]  # e(t) measured on the label
    summary = loop.engine.stats.summary(synth.DEVICE)
    assert summary["accepted"]["teach"] == 1 and summary["taught_windows"] == 15
    record = next(json.loads(p) for t, p in loop.published
                  if t.endswith("/play") and json.loads(p)["play"] == k)
    assert record["n_taught"] == 15
    windows = pd.read_csv(tmp_path / "a" / "devices" / plays_dir() / "locations.csv")
    fused = windows[(windows["play"] == k) & windows["window"].between(5, 19)]
    assert (fused["location"] == "bedroom").all()  # the fused estimate takes the label
    # a crash after the correction: the journal gives it back, learned once
    _run_with(home, tmp_path / "b", k, [doc], crash=True)
    pd.testing.assert_frame_equal(_plays(tmp_path / "b"), plays)


def plays_dir() -> str:
    from greenloc.live.checkpoint import safe_name

    return safe_name(synth.DEVICE)


def test_a_correction_in_s2_is_learned_at_no_oracle_cost(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    k = _play_in(batch, "S2")
    start = T0 + 30.0 * k
    loop = _run_with(home, tmp_path / "s", k,
                     [correction("kitchen", start + 5.0, start + 19.5, start + 19.5)])
    plays = _plays(tmp_path / "s")
    assert_same_as_batch(plays.iloc[:k + 1], batch[:k + 1])  # play k itself is an S2 play
    assert plays.loc[k, "oracle_seconds"] == 0.0
    assert plays.loc[k, "energy_j"] == plays.loc[k, "energy_rss_only_j"]
    assert loop.engine.stats.summary(synth.DEVICE)["taught_windows"] == 15
    # the model learned from it: the next play's posteriors are not those without it
    _run_with(home, tmp_path / "n", k, [])
    after = [pd.read_csv(tmp_path / name / "devices" / plays_dir() / "locations.csv")
             for name in ("s", "n")]
    taught, untaught = (w.loc[w["play"] == k + 1, "probability"].to_numpy() for w in after)
    assert np.abs(taught - untaught).max() > 1e-6
    before = [w.loc[w["play"] <= k, "probability"].to_numpy() for w in after]
    np.testing.assert_array_equal(before[0], before[1])


def test_bad_corrections_are_refused_counted_and_nothing_is_learned(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    k = _play_in(batch, "S1")
    start = T0 + 30.0 * k
    now = start + 19.5
    docs = [correction("attic", start + 5.0, now, now),                  # unknown location
            correction("kitchen", start + 5.0, now + 30.0, now),         # in the future
            correction("kitchen", start + 15.0, start + 5.0, now),       # reversed
            correction("kitchen", start - 60.0, start - 40.0, now)]      # learned already
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    cut = _cut(loop, now + 0.5)
    loop.run(loop.events[:cut])
    for doc in docs:
        _teach(loop, doc)
    loop.engine.handle("greenloc/irk:ffff/teach", b"kitchen", False, 0.0)  # not ours
    loop.run(loop.events[cut:])
    loop.engine.close()
    assert_same_as_batch(_plays(tmp_path / "state"), batch)  # nothing learned
    dropped = loop.engine.stats.summary(synth.DEVICE)["dropped"]
    assert dropped == {"teach_unknown_location": 1, "teach_future": 1, "teach_reversed": 1,
                       "teach_applied": 1}
    assert "teach" not in loop.engine.stats.summary()["accepted"]


def test_a_correction_of_a_device_not_yet_heard_is_refused(home: dict[str, Path],
                                                           tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", ("*",))
    loop.engine.handle(TEACH, _json(location="kitchen", timestamp=T0), False, 0.0)
    loop.engine.close()
    assert loop.engine.stats.summary(synth.DEVICE)["dropped"] == {"teach_unknown_device": 1}


def test_corrections_give_the_runs_results_in_s1_and_s2(tmp_path: Path) -> None:
    """``greenloc run`` over the recording with the corrections in its corrections.csv
    and the service fed by the replay with the same corrections on the teach topic
    (each sent 20 s into its play, at the payload's time) give the same plays and
    windows: one rule, in the one step, whatever the mode of the corrected play."""
    live = {k: v for k, v in synth.deployment().live.items() if k != "pir_hit_prob"}
    table = symmetric_weak_table(len(synth.LOCATIONS), synth.PIR_HIT)
    home = synth.write_home(tmp_path / "home", live=live, weak_table=table)
    spans = {k: (T0 + 30.0 * k + 5.0, T0 + 30.0 * k + 19.5,
                 synth.LOCATIONS[k % len(synth.LOCATIONS)]) for k in range(2, 14)}
    taught = tmp_path / "taught"
    shutil.copytree(home["recording"], taught)
    (taught / "corrections.csv").write_text("start,end,location\n" + "".join(
        f"{a},{b},{where}\n" for a, b, where in spans.values()))
    run = run_command(home["deployment"], [taught], tmp_path / "run", model_dir=home["model"],
                      progress=False)
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    done = 0
    for k, (a, b, where) in spans.items():
        cut = _cut(loop, T0 + 30.0 * k + 20.0)
        loop.run(loop.events[done:cut])
        _teach(loop, correction(where, a, b, b))
        done = cut
    loop.run(loop.events[done:])
    loop.engine.close()
    energy = deployment_energy_model(synth.deployment().oracles, len(synth.APS))
    assert_same_as_run(tmp_path / "state", run, found_on_j=energy.oracle_switch_on_j)
    # the corrected plays hold S1 and S2 plays, every corrected window learned
    modes = set(run.plays.loc[run.plays["play"].isin(list(spans)), "mode"])
    assert modes == {"S1", "S2"}
    assert run.summary["corrected_windows"] == run.summary["corrected_windows_learned"] \
        == 15 * len(spans) == loop.engine.stats.summary(synth.DEVICE)["taught_windows"]
    records = [json.loads(p) for t, p in loop.published if t.endswith("/play")]
    assert [r["play"] for r in records if r["n_taught"]] == list(spans)
    assert all(r["n_taught"] == 15 for r in records if r["n_taught"])


# ------------------------------------------------------------------ mosquitto


def test_corrections_through_mosquitto(make_broker: Any, observe: Any,
                                       tmp_path: Path) -> None:
    """serve on the wall clock, RSS from a sensor client, corrections as Home Assistant's
    select sends them (a location name) and as JSON: learned, refused and flooded, all
    on the device's stats."""
    dep = synth.deployment(play_s=5.0)
    live = {**dep.live, "stats_seconds": 0.5, "teach_per_minute": 3}
    home = synth.write_home(tmp_path / "home", plays=2, play_s=5.0, live=live)
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    proc = greenloc("serve", "--deployment", str(home["deployment"]), "--model",
                    str(home["model"]), "--broker", broker.url, "--state", str(state),
                    "--username", "greenloc", "--password-file",
                    str(password_file(tmp_path, "greenloc")), "--device", synth.DEVICE,
                    log=log)
    sensors = paho.Client(CallbackAPIVersion.VERSION2, client_id="sensors")
    sensors.username_pw_set("sensors", USERS["sensors"])
    sensors.connect("127.0.0.1", broker.port)
    sensors.loop_start()
    admin = paho.Client(CallbackAPIVersion.VERSION2, client_id="homeassistant")
    admin.username_pw_set("admin", USERS["admin"])
    admin.connect("127.0.0.1", broker.port)
    admin.loop_start()
    try:
        observer.wait(lambda: b"online" in observer.messages.get("greenloc/status", []), 30,
                      "the service to be online")
        assert read_deployment(home["deployment"]).live["teach_per_minute"] == 3

        def readings(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                for node, rss in zip(synth.NODES, (-50, -60, -70, -75), strict=True):
                    sensors.publish(f"espresense/devices/{synth.DEVICE}/{node}",
                                    json.dumps({"rssi": rss}), qos=1)
                time.sleep(0.2)

        readings(1.5)
        select = f"homeassistant/select/greenloc_testhome/{ha_key(synth.DEVICE)}_teach/config"
        observer.wait(lambda: select in observer.messages, 10, "the select's discovery")
        config = json.loads(observer.messages[select][-1])
        assert config["command_topic"] == TEACH and config["options"] == list(synth.LOCATIONS)
        admin.publish(TEACH, "kitchen", qos=1)                        # the select's command
        admin.publish(TEACH, "attic", qos=1)                          # unknown
        now = time.time()
        admin.publish(TEACH, json.dumps(correction("hall", now - 1.0, now + 60.0)), qos=1)
        admin.publish(TEACH, json.dumps(correction("hall", now - 1.0, now - 2.0)), qos=1)
        for _ in range(3):                                            # 2 taken, then a flood
            admin.publish(TEACH, "living", qos=1)
        readings(6.0)  # the play ends: the corrections are learned
        stats_topic = f"greenloc/{synth.DEVICE}/stats"

        def stats() -> dict[str, Any]:
            return json.loads(observer.messages[stats_topic][-1])

        observer.wait(lambda: stats_topic in observer.messages
                      and stats().get("taught_windows", 0) > 0, 20, "the learned windows")
        doc = stats()
        assert doc["accepted"]["teach"] == 3
        assert doc["dropped"] == {"teach_unknown_location": 1, "teach_future": 1,
                                  "teach_reversed": 1, "teach_flood": 1}
    finally:
        for client in (sensors, admin):
            client.loop_stop()
            client.disconnect()
        assert stop(proc, log) == 0, log.read_text()
    observer.wait_offline()
    records = [json.loads(p) for p in observer.messages[f"greenloc/{synth.DEVICE}/play"]
               if p]
    assert sum(r["n_taught"] for r in records) == doc["taught_windows"] > 0
    plays = pd.read_csv(state / "devices" / plays_dir() / "plays.csv")
    assert len(plays) == len(records)
