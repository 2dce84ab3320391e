"""Start-up of serve and replay: every wait has a deadline, every refusal is one line with
exit code 2 and nothing written; the state folder's lock; the operations' warnings; a
broker that comes back is reconnected within 2 s."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import paho.mqtt.client as paho
import pytest
from click.testing import CliRunner
from paho.mqtt.enums import CallbackAPIVersion

from greenloc.cli import main
from greenloc.live.adapters import Inbox
from greenloc.live.checkpoint import StateDir
from greenloc.live.service import read_setup
from greenloc.live.topics import DeviceFilter
from tests.live import synth
from tests.live.conftest import (
    USERS,
    _tls_files,
    free_port,
    greenloc,
    password_file,
    serve_args,
    stop,
    with_live,
)
from tests.live.logcapture import live_log
from tests.live.test_broker import start_serve

BAD_URLS = ["mqtt://[::1", "mqtt://[zz]:1883", "mqtt://host:99999", "mqtt://host:0",
            "mqtt://:1883", "mqtt://host:abc", "mqtt://ho st:1883", "mqtt://h\x01:1",
            "mqtt://[::1]x:1883", "http://host:1883", "mqtt:host", "mqtt://host:1883/x",
            "mqtt://", ""]


def _one_line(result: Any, *words: str) -> str:
    """The single output line of a refused command (exit 2), holding ``words``."""
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1, result.output
    assert lines[0].startswith("greenloc: error: "), lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    assert result.exception is None or isinstance(result.exception, SystemExit)
    return lines[0]


def _serve(home: dict[str, Path], broker_url: str, state: Path, folder: Path,
           *extra: str) -> Any:
    return CliRunner().invoke(main, [
        "serve", "--deployment", str(home["deployment"]), "--model", str(home["model"]),
        "--broker", broker_url, "--state", str(state), "--device", synth.DEVICE,
        "--username", "greenloc", "--password-file", str(password_file(folder, "greenloc")),
        *extra])


def _replay(home: dict[str, Path], broker_url: str, folder: Path, *extra: str) -> Any:
    return CliRunner().invoke(main, [
        "replay", "--recording", str(home["recording"]), "--deployment",
        str(home["deployment"]), "--broker", broker_url, "--device", synth.DEVICE,
        "--username", "sensors", "--password-file", str(password_file(folder, "sensors")),
        *extra])


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize("url", BAD_URLS)
def test_a_malformed_broker_url_is_one_line(url: str, home: dict[str, Path],
                                            tmp_path: Path) -> None:
    _one_line(_serve(home, url, tmp_path / "state", tmp_path), "--broker")
    assert not (tmp_path / "state").exists()
    _one_line(_replay(home, url, tmp_path, "--no-sync"), "--broker")


def test_serve_to_an_unreachable_broker_writes_nothing(home: dict[str, Path],
                                                       tmp_path: Path) -> None:
    began = time.monotonic()
    line = _one_line(_serve(home, f"mqtt://127.0.0.1:{free_port()}", tmp_path / "state",
                            tmp_path), "cannot reach the broker", "refused")
    assert time.monotonic() - began < 10
    assert " greenloc serve: " not in line  # no timestamped log line
    assert not (tmp_path / "state").exists()


@pytest.mark.parametrize("sync", [True, False])
def test_replay_to_an_unreachable_broker_is_one_line(sync: bool, home: dict[str, Path],
                                                     tmp_path: Path) -> None:
    began = time.monotonic()
    extra = () if sync else ("--no-sync",)
    _one_line(_replay(home, f"mqtt://127.0.0.1:{free_port()}", tmp_path, *extra),
              "cannot reach the broker")
    assert time.monotonic() - began < 10


def test_replay_to_a_silent_listener_has_a_deadline(home: dict[str, Path],
                                                    tmp_path: Path) -> None:
    """A port that takes the connection and never answers (not a broker)."""
    import socket

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(4)
        port = server.getsockname()[1]
        began = time.monotonic()
        _one_line(_replay(home, f"mqtt://127.0.0.1:{port}", tmp_path, "--no-sync"),
                  "no answer from the broker")
        assert time.monotonic() - began < 20


def test_replay_without_a_service_says_what_to_check(home: dict[str, Path], make_broker: Any,
                                                     tmp_path: Path) -> None:
    broker = make_broker()
    _one_line(_replay(home, broker.url, tmp_path, "--sync-timeout", "0.5"),
              "no greenloc service online", "nothing came on greenloc/status",
              "lets this user read")


def test_serve_with_a_wrong_password_writes_nothing(home: dict[str, Path], make_broker: Any,
                                                    tmp_path: Path) -> None:
    broker = make_broker()
    wrong = tmp_path / "wrong.pw"
    wrong.write_text("not-the-password\n")
    wrong.chmod(0o600)
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(home["deployment"]), "--model", str(home["model"]),
        "--broker", broker.url, "--state", str(tmp_path / "state"), "--device", synth.DEVICE,
        "--username", "greenloc", "--password-file", str(wrong)])
    _one_line(result, "refused the connection", "Not authorized")
    assert not (tmp_path / "state").exists()


def test_serve_tls_refusals_write_nothing(home: dict[str, Path], make_broker: Any,
                                          tmp_path: Path) -> None:
    broker = make_broker(tls=True)
    state = tmp_path / "state"
    _one_line(_serve(home, broker.url, state, tmp_path, "--ca-file",
                     str(tmp_path / "missing.crt")), "--ca-file", "not found")
    garbage = tmp_path / "garbage.crt"
    garbage.write_text("not a certificate\n")
    _one_line(_serve(home, broker.url, state, tmp_path, "--ca-file", str(garbage)),
              "--ca-file")
    other = tmp_path / "other-ca"
    other.mkdir()
    _tls_files(other)  # a CA that did not sign the broker's certificate
    _one_line(_serve(home, broker.url, state, tmp_path, "--ca-file", str(other / "ca.crt")),
              "not trusted", "--ca-file")
    _one_line(_serve(home, broker.url, state, tmp_path), "not trusted")  # the system's CAs
    assert not state.exists()


def test_a_second_service_on_a_state_folder_refuses_to_start(
        home: dict[str, Path], make_broker: Any, observe: Any, tmp_path: Path) -> None:
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(home, broker, state, tmp_path, observer, log, "--clock", "payload")
    try:
        before = _listing(state)
        line = _one_line(_serve(home, broker.url, state, tmp_path, "--clock", "payload"),
                         "in use by another greenloc serve", f"pid {serve.pid}")
        assert str(state) in line
        assert _listing(state) == before
        with pytest.raises(Exception, match="in use"):
            StateDir(state)
        assert serve.poll() is None
    finally:
        assert stop(serve, log) == 0, log.read_text()
    StateDir(state).release()  # free again once the service stopped
    assert "lost the broker" not in log.read_text()


def test_operations_warnings(home: dict[str, Path], make_broker: Any, observe: Any,
                             tmp_path: Path) -> None:
    """A password file others may read, and a subscribed topic that stays silent."""
    quiet = with_live(home, tmp_path, stats_seconds=0.2, silence_warning_seconds=1.0)
    broker = make_broker()
    observer = observe(broker)
    log = tmp_path / "serve.log"
    args = serve_args(quiet, broker, tmp_path / "state", tmp_path)
    shared = tmp_path / "shared.pw"
    shared.write_text(USERS["greenloc"] + "\n")
    shared.chmod(0o644)
    args[args.index("--password-file") + 1] = str(shared)
    proc = greenloc(*args, log=log)
    try:
        observer.wait(lambda: b"online" in observer.messages.get("greenloc/status", []), 30,
                      "the service to be online")
        sender = paho.Client(CallbackAPIVersion.VERSION2, client_id="rss-only")
        sender.username_pw_set("sensors", USERS["sensors"])
        sender.connect("127.0.0.1", broker.port)
        sender.loop_start()
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            sender.publish(f"espresense/devices/{synth.DEVICE}/kitchen-node",
                           json.dumps({"rssi": -60.0}), qos=1)
            time.sleep(0.1)
        sender.loop_stop()
        sender.disconnect()
    finally:
        assert stop(proc, log) == 0, log.read_text()
    text = log.read_text()
    assert "may be read by its group and every user" in text and "chmod 600" in text
    assert "warning: no camera message" in text and "frigate/events" in text


def test_a_silence_is_warned_of_once(home: dict[str, Path], tmp_path: Path) -> None:
    setup = read_setup(home["deployment"], home["model"])
    inbox = Inbox(setup.config, setup.deployment, "wall", DeviceFilter((synth.DEVICE,)))
    lines = live_log()
    engine = setup.engine(tmp_path / "state", inbox, lambda *_a, **_k: None)
    limit = setup.config.readings.silence_warning_seconds
    t0 = engine._started_s
    rss = f"espresense/devices/{synth.DEVICE}/kitchen-node"
    engine.handle(rss, b'{"rssi": -60}', False, t0 + limit - 1)
    engine.check_silence(t0 + limit + 1)
    warned = [line for line in lines if line.startswith("warning:")]
    assert [w.split()[2] for w in warned] == ["camera", "pir"]
    engine.check_silence(t0 + limit + 2)
    assert [line for line in lines if line.startswith("warning:")] == warned  # once
    engine.handle("frigate/events", b"{not json", False, t0 + limit + 3)  # a bad one counts
    engine.check_silence(t0 + limit + 4)
    engine.check_silence(t0 + 2 * limit + 4)
    again = [line for line in lines if line.startswith("warning:")][len(warned):]
    assert [w.split()[2] for w in again] == ["rss", "camera"]
    engine.close()


def test_reconnects_within_2_s_of_the_brokers_return(home: dict[str, Path], make_broker: Any,
                                                     observe: Any, tmp_path: Path) -> None:
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = start_serve(home, broker, state, tmp_path, observer, log)
    try:
        broker.stop()
        time.sleep(6.0)  # long enough for any backoff to reach its longest
        broker.start()
        back = time.monotonic()
        online = threading.Event()
        watcher = paho.Client(CallbackAPIVersion.VERSION2, client_id="watcher")
        watcher.username_pw_set("admin", USERS["admin"])
        watcher.on_message = lambda _c, _u, m: m.payload == b"online" and online.set()
        watcher.connect("127.0.0.1", broker.port)
        # Retained and sent on every connection, by a broker that kept nothing: seen as
        # soon as the watcher subscribes if the service came back first, when it comes
        # back otherwise (its switch commands, not retained, could pass before that).
        watcher.subscribe("greenloc/status", 1)
        watcher.loop_start()
        try:
            assert online.wait(10), log.read_text()
            assert time.monotonic() - back < 2.0, log.read_text()
        finally:
            watcher.loop_stop()
            watcher.disconnect()
    finally:
        assert stop(serve, log) == 0, log.read_text()
    text = log.read_text()
    assert "lost the broker" in text and "(again, after" in text
    assert text.count("switches to their safe state") == 2  # asked again on reconnecting
    assert text.count("cannot reach the broker") <= 1  # one line, not one per try


def test_the_replay_acl_needs_no_more_than_documented(home: dict[str, Path],
                                                      tmp_path: Path) -> None:
    """The ACL in docs/live.md is the one the tests' broker runs."""
    from tests.live.conftest import ACL

    doc = (Path(__file__).parents[2] / "docs" / "live.md").read_text()
    for user in ("greenloc", "sensors"):
        block = ACL.split(f"user {user}\n")[1].split("\n\n")[0]
        for line in block.splitlines():
            assert line in doc, f"docs/live.md lacks the {user} ACL line {line!r}"



