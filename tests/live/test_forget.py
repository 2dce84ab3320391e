"""``greenloc serve --forget``: the retained topics of devices a state folder no longer
serves removed from a real mosquitto, the others left alone."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import paho.mqtt.client as paho
from paho.mqtt.enums import CallbackAPIVersion

from greenloc.live.checkpoint import DEVICES_DIR, safe_name
from greenloc.live.config import live_config
from greenloc.live.estimate import WindowEstimate
from greenloc.live.forget import device_of
from greenloc.live.publishers import Discovery, Estimates
from tests.live import synth
from tests.live.conftest import USERS, Broker, password_file

OLD, KEPT, OTHER = "old:1", "kept:2", "phone-3"
LEGACY = "homeassistant/sensor/greenloc_old_1-5e1c2a0b/config"
"""Where a version before this one put a device's sensor (one level, no home)."""
FOREIGN = "homeassistant/binary_sensor/front_door/config"


class _Admin:
    """An admin client that publishes retained messages and waits for them."""

    def __init__(self, broker: Broker) -> None:
        self.client = paho.Client(CallbackAPIVersion.VERSION2, client_id="forget-admin")
        self.client.username_pw_set("admin", USERS["admin"])
        self.client.connect("127.0.0.1", broker.port)
        self.client.loop_start()
        self.infos: list[Any] = []

    def __call__(self, topic: str, payload: str, *, retain: bool = False,
                 qos: int = 0) -> None:
        self.infos.append(self.client.publish(topic, payload, qos=1, retain=True))

    def close(self) -> None:
        for info in self.infos:
            info.wait_for_publish(5)
        self.client.loop_stop()
        self.client.disconnect()


def retained(broker: Broker, settle_s: float = 1.0) -> dict[str, bytes]:
    """Every retained message on the broker now (a fresh admin client)."""
    found: dict[str, bytes] = {}
    last = [time.monotonic()]
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id=f"look-{time.monotonic_ns()}")
    client.username_pw_set("admin", USERS["admin"])

    def take(_c: object, _u: object, m: paho.MQTTMessage) -> None:
        last[0] = time.monotonic()
        if m.retain:
            found[m.topic] = bytes(m.payload)

    client.on_message = take
    client.on_connect = lambda c, *_: c.subscribe("#", 1)
    client.connect("127.0.0.1", broker.port)
    client.loop_start()
    time.sleep(0.2)
    while time.monotonic() - last[0] < settle_s:
        time.sleep(0.05)
    client.loop_stop()
    client.disconnect()
    return found


def _fill(broker: Broker) -> dict[str, str]:
    """Three devices' retained topics as a service publishes them, a config of an earlier
    version, another integration's config and the service's status; topic -> device."""
    dep = synth.deployment()
    cfg = live_config(dep)
    admin = _Admin(broker)
    discovery, estimates = Discovery(cfg, dep, admin), Estimates(cfg, dep, admin)
    owner: dict[str, str] = {}
    for device in (OLD, KEPT, OTHER):
        discovery.announce(device)
        estimates.window(device, WindowEstimate(0, 3, 33.0, 1, 0.9), oracles_on=True)
        for leaf, payload in (("presence", "home"), ("stats", "{}"), ("play", "{}")):
            admin(cfg.topic(device, leaf), payload)
        owner |= {t: device for _, t, _ in discovery.documents(device)[:5]}
        owner |= {cfg.topic(device, leaf): device
                  for leaf in ("location", "presence", "stats", "play")}
    admin(LEGACY, json.dumps({"state_topic": f"greenloc/{OLD}/location",
                              "device": {"identifiers": ["greenloc_old_1-5e1c2a0b"],
                                         "manufacturer": "greenloc"}}))
    owner[LEGACY] = OLD
    admin(FOREIGN, json.dumps({"state_topic": "zigbee2mqtt/front_door",
                               "device": {"manufacturer": "IKEA"}}))
    admin("greenloc/status", "offline")
    admin.close()
    return owner


def _forget(home: dict[str, Path], broker: Broker, state: Path, folder: Path, user: str,
            *patterns: str) -> subprocess.CompletedProcess[str]:
    args = ["serve", "--deployment", str(home["deployment"]), "--broker", broker.url,
            "--state", str(state), "--username", user, "--password-file",
            str(password_file(folder, user))]
    for p in patterns:
        args += ["--forget", p]
    return subprocess.run([sys.executable, "-m", "greenloc", *args], capture_output=True,
                          text=True, timeout=120, env=dict(os.environ))


def test_forget_removes_what_the_state_folder_no_longer_serves(
        home: dict[str, Path], make_broker: Any, tmp_path: Path) -> None:
    broker = make_broker()
    owner = _fill(broker)
    state = tmp_path / "state"
    (state / DEVICES_DIR / safe_name(KEPT)).mkdir(parents=True)
    before = retained(broker)
    assert set(owner) | {FOREIGN, "greenloc/status"} <= set(before)
    # the service's own user may not read its topics (the ACL): nothing found, said so
    denied = _forget(home, broker, state, tmp_path, "greenloc", "*")
    assert denied.returncode == 0, denied.stderr
    assert "may not read them" in denied.stdout and "0 device(s) removed" in denied.stdout
    assert retained(broker) == before
    done = _forget(home, broker, state, tmp_path, "admin", "old:*", "kept:*")
    assert done.returncode == 0, done.stderr
    assert f"forgot {OLD!r}: 10 retained topic(s) removed" in done.stdout
    assert f"kept {KEPT!r}" in done.stdout
    after = retained(broker)
    gone = {t for t, d in owner.items() if d == OLD}
    assert not gone & set(after)  # its entities (the earlier version's too) and messages
    assert {t for t, d in owner.items() if d != OLD} <= set(after)  # served, or no match
    assert after[FOREIGN] == before[FOREIGN] and after["greenloc/status"] == b"offline"


def test_forget_refuses_a_state_folder_in_use(home: dict[str, Path], make_broker: Any,
                                              tmp_path: Path) -> None:
    broker = make_broker()
    state = tmp_path / "state"
    state.mkdir()
    fd = os.open(state / "lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, str(os.getpid()).encode())
        done = _forget(home, broker, state, tmp_path, "admin", "*")
    finally:
        os.close(fd)
    assert done.returncode == 2 and "in use by another greenloc serve" in done.stderr
    missing = _forget(home, broker, tmp_path / "nowhere", tmp_path, "admin", "*")
    assert missing.returncode == 2 and "no such folder" in missing.stderr


def test_device_of_reads_greenlocs_topics_only() -> None:
    cfg = live_config(synth.deployment())
    assert device_of(cfg, "greenloc/irk:1/presence", b"home") == "irk:1"
    assert device_of(cfg, "greenloc/status", b"online") is None
    assert device_of(cfg, "greenloc/irk:1/teach", b"hall") is None  # not retained by us
    config = {"state_topic": "greenloc/irk:1/location", "origin": {"name": "greenloc"}}
    assert device_of(cfg, "homeassistant/sensor/x/config", json.dumps(config).encode()) == \
        "irk:1"
    foreign = {"state_topic": "greenloc/irk:1/location", "device": {"manufacturer": "x"}}
    assert device_of(cfg, "homeassistant/sensor/x/config", json.dumps(foreign).encode()) is None
    assert device_of(cfg, "homeassistant/sensor/x/config", b"not json") is None
