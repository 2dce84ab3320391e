"""Real parts for the live tests: mosquitto on a free loopback port, with a password
file and ACLs (and TLS with a CA made for the test), the greenloc commands as
subprocesses, and an observing client."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import paho.mqtt.client as paho
import pytest
from paho.mqtt.enums import CallbackAPIVersion

from greenloc.home.deployment import read_deployment, write_deployment
from tests.live import synth

USERS = {"greenloc": "serve-secret", "sensors": "sensor-secret", "admin": "admin-secret"}
ACL = """\
user greenloc
topic read espresense/devices/#
topic read frigate/events
topic read home/pir/#
topic read zigbee2mqtt/front_door
topic read greenloc/clock
topic read greenloc/+/teach
topic write greenloc/status
topic write greenloc/+/location
topic write greenloc/+/play
topic write greenloc/+/stats
topic write greenloc/+/presence
topic write homeassistant/sensor/#
topic write homeassistant/device_tracker/#
topic write homeassistant/select/#
topic write frigate/+/detect/set
topic read frigate/+/detect/state
topic write frigate/+/enabled/set
topic read frigate/+/enabled/state
topic write cmnd/+/POWER
topic read stat/+/POWER
topic write zigbee2mqtt/+/set
topic read zigbee2mqtt/+

user sensors
topic write espresense/devices/#
topic write frigate/events
topic write home/pir/#
topic write zigbee2mqtt/+
topic write greenloc/clock
topic read frigate/+/detect/set
topic write frigate/+/detect/state
topic read frigate/+/enabled/set
topic write frigate/+/enabled/state
topic read cmnd/+/POWER
topic write stat/+/POWER
topic read zigbee2mqtt/+/set
topic read greenloc/+/play
topic read greenloc/status

user admin
topic readwrite #
"""


def _binary(name: str) -> str:
    found = shutil.which(name) or shutil.which(name, path="/usr/sbin:/usr/local/sbin")
    if found is None:
        pytest.fail(f"{name} is not installed: the live tests need a real broker "
                    "(Debian: apt-get install -y mosquitto)")
    return found


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now (bound to port 0, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Broker:
    """A mosquitto process of the test."""

    folder: Path
    port: int
    tls: bool
    proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.proc = subprocess.Popen([_binary("mosquitto"), "-c", str(self.folder / "m.conf")],
                                     stdout=subprocess.DEVNULL,
                                     stderr=open(self.folder / "mosquitto.log", "ab"))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("mosquitto exited: "
                                   + (self.folder / "mosquitto.log").read_text())
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.05)
        raise RuntimeError("mosquitto did not listen within 10 s")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)
        self.proc = None


def _tls_files(folder: Path) -> None:
    """A CA and a server certificate for 127.0.0.1, made with the openssl command."""
    openssl = _binary("openssl")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def run(*args: str) -> None:
        subprocess.run([openssl, *args], cwd=folder, check=True, capture_output=True)

    run("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.crt", "-days", "2",
        "-subj", "/CN=greenloc test CA")
    run("req", *ec, "-keyout", "server.key", "-out", "server.csr", "-subj", "/CN=127.0.0.1")
    (folder / "san.ext").write_text("subjectAltName=IP:127.0.0.1\n")
    run("x509", "-req", "-in", "server.csr", "-CA", "ca.crt", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "server.crt", "-days", "2", "-extfile", "san.ext")


@pytest.fixture
def make_broker(tmp_path: Path) -> Iterator[Callable[..., Broker]]:
    """Start mosquitto with users, ACLs (``acl``), optionally TLS or persistence, and
    ``queue`` queued messages at most per client (0: no bound)."""
    brokers: list[Broker] = []

    def make(tls: bool = False, persistence: bool = False, acl: str = ACL,
             queue: int = 0) -> Broker:
        folder = tmp_path / f"broker{len(brokers)}"
        folder.mkdir()
        passwd = folder / "passwd"
        tool = _binary("mosquitto_passwd")
        for i, (user, password) in enumerate(USERS.items()):
            subprocess.run([tool, *(["-c"] if i == 0 else []), "-b", str(passwd), user,
                            password], check=True, capture_output=True)
        (folder / "acl").write_text(acl)
        port = free_port()
        lines = [f"listener {port} 127.0.0.1", "allow_anonymous false",
                 f"password_file {passwd}", f"acl_file {folder / 'acl'}",
                 f"max_queued_messages {queue}", "user root",
                 f"persistence {'true' if persistence else 'false'}",
                 f"persistence_location {folder}/", "log_type error", "log_type warning",
                 "log_type notice"]
        if tls:
            _tls_files(folder)
            lines += [f"cafile {folder / 'ca.crt'}", f"certfile {folder / 'server.crt'}",
                      f"keyfile {folder / 'server.key'}"]
        (folder / "m.conf").write_text("\n".join(lines) + "\n")
        broker = Broker(folder, port, tls)
        broker.start()
        brokers.append(broker)
        return broker

    yield make
    for b in brokers:
        b.stop()


def password_file(folder: Path, user: str) -> Path:
    """A file holding ``user``'s password."""
    path = folder / f"{user}.pw"
    path.write_text(USERS[user] + "\n")
    path.chmod(0o600)
    return path