def test_serve_without_credentials_writes_nothing(home: dict[str, Path],
                                                  tmp_path: Path) -> None:
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(home["deployment"]), "--model", str(home["model"]),
        "--broker", f"mqtt://127.0.0.1:{free_port()}", "--state", str(tmp_path / "state"),
        "--device", synth.DEVICE])
    _one_line(result, "without credentials")
    assert not (tmp_path / "state").exists()


def _nowhere() -> str:
    """A broker URL with no broker behind it: a refusal that comes says so unless it
    came before connecting."""
    return f"mqtt://127.0.0.1:{free_port()}"


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}


def _bootstrap_file(state: Path, meta: object) -> Path:
    import numpy as np

    state.mkdir(parents=True, exist_ok=True)
    path = state / "bootstrap.npz"
    np.savez(path, meta=np.array(json.dumps(meta)), counts=np.zeros(4, dtype=np.int64))
    (state / "lock").write_text("4242\n")  # a service that stopped
    return path


def test_serve_refuses_a_state_folder_in_its_inputs_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    model = tmp_path / "model"
    shutil.copytree(home["model"], model)
    dep = tmp_path / "ex" / "deployment.toml"
    dep.parent.mkdir()
    shutil.copy(home["deployment"], dep)
    before = _snapshot(tmp_path)
    for state, words in ((model, ("is the model folder (--model)",)),
                         (model / "inner", ("inside the model folder (--model)",)),
                         (dep.parent, ("is the deployment's folder",))):
        result = CliRunner().invoke(main, [
            "serve", "--deployment", str(dep), "--model", str(model), "--broker", _nowhere(),
            "--state", str(state), "--device", synth.DEVICE, "--insecure"])
        assert str(state) in _one_line(result, *words)
        assert _snapshot(tmp_path) == before
    file = tmp_path / "a-file"
    file.write_text("x")
    _one_line(_serve(home, _nowhere(), file, tmp_path), "exists and is not a folder")


