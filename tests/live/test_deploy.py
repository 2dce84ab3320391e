"""The files of deploy/ as a Debian machine runs them: mosquitto with Debian's stock
configuration plus deploy/mosquitto/greenloc.conf, greenloc as an unprivileged user
from a read-only install with no writable HOME (as deploy/greenloc.service runs it),
and docs/live.md holding both files as they are."""

from __future__ import annotations

import os
import pwd
import re
import shlex
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import paho.mqtt.client as paho
import pytest
from paho.mqtt.enums import CallbackAPIVersion

import greenloc
from greenloc.cli import KERNEL_CACHE_DIR, main
from greenloc.live.checkpoint import safe_name
from tests.live import synth
from tests.live.conftest import (
    _binary,
    _tls_files,
    free_port,
    password_file,
    replay_args,
    serve_args,
    stop,
)
from tests.live.conftest import greenloc as greenloc_command

N_PLAYS = 20
"""The plays of the synthetic home's test recording."""
PROJECT = Path(__file__).resolve().parents[2]
DEPLOY = PROJECT / "deploy"
UNIT = DEPLOY / "greenloc.service"
SNIPPET = DEPLOY / "mosquitto" / "greenloc.conf"
LIVE_DOC = PROJECT / "docs" / "live.md"

STOCK_CONF = Path("/etc/mosquitto/mosquitto.conf")
STOCK_TEXT = """\
# Place your local configuration in /etc/mosquitto/conf.d/
#
# A full description of the configuration file is at
# /usr/share/doc/mosquitto/examples/mosquitto.conf.example

pid_file /run/mosquitto/mosquitto.pid

persistence true
persistence_location /var/lib/mosquitto/

log_dest file /var/log/mosquitto/mosquitto.log

include_dir /etc/mosquitto/conf.d
"""
"""Debian 12's /etc/mosquitto/mosquitto.conf (mosquitto 2.0.11-1.2+deb12u2), used where
the machine has none."""

MOSQUITTO_DIRS = ("/etc/mosquitto", "/var/lib/mosquitto", "/run/mosquitto",
                  "/var/log/mosquitto")
"""The folders the stock configuration and the snippet name, each moved under a temporary
root by the tests (and nothing else changed but the listeners' ports)."""

CAP_DAC_READ_SEARCH = 2


def unprivileged() -> list[str]:
    """setpriv's options for user nobody. Where root holds CAP_DAC_READ_SEARCH, nobody is
    given it: it lets nobody read (never write) the Python it runs and the test's files
    wherever they are (a checkout under /root, pytest's folders: both 0700); writing
    still needs the file system's permission. Elsewhere (a container without it) the
    Python must be readable by all."""
    options = ["--reuid=nobody", "--regid=nogroup", "--clear-groups"]
    bounding = next(line for line in Path("/proc/self/status").read_text().splitlines()
                    if line.startswith("CapBnd:"))
    if int(bounding.split()[1], 16) >> CAP_DAC_READ_SEARCH & 1:
        options += ["--inh-caps=+dac_read_search", "--ambient-caps=+dac_read_search"]
    return options


def stock_text() -> str:
    """Debian's main mosquitto configuration: the machine's, else its stock text."""
    return STOCK_CONF.read_text() if STOCK_CONF.is_file() else STOCK_TEXT