@dataclass
class Observer:
    """An admin client recording every message it sees."""

    client: paho.Client
    messages: dict[str, list[bytes]] = field(default_factory=lambda: defaultdict(list))
    retained: dict[str, bool] = field(default_factory=dict)
    arrived: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    """Topic -> the monotonic time each of its messages arrived."""
    order: list[tuple[str, bytes]] = field(default_factory=list)
    """Every message as it arrived."""
    lock: threading.Condition = field(default_factory=threading.Condition)

    def wait(self, what: Callable[[], bool], timeout: float, why: str) -> None:
        deadline = time.monotonic() + timeout
        with self.lock:
            while not what():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"timed out waiting for {why}")
                self.lock.wait(min(left, 0.2))

    def wait_offline(self, timeout: float = 10.0) -> None:
        """Until the service's ``offline`` is seen: what it sent before on stop (the
        switches' safe states, the last estimates) has been seen too."""
        self.wait(lambda: self.messages.get("greenloc/status", [])[-1:] == [b"offline"],
                  timeout, "the service's offline status")


@pytest.fixture
def observe() -> Iterator[Callable[[Broker], Observer]]:
    """An observing client on a broker (subscribed to everything)."""
    made: list[Observer] = []

    def make(broker: Broker) -> Observer:
        client = paho.Client(CallbackAPIVersion.VERSION2, client_id=f"observer{len(made)}")
        client.username_pw_set("admin", USERS["admin"])
        if broker.tls:
            client.tls_set(ca_certs=str(broker.folder / "ca.crt"))
        obs = Observer(client)

        def on_message(_c: object, _u: object, m: paho.MQTTMessage) -> None:
            with obs.lock:
                obs.messages[m.topic].append(bytes(m.payload))
                obs.arrived[m.topic].append(time.monotonic())
                obs.order.append((m.topic, bytes(m.payload)))
                obs.retained[m.topic] = bool(m.retain)
                obs.lock.notify_all()

        client.on_message = on_message
        client.on_connect = lambda c, *_: c.subscribe("#", 1)
        client.connect("127.0.0.1", broker.port)
        client.loop_start()
        made.append(obs)
        return obs

    yield make
    for obs in made:
        obs.client.loop_stop()
        obs.client.disconnect()


def with_live(home: dict[str, Path], folder: Path, **live: object) -> dict[str, Path]:
    """``home`` with its deployment's ``[live]`` table updated by ``live``, written to
    ``folder``."""
    dep = read_deployment(home["deployment"])
    write_deployment(replace(dep, live={**dep.live, **live}), folder / "deployment.toml")
    return {**home, "deployment": folder / "deployment.toml"}


@pytest.fixture(scope="session")
def home(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The synthetic home (deployment, recordings, model), and the engine's kernels
    compiled once before any subprocess needs them."""
    paths = synth.write_home(tmp_path_factory.mktemp("home"))
    synth.batch_run(paths)
    return paths


@pytest.fixture(scope="session")
def door_home(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The synthetic home with a door contact in the hall (Zigbee2MQTT)."""
    return synth.write_home(tmp_path_factory.mktemp("door-home"), door=True)


@pytest.fixture(scope="session")
def door_batch(door_home: dict[str, Path]) -> list[dict[str, object]]:
    """The batch run over the door home's recording."""
    return synth.batch_run(door_home, synth.deployment(door=True))


@pytest.fixture(scope="session")
def batch(home: dict[str, Path]) -> list[dict[str, object]]:
    """The batch run the live service must reproduce."""
    return synth.batch_run(home)


def greenloc(*args: str, log: Path) -> subprocess.Popen[bytes]:
    """A ``greenloc`` command as a subprocess (stdout and stderr to ``log``)."""
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, "-m", "greenloc", *args], env=env,
                            stdout=open(log, "ab"), stderr=subprocess.STDOUT)


def serve_args(home: dict[str, Path], broker: Broker, state: Path, folder: Path,
               *extra: str) -> list[str]:
    """``greenloc serve`` on the synthetic home, as the ``greenloc`` user."""
    return ["serve", "--deployment", str(home["deployment"]), "--model", str(home["model"]),
            "--broker", broker.url, "--state", str(state), "--username", "greenloc",
            "--password-file", str(password_file(folder, "greenloc")), "--device",
            synth.DEVICE, *extra]


def replay_args(home: dict[str, Path], broker: Broker, folder: Path, *extra: str) -> list[str]:
    """``greenloc replay`` of the test recording, as the ``sensors`` user."""
    return ["replay", "--recording", str(home["recording"]), "--deployment",
            str(home["deployment"]), "--broker", broker.url, "--device", synth.DEVICE,
            "--username", "sensors", "--password-file", str(password_file(folder, "sensors")),
            *extra]


def stop(proc: subprocess.Popen[bytes], log: Path, sig: int = signal.SIGTERM) -> int:
    """Stop a subprocess; its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"{proc.args!r} did not stop; log:\n{log.read_text()}") from None