def test_serve_refuses_a_bootstrap_state_folder_before_connecting_or_locking(
        home: dict[str, Path], tmp_path: Path) -> None:
    state = tmp_path / "state"
    meta = {"format": "greenloc-bootstrap", "version": 1, "done": False, "plays": 2,
            "seconds": 60.0, "energy_j": 12.5, "next_play": {synth.DEVICE: 2},
            "devices": [synth.DEVICE], "min_windows": 120, "max_seconds": 86400.0}
    path = _bootstrap_file(state, meta)
    before = _snapshot(state)
    _one_line(_serve(home, _nowhere(), state, tmp_path), "a bootstrap is in progress there",
              "without --model")
    assert _snapshot(state) == before  # the lock keeps the old pid
    # its bootstrap over, its model folder gone: no --model refused too
    _bootstrap_file(state, {**meta, "done": True})
    before = _snapshot(state)
    bare = [a for a in _serve_args(home, state, tmp_path) if a != "--model" and a !=
            str(home["model"])]
    line = _one_line(CliRunner().invoke(main, bare), "its bootstrap is over",
                     "model folder", "is missing")
    assert str(path) in line and _snapshot(state) == before
    # a meta that is not an object (a JSON list), or lacks done: one line naming the file
    for damaged in ([1, 2], {"format": "greenloc-bootstrap"}, {"done": "no"},
                    {**meta, "format": "other"}, {**meta, "plays": True},
                    {k: v for k, v in meta.items() if k != "devices"},
                    {**meta, "next_play": {synth.DEVICE: "2"}}, {**meta, "devices": [3]},
                    {**meta, "seconds": "60"}, {**meta, "seconds": float("nan")},
                    {**meta, "energy_j": float("inf")}):
        _bootstrap_file(state, damaged)
        before = _snapshot(state)
        line = _one_line(CliRunner().invoke(main, bare), "not a bootstrap checkpoint",
                         "damaged")
        assert str(path) in line and _snapshot(state) == before