def keys(conf: str) -> list[str]:
    """The option names of a mosquitto configuration, in order."""
    return [line.split()[0] for line in conf.splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def fenced_blocks(markdown: str) -> list[str]:
    """The text of every fenced code block of a Markdown document."""
    return re.findall(r"(?ms)^```[^\n]*\n(.*?)^```$", markdown)


def unit_settings(text: str) -> dict[str, list[str]]:
    """A systemd unit's ``key=value`` settings (continued lines joined), by key."""
    joined = re.sub(r"\\\n\s*", " ", text)
    found: dict[str, list[str]] = {}
    for line in joined.splitlines():
        if "=" in line and not line.startswith(("#", ";", "[")):
            key, value = line.split("=", 1)
            found.setdefault(key.strip(), []).append(value.strip())
    return found


# ------------------------------------------------------------------ the files and docs


@pytest.mark.parametrize("path", [UNIT, SNIPPET], ids=["unit", "snippet"])
def test_the_docs_hold_the_deploy_files_as_they_are(path: Path) -> None:
    text = path.read_text()
    assert any(block == text for block in fenced_blocks(LIVE_DOC.read_text())), \
        f"docs/live.md has no code block equal to {path.relative_to(PROJECT)}: copy it again"


def test_the_snippet_sets_nothing_the_stock_configuration_sets() -> None:
    stock = set(keys(stock_text()))
    assert {"pid_file", "persistence_location", "log_dest", "include_dir"} <= stock
    assert not stock & set(keys(SNIPPET.read_text()))


def test_the_unit_is_hardened_and_runs_serve_as_documented() -> None:
    unit = unit_settings(UNIT.read_text())
    for key, value in [("ProtectSystem", "strict"), ("ProtectHome", "yes"),
                       ("DynamicUser", "yes"), ("Restart", "on-failure"),
                       ("NoNewPrivileges", "yes"), ("StateDirectory", "greenloc")]:
        assert unit.get(key) == [value], key
    assert "MemoryDenyWriteExecute" not in unit  # numba's compiled code runs from memory
    (command,) = unit["ExecStart"]
    program, *args = shlex.split(command)
    assert Path(program).name == "greenloc" and args[0] == "serve"
    context = main.make_context("greenloc", list(args))  # the options serve has
    serve = main.get_command(context, "serve")
    assert serve is not None
    options = serve.make_context("serve", args[1:], parent=context).params
    assert Path(options["state"]) == Path("/var/lib") / unit["StateDirectory"][0]
    (credential,) = unit["LoadCredential"]
    name = credential.split(":", 1)[0]
    assert str(options["password_file"]) == f"${{CREDENTIALS_DIRECTORY}}/{name}"


# ----------------------------------------------- mosquitto: Debian's configuration + snippet


@pytest.fixture
def open_root() -> Iterator[Path]:
    """A temporary stand-in for ``/`` that other users may enter (pytest's folders are
    root's alone, and mosquitto runs as the mosquitto user)."""
    if os.geteuid() != 0:
        pytest.fail("the deploy tests run as root (as CI does): they start mosquitto as "
                    "Debian's service does and greenloc as user nobody")
    root = Path(tempfile.mkdtemp(prefix="greenloc-deploy-"))
    root.chmod(0o755)
    yield root
    shutil.rmtree(root)


def rooted(conf: str, root: Path, ports: dict[int, int]) -> str:
    """``conf`` with the mosquitto folders under ``root`` and the listeners' ports
    replaced by ``ports``."""
    for folder in MOSQUITTO_DIRS:
        conf = conf.replace(folder, f"{root}{folder}")
    return re.sub(r"(?m)^listener (\d+)", lambda m: f"listener {ports[int(m.group(1))]}", conf)


def debian_broker(root: Path, snippet: str) -> tuple[Path, dict[int, int]]:
    """Debian's mosquitto under ``root``: the stock main configuration, ``snippet`` in
    conf.d, the folders the package's service makes owned by the mosquitto user, the
    password and ACL files and the TLS key readable by it as docs/live.md says; the
    main configuration file and the snippet's ports -> free ports."""
    user = pwd.getpwnam("mosquitto")  # made by Debian's package
    etc = root / "etc" / "mosquitto"
    (etc / "conf.d").mkdir(parents=True)
    (etc / "certs").mkdir()
    for folder in MOSQUITTO_DIRS[1:]:
        (root / folder.lstrip("/")).mkdir(parents=True)
        os.chown(root / folder.lstrip("/"), user.pw_uid, user.pw_gid)
    passwd = etc / "passwd"
    subprocess.run([_binary("mosquitto_passwd"), "-c", "-b", str(passwd), "greenloc",
                    "serve-secret"], check=True, capture_output=True)
    (etc / "acl").write_text("user greenloc\ntopic readwrite greenloc/#\n")
    _tls_files(etc / "certs")
    for secret in (passwd, etc / "acl", etc / "certs" / "server.key"):
        os.chown(secret, 0, user.pw_gid)
        secret.chmod(0o640)
    ports = {int(p): free_port() for p in re.findall(r"(?m)^listener (\d+)", snippet)}
    (etc / "mosquitto.conf").write_text(rooted(stock_text(), root, ports))
    (etc / "conf.d" / "greenloc.conf").write_text(rooted(snippet, root, ports))
    return etc / "mosquitto.conf", ports


def run_mosquitto(conf: Path, port: int) -> subprocess.Popen[bytes]:
    """mosquitto on ``conf`` (started as root: it drops to the mosquitto user as Debian's
    service does), once it listens on ``port``."""
    proc = subprocess.Popen([_binary("mosquitto"), "-c", str(conf)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and proc.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc
        time.sleep(0.05)
    proc.kill()
    output = proc.communicate()[0].decode()
    log = conf.parents[2] / "var/log/mosquitto/mosquitto.log"
    raise AssertionError(f"mosquitto did not start: {output}"
                         f"{log.read_text() if log.is_file() else ''}")


def round_trip(port: int, *, tls_ca: Path | None = None, password: str = "serve-secret"
               ) -> bytes | int:
    """Connect as the greenloc user, publish to and receive from greenloc/deploy-test:
    the payload, or the CONNACK's refusal code."""
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id=f"deploy-{port}")
    client.username_pw_set("greenloc", password)
    if tls_ca is not None:
        client.tls_set(ca_certs=str(tls_ca))
    got: list[Any] = []
    done = threading.Event()

    def on_connect(c: paho.Client, _u: object, _f: object, code: Any, _p: object) -> None:
        if code.is_failure:
            got.append(code.value)
            done.set()
        else:
            c.subscribe("greenloc/deploy-test", 1)

    client.on_connect = on_connect
    client.on_subscribe = lambda c, *_: c.publish("greenloc/deploy-test", b"hello", qos=1)
    client.on_message = lambda _c, _u, m: (got.append(bytes(m.payload)), done.set())
    client.connect("127.0.0.1", port)
    client.loop_start()
    try:
        assert done.wait(10), "no answer from the broker"
    finally:
        client.loop_stop()
        client.disconnect()
    result: bytes | int = got[0]
    return result


def test_debians_mosquitto_starts_with_the_snippet(open_root: Path) -> None:
    conf, ports = debian_broker(open_root, SNIPPET.read_text())
    proc = run_mosquitto(conf, ports[1883])
    try:
        assert round_trip(ports[1883]) == b"hello"
        assert round_trip(ports[8883], tls_ca=conf.parent / "certs" / "ca.crt") == b"hello"
        assert round_trip(ports[1883], password="wrong") != b"hello"  # the password file
    finally:
        proc.terminate()
        proc.wait(10)
    log = (open_root / "var/log/mosquitto/mosquitto.log").read_text()
    assert "Error" not in log, log
    assert (open_root / "var/lib/mosquitto/mosquitto.db").is_file()  # the stock persistence


def test_repeating_persistence_location_stops_debians_mosquitto(open_root: Path) -> None:
    """Why the snippet leaves the stock settings alone (the earlier docs' block did not)."""
    conf, _ = debian_broker(open_root, SNIPPET.read_text()
                                + "persistence_location /var/lib/mosquitto/\n")
    proc = subprocess.run([_binary("mosquitto"), "-c", str(conf)], capture_output=True,
                          timeout=10)
    assert proc.returncode != 0
    assert b"Duplicate persistence_location value" in proc.stdout + proc.stderr


# --------------------------------------- greenloc: unprivileged, read-only, no writable HOME


@pytest.fixture
def read_only_install(open_root: Path) -> Path:
    """A copy of the greenloc package no user but root may write (no __pycache__), the
    folder to put on PYTHONPATH."""
    site = open_root / "site"
    shutil.copytree(Path(greenloc.__file__).parent, site / "greenloc",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for path in [site, *site.rglob("*")]:
        mode = path.stat().st_mode
        path.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    return site


def locked_down(site: Path, *args: str, **env: str) -> list[str]:
    """``args`` run as nobody, with HOME unwritable, no numba or XDG cache setting, and
    greenloc imported from ``site``."""
    base = {"HOME": "/nonexistent", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(site),
            "LANG": "C.UTF-8", **env}
    return [_binary("setpriv"), *unprivileged(), "env", "-i",
            *(f"{k}={v}" for k, v in base.items()), *args]


def writable_by_nobody(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    nobody = pwd.getpwnam("nobody")
    os.chown(folder, nobody.pw_uid, nobody.pw_gid)
    return folder


_IMPORT_AND_COMPILE = """\
import warnings
import greenloc, greenloc.hmm
from greenloc.hmm import GaussianHMM, kernel_cache
assert greenloc.__file__.startswith({site!r}), greenloc.__file__
print(kernel_cache.describe())
GaussianHMM.from_params([1.0], [[1.0]], [[-60.0]], [[4.0]]).predict_proba([[-61.0]])  # compiles
"""


def test_greenloc_imports_and_compiles_without_a_writable_folder(
        read_only_install: Path) -> None:
    """Before: ``RuntimeError: cannot cache function '_emission_tables': no locator
    available`` at import. Now: the kernels compile uncached, with one warning."""
    code = _IMPORT_AND_COMPILE.format(site=str(read_only_install))
    run = subprocess.run(locked_down(read_only_install, sys.executable, "-c", code),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr, run.stderr
    assert run.stdout.startswith("numba cache off for "), run.stdout
    assert run.stderr.count("KernelCacheWarning") == 1, run.stderr
    assert "set NUMBA_CACHE_DIR" in run.stderr


def test_numba_cache_dir_is_honoured(read_only_install: Path, open_root: Path) -> None:
    cache = writable_by_nobody(open_root / "numba")
    code = "from greenloc.hmm import kernel_cache; print(kernel_cache.describe())"
    run = subprocess.run(locked_down(read_only_install, sys.executable, "-c", code,
                                     NUMBA_CACHE_DIR=str(cache)),
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    assert run.stdout.startswith(f"numba cache {cache}/"), run.stdout


def test_serve_runs_locked_down_with_its_cache_in_the_state_folder(
        read_only_install: Path, open_root: Path, home: dict[str, Path], make_broker: Any,
        tmp_path: Path) -> None:
    """greenloc serve as nobody from the read-only copy (the unit's situation): online,
    every play of a replay done, a clean stop, the kernels cached in STATE/numba-cache."""
    broker = make_broker()
    etc = open_root / "etc" / "greenloc"  # the unit's /etc/greenloc: root's, readable
    shutil.copytree(home["model"], etc / "model")
    shutil.copy(home["deployment"], etc / "deployment.toml")
    inputs = {**home, "deployment": etc / "deployment.toml", "model": etc / "model"}
    credentials = writable_by_nobody(open_root / "credentials")
    nobody = pwd.getpwnam("nobody")
    os.chown(password_file(credentials, "greenloc"), nobody.pw_uid, nobody.pw_gid)
    state = writable_by_nobody(open_root / "state")
    log = tmp_path / "serve.log"
    args = serve_args(inputs, broker, state, credentials, "--clock", "payload")
    serve = subprocess.Popen(locked_down(read_only_install, sys.executable, "-m", "greenloc",
                                         *args),
                             stdout=open(log, "ab"), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 900  # the kernels compile first (no cache yet)
        while "numba cache" not in log.read_text() and serve.poll() is None:
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        assert serve.poll() is None, log.read_text()
        rlog = tmp_path / "replay.log"
        replay = greenloc_command(*replay_args(home, broker, tmp_path, "--speed", "200",
                                               "--sync-timeout", "300"), log=rlog)
        assert replay.wait(600) == 0, rlog.read_text() + log.read_text()
    finally:
        code = stop(serve, log)
    text = log.read_text()
    assert code == 0 and "Traceback" not in text and "warning" not in text, text
    assert f"numba cache {state / KERNEL_CACHE_DIR}/" in text, text
    assert list((state / KERNEL_CACHE_DIR).rglob("*.nbi")), text  # the kernels were saved
    plays = state / "devices" / safe_name(synth.DEVICE) / "plays.csv"
    assert len(plays.read_text().splitlines()) == 1 + N_PLAYS
    assert not list(read_only_install.rglob("__pycache__"))
