"""``greenloc serve`` without a model: the bootstrap keeps the oracles on until every
oracle-covered location has its evidence, fits the first model from it, and hands over
to the controller; its results after the bootstrap are ``greenloc run --bootstrap``'s
with the same rule, through the engine and through mosquitto; a crash mid-bootstrap
resumes it."""

from __future__ import annotations

import json
import shutil
import threading
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import greenloc.live.bootstrap as bootstrap_module
from greenloc.cli import main
from greenloc.datasets.sphere import convert_sphere
from greenloc.energy import deployment_energy_model
from greenloc.errors import GreenlocError
from greenloc.home.deployment import read_deployment
from greenloc.home.folder import read_recording
from greenloc.live.adapters.teach import correction
from greenloc.live.bootstrap import BOOTSTRAP_FILE, MODEL_DIR, BootstrapTracking
from greenloc.live.checkpoint import safe_name
from greenloc.live.service import ServeOptions, model_of, read_setup
from greenloc.live.windowing import assemble_play
from greenloc.localiser import MODEL_INFO_FILE, FitSettings
from greenloc.localiser.bootstrap import (
    HARD_COVERED,
    NOT_COVERED,
    BootstrapRule,
    covered_locations,
    evidence_windows,
)
from greenloc.observations import NO_LABEL
from greenloc.offline.run import RunResult, run_command
from tests.live import synth
from tests.live.conftest import Broker, Observer, greenloc, password_file, replay_args, stop
from tests.live.test_broker import wait_rows
from tests.live.test_engine import _Loop, _plays, _windows

RULE = BootstrapRule(min_windows=10)
FOUND_ON_J = deployment_energy_model(synth.deployment().oracles, len(synth.APS)
                                     ).oracle_switch_on_j
"""The switch-on ``run`` books at its first play: the service finds the cameras on (it
books the switches' confirmed states), so its bootstrap costs that much less."""
"""Ends after 9 of the test recording's 20 plays (every location 10 windows)."""