def _serve_args(home: dict[str, Path], state: Path, folder: Path) -> list[str]:
    return ["serve", "--deployment", str(home["deployment"]), "--model", str(home["model"]),
            "--broker", _nowhere(), "--state", str(state), "--device", synth.DEVICE,
            "--username", "greenloc", "--password-file", str(password_file(folder, "greenloc"))]


def test_serve_refuses_another_deployments_state_folder_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    state = tmp_path / "state"
    state.mkdir()
    (state / "service.json").write_text(json.dumps({
        "format": "greenloc-serve", "version": 1, "client_id": "greenloc-x",
        "deployment": "another", "window_seconds": 1.0, "play_windows": 30,
        "n_locations": 4, "ap_names": ["ap1", "ap2", "ap3", "ap4"], "origin_s": None}))
    before = _snapshot(state)
    _one_line(_serve(home, _nowhere(), state, tmp_path), "belongs to another deployment",
              "deployment differ")
    assert _snapshot(state) == before


@pytest.mark.parametrize(("option", "value"), [
    ("--sync-timeout", "nan"), ("--sync-timeout", "-1"), ("--sync-timeout", "0"),
    ("--sync-timeout", "inf"), ("--sync-timeout", "1e9"), ("--speed", "nan"),
    ("--speed", "0"), ("--speed", "-5"), ("--speed", "inf"), ("--speed", "1e-9")])
def test_replay_refuses_unbounded_waits_before_connecting(option: str, value: str,
                                                          home: dict[str, Path],
                                                          tmp_path: Path) -> None:
    began = time.monotonic()
    line = _one_line(_replay(home, _nowhere(), tmp_path, option, value), option, "must be in")
    assert f"got {float(value)}" in line and "broker" not in line
    assert time.monotonic() - began < 10


def test_serve_refuses_a_model_fitted_at_another_window_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    from dataclasses import replace

    from greenloc.home.deployment import Timing, read_deployment, write_deployment
    from greenloc.localiser import ModelFolder, load_model_folder, save_model_folder
    from greenloc.localiser.folder import timing_info

    dep = read_deployment(home["deployment"])
    folder = load_model_folder(home["model"], locations=dep.locations, ap_names=dep.ap_names)
    info = {**folder.info, "model": {**folder.info["model"], **timing_info(
        dep.timing.window_seconds, dep.timing.play_seconds)}}
    model = save_model_folder(tmp_path / "model", ModelFolder(folder.localiser,
                                                              folder.weak_table, info))
    half = write_deployment(replace(dep, timing=Timing(window_seconds=0.5,
                                                        play_seconds=dep.timing.play_seconds)),
                            tmp_path / "ex" / "deployment.toml")
    before = _snapshot(tmp_path)
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(half), "--model", str(model), "--broker", _nowhere(),
        "--state", str(tmp_path / "state"), "--device", synth.DEVICE, "--insecure"])
    line = _one_line(result, "window_seconds", "the model was fitted at")
    assert str(model / "model.toml") in line
    assert _snapshot(tmp_path) == before and not (tmp_path / "state").exists()


def test_serve_refuses_a_state_folder_that_is_another_input_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    recording = tmp_path / "rec"
    shutil.copytree(home["recording"], recording)
    model = tmp_path / "model"
    shutil.copytree(home["model"], model)
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(home["deployment"], other / "deployment.toml")
    password_file(tmp_path, "greenloc")
    before = _snapshot(tmp_path)
    for state, words in ((recording, ("it holds rss.csv: a recording",)),
                         (recording / "state", (f"{recording.resolve()}, which holds it, holds "
                                                "rss.csv",)),
                         (model / "x", ("holds model.toml: a model folder",)),
                         (other, ("holds deployment.toml: a deployment's folder",))):
        line = _one_line(_serve(home, _nowhere(), state, tmp_path), *words,
                         "never writes into its inputs")
        assert line.startswith(f"greenloc: error: {state}: ")
        assert _snapshot(tmp_path) == before
    # a deployment's folder may hold the state folder, and without --model a state folder
    # may hold the model its bootstrap fitted
    StateDir.check_place(other / "state", None, other / "deployment.toml")
    (tmp_path / "state" / "model").mkdir(parents=True)
    shutil.copy(model / "model.toml", tmp_path / "state" / "model" / "model.toml")
    StateDir.check_place(tmp_path / "state", None, home["deployment"])


@pytest.mark.parametrize(("option", "value"), [
    ("--bootstrap-windows", "0"), ("--bootstrap-windows", "100000000000"),
    ("--bootstrap-seconds", "nan"), ("--bootstrap-seconds", "-1"),
    ("--bootstrap-seconds", "inf"), ("--bootstrap-seconds", "1e300")])
def test_serve_refuses_unbounded_bootstrap_options_before_connecting(
        option: str, value: str, home: dict[str, Path], tmp_path: Path) -> None:
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(home["deployment"]), "--broker", _nowhere(),
        "--state", str(tmp_path / "state"), "--device", synth.DEVICE, "--insecure",
        option, value])
    assert _one_line(result, "must be").startswith(f"greenloc: error: {option}: ")
    assert not (tmp_path / "state").exists()


def test_serve_refuses_more_devices_than_it_tracks_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    many = ",".join(f"irk:{i:08x}" for i in range(256))  # and _serve's own --device
    line = _one_line(_serve(home, _nowhere(), tmp_path / "state", tmp_path, "--device", many),
                     "257 devices named", "max_devices (256)")
    assert "broker" not in line and not (tmp_path / "state").exists()


def test_serve_refuses_a_checkpoint_that_does_not_resume_before_connecting(
        home: dict[str, Path], tmp_path: Path) -> None:
    from greenloc.home.deployment import read_deployment
    from greenloc.live.checkpoint import _service_of
    from greenloc.localiser import LocaliserState, load_model_folder, save_state

    dep = read_deployment(home["deployment"])
    state = tmp_path / "state"
    (state / "devices" / "a").mkdir(parents=True)
    (state / "service.json").write_text(json.dumps({
        "format": "greenloc-serve", "version": 1, "client_id": "greenloc-x",
        **_service_of(dep), "origin_s": 0.0}))
    junk = state / "devices" / "a" / "localiser.npz"
    junk.write_bytes(b"not an npz")
    before = _snapshot(state)
    line = _one_line(_serve(home, _nowhere(), state, tmp_path), "not a readable localiser "
                     "state file")
    assert str(junk) in line and _snapshot(state) == before
    # a localiser state that greenloc serve did not write (no controller's progress)
    folder = load_model_folder(home["model"], locations=dep.locations, ap_names=dep.ap_names)
    save_state(junk, LocaliserState(folder.localiser))
    before = _snapshot(state)
    line = _one_line(_serve(home, _nowhere(), state, tmp_path), "lacks the controller's")
    assert line.startswith(f"greenloc: error: {junk}: ") and _snapshot(state) == before