@pytest.fixture(scope="module")
def plain_home(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The synthetic home without [live] pir_hit_prob: the weak sensors' table is the
    fitted one, in serve as in run (and the counters every 0.2 s)."""
    live = {k: v for k, v in synth.deployment().live.items() if k != "pir_hit_prob"}
    live["stats_seconds"] = 0.2
    return synth.write_home(tmp_path_factory.mktemp("plain"), live=live)


@pytest.fixture(scope="module")
def booted_run(plain_home: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
               ) -> RunResult:
    """``greenloc run --bootstrap 10`` over the test recording."""
    return run_command(plain_home["deployment"], [plain_home["recording"]],
                       tmp_path_factory.mktemp("run") / "out", bootstrap=RULE, progress=False)


def test_the_rule_and_the_evidence() -> None:
    for bad in ({"min_windows": 0}, {"min_windows": 2.5}, {"min_windows": True},
                {"max_seconds": 0.0}, {"max_seconds": float("inf")},
                {"max_seconds": 1e12}):
        with pytest.raises(GreenlocError, match="bootstrap"):
            BootstrapRule(**bad)  # type: ignore[arg-type]
    covered = np.array([HARD_COVERED, HARD_COVERED, NOT_COVERED])
    rule = BootstrapRule(min_windows=3, max_seconds=100.0)
    assert not rule.done(np.array([3, 2, 0]), covered, 99.0)
    assert rule.done(np.array([3, 3, 0]), covered, 10.0)  # the uncovered one does not count
    assert rule.done(np.array([0, 0, 0]), covered, 100.0)  # the time limit
    rss = np.array([[-50.0], [np.nan], [-60.0], [-70.0], [-55.0]])
    hard = np.array([0, 0, NO_LABEL, 1, NO_LABEL])
    weak = np.array([NO_LABEL, 1, 1, 2, NO_LABEL])
    # window 1 has no RSS; window 3's camera wins over its weak sensor
    np.testing.assert_array_equal(evidence_windows(rss, hard, weak, 3, FitSettings()),
                                  [1, 2, 0])
    np.testing.assert_array_equal(
        evidence_windows(rss, hard, weak, 3, FitSettings(weak_model="none")), [1, 1, 0])
    dep = synth.deployment()
    assert covered_locations(dep.oracle_info, dep.locations, FitSettings()).all()
    np.testing.assert_array_equal(covered_locations(
        dep.oracle_info, dep.locations, FitSettings(weak_model="none")),
        [HARD_COVERED, HARD_COVERED, NOT_COVERED, NOT_COVERED])


class _BootLoop(_Loop):
    """The test engine loop (tests.live.test_engine) over a service without a model."""

    def __init__(self, home: dict[str, Path], state: Path) -> None:
        super().__init__(home, state, (synth.DEVICE,),
                         setup=read_setup(home["deployment"], None, RULE))


def assert_same_as_run(state: Path, run: RunResult, *, found_on_j: float = 0.0) -> None:
    """The service's plays and windows after the bootstrap are the run's; ``found_on_j``:
    the oracles' switch-on the run books at its first play and the service does not (it
    finds the cameras on at its start; after a bootstrap both find them on)."""
    live, batch = _plays(state), run.plays
    assert list(live["play"]) == list(batch["play"])
    for column in ("mode", "action", "n_oracle_labels"):
        assert list(live[column]) == list(batch[column]), column
    for column in ("error_t", "reward", "oracle_seconds"):
        np.testing.assert_array_equal(live[column].to_numpy(), batch[column].to_numpy(),
                                      err_msg=column)
    batch_j = batch["energy_j"].to_numpy().copy()
    batch_j[0] -= found_on_j
    np.testing.assert_allclose(live["energy_j"].to_numpy(), batch_j, rtol=1e-12, atol=0)
    for column in ("energy_always_on_j", "energy_rss_only_j"):  # the baselines: the same
        np.testing.assert_allclose(live[column].to_numpy(), batch[column].to_numpy(),
                                   rtol=1e-12, atol=0, err_msg=column)
    windows = _windows(state)
    assert list(windows["location"]) == list(run.windows["location"])
    np.testing.assert_allclose(windows["probability"], run.windows["probability"],
                               rtol=0, atol=1e-12)


def _bootstrap_doc(state: Path) -> dict[str, Any]:
    with np.load(state / BOOTSTRAP_FILE) as data:
        return dict(json.loads(str(data["meta"])))


def test_the_engine_bootstraps_then_gives_the_runs_results(
        plain_home: dict[str, Path], booted_run: RunResult, tmp_path: Path) -> None:
    state = tmp_path / "state"
    loop = _BootLoop(plain_home, state)
    loop.run(loop.events)
    loop.engine.close()
    booted = booted_run.summary["bootstrap"]
    assert booted["plays"] == 9 and len(booted_run.plays) == 11
    assert_same_as_run(state, booted_run)
    boot = loop.engine.bootstrap
    assert boot is not None and boot.done
    with open(boot.model_dir / MODEL_INFO_FILE, "rb") as f:  # fitted at the home's timing
        fitted = tomllib.load(f)["model"]
    assert (fitted["window_seconds"], fitted["play_seconds"]) == (synth.WINDOW_S, synth.PLAY_S)
    progress = boot.progress()
    assert progress["plays"] == booted["plays"]
    assert progress["oracle_seconds"] == booted["oracle_seconds"] == 9 * synth.PLAY_S
    assert progress["energy_j"] == pytest.approx(booted["energy_j"] - FOUND_ON_J, rel=1e-12)
    assert progress["windows"] == booted["windows"]
    assert min(progress["windows"].values()) >= RULE.min_windows
    assert progress["needs"] == {"kitchen": 10, "living": 10, "hall": 3, "bedroom": 3}
    # an estimate every window, during the bootstrap the oracles' or the prior's (marked
    # so); a record of each of its plays (the replay waits on them)
    estimates = [json.loads(p) for t, p in loop.published if t.endswith("/location")]
    assert {e["play"] for e in estimates} == set(range(20))
    during = [e for e in estimates if e["play"] < 9]
    assert len(during) == 9 * int(synth.PLAY_S / synth.WINDOW_S)
    assert {e["source"] for e in during} == {"oracle", "prior"}
    assert all(e["probability"] == 1.0 for e in during if e["source"] == "oracle")
    assert not any("source" in e for e in estimates if e["play"] >= 10)  # 9: hand-over
    records = [json.loads(p) for t, p in loop.published if t.endswith("/play")]
    assert [r["play"] for r in records if r.get("bootstrap")] == list(range(9))
    assert (state / MODEL_DIR / "localiser.npz").is_file()
    info = tomllib.loads((state / MODEL_DIR / "model.toml").read_text())["model"]
    assert info["fit"] == {"smoothing": 1.0, "hear_prior": 10.0, "std_prior": 1000.0}
    assert {e["location"] for e in info["evidence"]} == set(synth.LOCATIONS)
    assert _bootstrap_doc(state)["done"] is True
    # a restart after the bootstrap serves from the state folder's model
    assert model_of(ServeOptions(deployment=plain_home["deployment"], broker="mqtt://x",
                                 state=state)) == \
        state / MODEL_DIR
    with pytest.raises(GreenlocError, match="bootstrap is over"):
        _BootLoop(plain_home, state)
    # the bootstrap's options are for a service without a model
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(plain_home["deployment"]), "--model",
        str(plain_home["model"]), "--state", str(tmp_path / "other"), "--broker",
        "mqtt://127.0.0.1:1", "--insecure", "--bootstrap-windows", "5"])
    assert result.exit_code == 2 and "without --model" in result.output


def test_a_crash_mid_bootstrap_resumes_it(plain_home: dict[str, Path],
                                          booted_run: RunResult, tmp_path: Path) -> None:
    state = tmp_path / "state"
    loop = _BootLoop(plain_home, state)
    cut = next(i for i, e in enumerate(loop.events) if e.t >= 1000.0 + 30.0 * 5 + 12.0)
    loop.run(loop.events[:cut])  # inside the bootstrap's sixth play
    loop.engine.writer.flush()  # the process dies: the journal and checkpoints as they are
    loop.engine.state.release()
    assert _bootstrap_doc(state)["plays"] == 5 and not _bootstrap_doc(state)["done"]
    # a model folder the bootstrap wrote just before a crash, its checkpoint not yet
    # done: the bootstrap resumes (and fits it again)
    shutil.copytree(plain_home["model"], state / MODEL_DIR)
    assert model_of(ServeOptions(deployment=plain_home["deployment"], broker="mqtt://x",
                                 state=state)) is None
    loop.engine = loop.make(state, (synth.DEVICE,))
    assert loop.engine.bootstrap is not None and loop.engine.bootstrap.evidence.plays == 5
    assert list(loop.engine.tracks) == [synth.DEVICE]
    loop.run(loop.events[cut:])
    loop.engine.close()
    assert_same_as_run(state, booted_run)


def test_a_crash_while_the_first_model_is_fitted(plain_home: dict[str, Path],
                                                booted_run: RunResult, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Killed after the rule ended the bootstrap (play 8), before the hand-over: the
    restart fits again from the checkpoint and the model still takes play 9."""
    fit = bootstrap_module.fit_sequences
    release = threading.Event()

    def held_fit(*args: Any, **kwargs: Any) -> Any:
        release.wait(30)
        return fit(*args, **kwargs)

    monkeypatch.setattr(bootstrap_module, "fit_sequences", held_fit)
    state = tmp_path / "state"
    loop = _BootLoop(plain_home, state)
    cut = next(i for i, e in enumerate(loop.events) if e.t >= 1000.0 + 30.0 * 9 + 12.0)
    loop.run(loop.events[:cut])
    assert loop.engine.bootstrap is not None and loop.engine.bootstrap.fitting is not None
    loop.engine.writer.flush()  # the process dies mid-fit
    loop.engine.state.release()
    assert _bootstrap_doc(state)["plays"] == 9 and not _bootstrap_doc(state)["done"]
    monkeypatch.setattr(bootstrap_module, "fit_sequences", fit)
    release.set()
    loop.engine = loop.make(state, (synth.DEVICE,))
    boot = loop.engine.bootstrap
    assert boot is not None and boot.fit_play == 8  # fitted again (and maybe handed over
    # already, as the journal's windows of play 9 were replayed)
    loop.run(loop.events[cut:])
    loop.engine.close()
    assert boot.done
    assert_same_as_run(state, booted_run)


def test_a_correction_during_the_bootstrap_is_evidence(plain_home: dict[str, Path],
                                                       tmp_path: Path) -> None:
    loop = _BootLoop(plain_home, tmp_path / "state")
    start = 1000.0 + 30.0 * 2
    cut = next(i for i, e in enumerate(loop.events) if e.t >= start + 20.0)
    loop.run(loop.events[:cut])
    loop.engine.handle(f"greenloc/{synth.DEVICE}/teach", json.dumps(
        correction("kitchen", start + 5.0, start + 19.5, start + 19.5)).encode(), False, 0.0)
    loop.run(loop.events[cut:cut + 200])
    loop.engine.close()
    record = next(json.loads(p) for t, p in loop.published
                  if t.endswith("/play") and json.loads(p)["play"] == 2)
    assert record["bootstrap"] and record["n_taught"] == 15
    assert record["evidence"]["kitchen"] >= 15  # windows 5 to 19, all of them kitchen's
    assert loop.engine.stats.summary(synth.DEVICE)["accepted"]["teach"] == 1


def test_run_bootstrap_from_the_command_line(plain_home: dict[str, Path],
                                             booted_run: RunResult, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(main, [
        "run", "--deployment", str(plain_home["deployment"]), "--stream",
        str(plain_home["recording"]), "--out", str(out), "--bootstrap", "10",
        "--no-progress"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bootstrap"] == booted_run.summary["bootstrap"]
    plays = pd.read_csv(out / "plays.csv")
    assert list(plays["action"]) == list(booted_run.plays["action"])
    np.testing.assert_array_equal(plays["reward"], booted_run.plays["reward"])
    for args, words in ((["--bootstrap", "0"], "min_windows"),
                        (["--bootstrap", "10", "--model", str(plain_home["model"])], "one of"),
                        (["--bootstrap-seconds", "60", "--model", str(plain_home["model"])],
                         "goes with --bootstrap")):
        result = CliRunner().invoke(main, [
            "run", "--deployment", str(plain_home["deployment"]), "--stream",
            str(plain_home["recording"]), "--out", str(tmp_path / "x"), *args])
        assert result.exit_code == 2 and words in result.output, result.output
    result = CliRunner().invoke(main, [
        "run", "--deployment", str(plain_home["deployment"]), "--stream",
        str(plain_home["recording"]), "--out", str(tmp_path / "y"), "--bootstrap", "100000",
        "--bootstrap-seconds", "100000"])
    assert result.exit_code == 2 and "did not end" in result.output


def test_serve_without_a_model_bootstraps_through_mosquitto(
        plain_home: dict[str, Path], booted_run: RunResult, make_broker: Any, observe: Any,
        tmp_path: Path) -> None:
    broker: Broker = make_broker()
    observer: Observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    proc = greenloc("serve", "--deployment", str(plain_home["deployment"]), "--broker",
                    broker.url, "--state", str(state), "--username", "greenloc",
                    "--password-file", str(password_file(tmp_path, "greenloc")), "--device",
                    synth.DEVICE, "--clock", "payload", "--bootstrap-windows", "10", log=log)
    observer.wait(lambda: b"online" in observer.messages.get("greenloc/status", [])
                  or proc.poll() is not None, 30, "the service to be online")
    assert proc.poll() is None, log.read_text()
    rlog = tmp_path / "replay.log"
    rep = greenloc(*replay_args(plain_home, broker, tmp_path, "--speed", "100"), log=rlog)
    assert rep.wait(90) == 0, rlog.read_text()
    plays = state / "devices" / safe_name(synth.DEVICE) / "plays.csv"
    wait_rows(plays, 11, 30, log)
    stats_topic = f"greenloc/{synth.DEVICE}/stats"
    observer.wait(lambda: any(json.loads(p).get("bootstrap", {}).get("done")
                              for p in observer.messages.get(stats_topic, [])), 30,
                  "the bootstrap's progress, done")
    assert stop(proc, log) == 0, log.read_text()
    observer.wait_offline()
    assert_same_as_run(state, booted_run)
    text = log.read_text()
    assert "no model: bootstrapping" in text and "bootstrap done after play 8" in text
    progress = [json.loads(p)["bootstrap"] for p in observer.messages[stats_topic]]
    assert progress[-1]["plays"] == 9 and progress[-1]["oracle_seconds"] == 270.0
    assert progress[-1]["energy_j"] == pytest.approx(
        booted_run.summary["bootstrap"]["energy_j"] - FOUND_ON_J)
    assert any(not p["done"] and p["missing"] for p in progress)  # progress shown on the way
    estimates = [json.loads(p) for p in observer.messages[f"greenloc/{synth.DEVICE}/location"]]
    assert estimates and min(e["play"] for e in estimates) == 0  # from minute one
    assert {e.get("source") for e in estimates if e["play"] < 9} == {"oracle", "prior"}


def test_a_windows_oracle_states_are_the_plays(plain_home: dict[str, Path],
                                               tmp_path: Path) -> None:
    """The bootstrap's estimate reads each window's oracles as the play's assembly does."""
    loop = _BootLoop(plain_home, tmp_path / "state")
    done, seen = 0, []
    for play in range(1, 9):
        cut = next(i for i, e in enumerate(loop.events) if e.t >= 1000.0 + 30.0 * play + 29.5)
        loop.run(loop.events[done:cut])
        done = cut
        tracking = loop.engine.tracking
        assert isinstance(tracking, BootstrapTracking) and tracking.grid is not None
        track = loop.engine.tracks[synth.DEVICE]
        whole = assemble_play(tracking.deployment, tracking.grid, play, track.sums,
                              tracking.oracles, None)
        first = play * tracking.play_windows
        windows = [tracking.window_data(first + k) for k in range(tracking.next_window - first)]
        assert len(windows) >= 28
        np.testing.assert_array_equal([w.oracle_states[0] for w in windows],
                                      whole.oracle_states[:len(windows)])
        np.testing.assert_array_equal([w.weak_states[0] for w in windows],
                                      whole.weak_states[:len(windows)])
        seen += [whole.oracle_states[:len(windows)], whole.weak_states[:len(windows)]]
    loop.engine.close()
    assert (np.concatenate(seen[::2]) != NO_LABEL).any()
    assert (np.concatenate(seen[1::2]) != NO_LABEL).any()


def test_the_first_fit_runs_off_the_message_loop(
        plain_home: dict[str, Path], booted_run: RunResult, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A fit that takes 2 s (numba compiling, say) blocks no message: the devices go to
    the model mid-play once it is done, with the run's plays all the same."""
    fit = bootstrap_module.fit_sequences

    def slow_fit(*args: Any, **kwargs: Any) -> Any:
        time.sleep(2.0)
        return fit(*args, **kwargs)

    monkeypatch.setattr(bootstrap_module, "fit_sequences", slow_fit)
    state = tmp_path / "state"
    loop = _BootLoop(plain_home, state)
    handle, spent = loop.engine.handle, []

    def timed(*args: Any) -> None:
        start = time.perf_counter()
        handle(*args)
        spent.append(time.perf_counter() - start)

    loop.engine.handle = timed  # type: ignore[method-assign]
    cut = next(i for i, e in enumerate(loop.events) if e.t >= 1000.0 + 30.0 * 9 + 10.0)
    loop.run(loop.events[:cut])  # the rule ended the bootstrap at play 8: fitting
    boot = loop.engine.bootstrap
    assert boot is not None and boot.fitting is not None and not boot.done
    deadline = time.monotonic() + 60
    while not boot.fitting.done() and time.monotonic() < deadline:
        time.sleep(0.05)
    loop.run(loop.events[cut:])
    loop.engine.close()
    assert boot.done and max(spent) < 1.0, max(spent)
    assert_same_as_run(state, booted_run)
    play9 = [json.loads(p) for t, p in loop.published
             if t.endswith("/location") and json.loads(p)["play"] == 9]
    assert play9[0]["source"] in ("oracle", "prior") and "source" not in play9[-1]
    assert any("bootstrap done after play 8" in line for line in loop.logged)


def test_serve_without_a_model_locates_a_sphere_recording_from_minute_one(
        sphere_dir: Path, make_broker: Any, observe: Any, tmp_path: Path) -> None:
    """One SPHERE recording at speed 200 into serve without a model (the bootstrap does
    not end within it): a location for at least 90 % of its windows, each marked with
    its source, the oracles' where a camera sees the person."""
    convert_sphere(sphere_dir, tmp_path / "sphere", sequences=["00001"])
    home = {"deployment": tmp_path / "sphere" / "deployment.toml",
            "recording": tmp_path / "sphere" / "00001"}
    dep = read_deployment(home["deployment"])
    rec = read_recording(home["recording"], dep)
    broker: Broker = make_broker()
    observer: Observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    device = "sphere-wearer"
    proc = greenloc("serve", "--deployment", str(home["deployment"]), "--broker",
                    broker.url, "--state", str(state), "--username", "admin",
                    "--password-file", str(password_file(tmp_path, "admin")), "--device",
                    device, "--clock", "payload", log=log)
    observer.wait(lambda: b"online" in observer.messages.get("greenloc/status", [])
                  or proc.poll() is not None, 60, "the service to be online")
    assert proc.poll() is None, log.read_text()
    rlog = tmp_path / "replay.log"
    topic, last_play = f"greenloc/{device}/location", rec.n_windows // 60 - 1
    try:
        rep = greenloc("replay", "--recording", str(home["recording"]), "--deployment",
                       str(home["deployment"]), "--broker", broker.url, "--device", device,
                       "--username", "admin", "--password-file",
                       str(password_file(tmp_path, "admin")), "--speed", "200", log=rlog)
        assert rep.wait(600) == 0, rlog.read_text()
        observer.wait(lambda: any(json.loads(p)["play"] == last_play for p in
                                  observer.messages.get(f"greenloc/{device}/play", [])),
                      60, "the record of the recording's last whole play")
    finally:
        assert stop(proc, log) == 0, log.read_text()
    observer.wait_offline()
    estimates = [json.loads(p) for p in observer.messages[topic] if p]
    windows = {(e["play"], e["window"]) for e in estimates}
    print(f"located {len(windows)} of {rec.n_windows} windows")
    assert len(windows) >= 0.9 * rec.n_windows, (len(windows), rec.n_windows)
    assert {e["source"] for e in estimates} == {"oracle", "prior"}
    hard = rec.hard_states()
    first = round((estimates[0]["time"] - rec.window_start_s[0]) / dep.timing.window_seconds) \
        - (estimates[0]["play"] * 60 + estimates[0]["window"])
    for e in estimates:
        k = first + e["play"] * 60 + e["window"]
        if 0 <= k < rec.n_windows and hard[k] != NO_LABEL:
            assert e["source"] == "oracle" and e["location"] == dep.locations[hard[k]]


def test_a_restart_over_a_gap_during_the_bootstrap_is_one_gap(
        plain_home: dict[str, Path], tmp_path: Path) -> None:
    """Plays missed while the bootstrap ran (the service was down) are one gap record (it
    raised AttributeError: a bootstrapping device has no action), nothing of them goes into
    the evidence, and the bootstrap goes on."""
    state = tmp_path / "state"
    loop = _BootLoop(plain_home, state)
    t0 = min(e.t for e in loop.events if e.kind == "tick")
    stop = t0 + 1 * synth.PLAY_S + 11.0  # inside the second play (the rule needs more)
    back = stop + 6 * synth.PLAY_S + 3.0
    loop.run([e for e in loop.events if e.t < stop])
    loop.engine.close()
    plays_before = _bootstrap_doc(state)["plays"]
    loop.engine = loop.make(state, (synth.DEVICE,))
    loop.published.clear()
    loop.run([e for e in loop.events if back <= e.t < back + 2 * synth.PLAY_S])
    assert loop.engine.bootstrap is not None
    evidence_plays = loop.engine.bootstrap.evidence.plays
    loop.engine.close()
    records = [json.loads(payload) for topic, payload in loop.published
               if topic.endswith(f"{synth.DEVICE}/play")]
    gaps = [r for r in records if r["mode"] == "gap"]
    assert len(gaps) == 1
    assert gaps[0]["start_s"] <= stop + synth.PLAY_S and gaps[0]["end_s"] >= back - synth.PLAY_S
    assert gaps[0]["n_packets"] == 0
    # the evidence grew by the play open at the stop and those after the gap (two at
    # most), none of the six the gap spans
    assert plays_before < evidence_plays <= plays_before + 3
    assert _bootstrap_doc(state)["plays"] == evidence_plays
