"""Benchmark: one ``greenloc serve`` process localising many devices on loopback.

Run from the project root (mosquitto installed)::

    python benchmarks/bench_serve.py                       # 100 devices x 4 nodes x 10 Hz
    python benchmarks/bench_serve.py --devices 20 --seconds 15
    python benchmarks/bench_serve.py --processes 2         # two services share the devices
    python benchmarks/bench_serve.py --processes 2 --ids   # ... each given its ids

A mosquitto broker is started on a free loopback port, one service with the wall
clock and ``--device '*'``, and a publisher process sending, for every device,
one ESPresense reading per node every 1/hz seconds (QoS 0, as ESPresense sends).
The benchmark's own subscriber times every location the service publishes.
Printed: the readings the service took per second, the latency from the end of
a window to its estimate arriving (the service's own delay: windowing,
filtering, publishing, and at play ends the plays of every device) and from the
window's last reading to its estimate (which includes the wait for the window to
end), at p50 and p99, and the service's memory (resident, and its peak).
Plays are 10 s long so that play ends (a localiser update, a checkpoint and a
detector switch per device) fall inside the measurement. The benchmark's own garbage
collector is off while it times (its objects frozen first, ``--bench-gc`` keeps it on):
a full collection of the timing process stops its subscriber's thread, and every
estimate of that moment would be timed late by the benchmark's own pause (measured:
three full collections of the benchmark in a 30 s run, up to 85-320 ms on the shared
machine).

With ``--processes N`` (2 to 10) the home's load is shared by N services on the one
broker, each with its own ``--device`` pattern (the devices whose id ends in its share
of the digits 0-9, ``dev*[02468]`` and ``dev*[13579]`` for two) and its own state
folder: printed per process and overall are the latencies, the CPU share and the
readings taken, and whether every device got estimates from exactly one process (its
counters in exactly one state folder's ``stats.json``, the estimates of every device
received).
``--ids`` gives each service the list of its devices' ids instead: it then subscribes to
those devices' topics only, and the broker sends it no other device's readings.
"""

from __future__ import annotations

import argparse
import gc
import json
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import paho.mqtt.client as paho
from paho.mqtt.enums import CallbackAPIVersion

from greenloc.hmm import GaussianHMM
from greenloc.home.deployment import Deployment, Oracle, Timing, write_deployment
from greenloc.live.config import LiveConfig
from greenloc.localiser import AdaptiveLocaliser, ModelFolder, save_model_folder

TARGET_P99_MS = 50.0
N_LOCATIONS = 5
NODES = ("node1", "node2", "node3", "node4")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def setup(folder: Path, play_s: float, lag_windows: int) -> None:
    """A deployment of 5 rooms and 4 nodes (the live estimate ``lag_windows`` late), and a
    model fitted on synthetic RSS."""
    rng = np.random.default_rng(0)
    coords = rng.uniform(0, 8, (N_LOCATIONS, 3))
    dep = Deployment(name="bench", locations=tuple(f"room{i}" for i in range(N_LOCATIONS)),
                     coords_m=coords, ap_names=NODES,
                     oracles=(Oracle("cam", "hard", ("room0",)),),
                     timing=Timing(window_seconds=1.0, play_seconds=play_s),
                     controller={"policy": "epsilon-greedy"},
                     live={"max_devices": 10_000, "lag_windows": lag_windows})
    write_deployment(dep, folder / "deployment.toml")
    means = rng.uniform(-90, -50, (N_LOCATIONS, len(NODES)))
    states = rng.integers(0, N_LOCATIONS, 5000)
    x = means[states] + rng.normal(0, 4, (5000, len(NODES)))
    model = GaussianHMM().fit(x, states, N_LOCATIONS)
    info = {"model": {"locations": list(dep.locations), "access_points": list(NODES)}}
    save_model_folder(folder / "model", ModelFolder(AdaptiveLocaliser(model, coords), None, info))


def publisher(port: int, devices: int, hz: float, seconds: float, sent: mp.Queue) -> None:
    """Send one reading per node and device every 1/hz s; report the send times."""
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id="bench-publisher")
    client.connect("127.0.0.1", port)
    client.loop_start()
    rng = np.random.default_rng(1)
    ids = [f"dev{i:04d}" for i in range(devices)]
    topics = [[f"espresense/devices/{d}/{n}" for n in NODES] for d in ids]
    period = 1.0 / hz
    start = time.time()
    tick = 0
    last_send: dict[tuple[int, int], float] = {}
    count = 0
    while time.time() - start < seconds:
        target = start + tick * period
        delay = target - time.time()
        if delay > 0:
            time.sleep(delay)
        values = rng.uniform(-90, -50, (devices, len(NODES))).round(1)
        for i in range(devices):
            for j in range(len(NODES)):
                client.publish(topics[i][j], f'{{"id":"{ids[i]}","rssi":{values[i, j]}}}')
                count += 1
            last_send[(i, int(time.time()))] = time.time()
        tick += 1
    client.loop_stop()
    client.disconnect()
    sent.put((count, time.time() - start, last_send))


def partition(processes: int, devices: int, ids: bool) -> list[str]:
    """One ``--device`` value per process: the ids ending in its share of the digits, as
    a pattern, or with ``ids`` as the list of those ids."""
    digits = np.array_split(np.arange(10), processes)
    if ids:
        return [",".join(f"dev{i:04d}" for i in range(devices) if i % 10 in share)
                for share in digits]
    return [f"dev*[{''.join(str(d) for d in share)}]" for share in digits]


def start_service(folder: Path, port: int, k: int, pattern: str) -> subprocess.Popen[bytes]:
    """Service ``k`` localising the devices of ``pattern``, with its own state folder."""
    return subprocess.Popen(
        [sys.executable, "-m", "greenloc", "serve", "--deployment",
         str(folder / "deployment.toml"), "--model", str(folder / "model"), "--broker",
         f"mqtt://127.0.0.1:{port}", "--state", str(folder / f"state{k}"), "--insecure",
         "--device", pattern], stderr=open(folder / f"serve{k}.log", "wb"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--devices", type=int, default=100)
    parser.add_argument("--hz", type=float, default=10.0, help="Readings per node per second.")
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--warmup", type=float, default=5.0,
                        help="Seconds left out of the latencies at the start.")
    parser.add_argument("--play-seconds", type=float, default=10.0)
    parser.add_argument("--lag", type=int, default=LiveConfig().presence.lag_windows,
                        help="[live] lag_windows (default: the service's); the latency is "
                             "timed from the end of the window that makes an estimate due")
    parser.add_argument("--processes", type=int, default=1,
                        help="Services sharing the devices by --device patterns (1-10).")
    parser.add_argument("--ids", action="store_true",
                        help="Give each service its devices' ids instead of a pattern.")
    parser.add_argument("--bench-gc", action="store_true",
                        help="Keep the benchmark's own garbage collector on while it times.")
    args = parser.parse_args()
    if not 1 <= args.processes <= 10:
        sys.exit("--processes must be 1 to 10 (the devices are shared by their last digit)")
    mosquitto = shutil.which("mosquitto") or shutil.which("mosquitto", path="/usr/sbin")
    if mosquitto is None:
        sys.exit("mosquitto is not installed (Debian: apt-get install -y mosquitto)")
    folder = Path(tempfile.mkdtemp(prefix="greenloc-bench-serve-"))
    setup(folder, args.play_seconds, args.lag)
    port = free_port()
    (folder / "m.conf").write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\n"
                                   "max_queued_messages 0\nset_tcp_nodelay true\nuser root\n")
    broker = subprocess.Popen([mosquitto, "-c", str(folder / "m.conf")],
                              stderr=subprocess.DEVNULL)
    time.sleep(0.5)
    patterns = (["*"] if args.processes == 1 and not args.ids
                else partition(args.processes, args.devices, args.ids))
    received: list[tuple[float, str, float]] = []
    online = threading.Event()
    lock = threading.Lock()

    def on_message(_c: object, _u: object, m: paho.MQTTMessage) -> None:
        now = time.time()
        if m.topic == "greenloc/status":
            if m.payload == b"online":
                online.set()
            return
        doc = json.loads(m.payload)
        with lock:
            received.append((now, m.topic.split("/")[1], float(doc["time"])))

    subscribed = threading.Event()
    sub = paho.Client(CallbackAPIVersion.VERSION2, client_id="bench-subscriber")
    sub.on_message = on_message
    sub.on_connect = lambda c, *_: c.subscribe([("greenloc/+/location", 0),
                                                ("greenloc/status", 0)])
    sub.on_subscribe = lambda *_: subscribed.set()
    sub.connect("127.0.0.1", port)
    sub.loop_start()
    services: list[subprocess.Popen[bytes]] = []
    try:
        if not subscribed.wait(10):
            sys.exit("the benchmark's subscriber did not subscribe")
        for k, pattern in enumerate(patterns):  # one at a time: each one's own "online"
            online.clear()
            services.append(start_service(folder, port, k, pattern))
            if not online.wait(60):
                sys.exit(f"service {k} did not come online:\n"
                         + (folder / f"serve{k}.log").read_text())
        sent: mp.Queue = mp.Queue()
        pub = mp.Process(target=publisher, args=(port, args.devices, args.hz, args.seconds,
                                                 sent))
        began = time.time()
        pub.start()
        if not args.bench_gc:  # no pause of the timing process's own (see above)
            gc.collect()
            gc.freeze()
            gc.disable()
        peak_rss_kb = [0] * len(services)
        cpu_before = [_cpu_s(s.pid) for s in services]
        broker_cpu_before = _cpu_s(broker.pid)
        while pub.is_alive():
            for k, s in enumerate(services):
                peak_rss_kb[k] = max(peak_rss_kb[k], _memory_kb(s.pid, "VmRSS"))
            time.sleep(0.5)
            if not sent.empty():
                break
        count, duration, last_send = sent.get()
        cpu_s = [_cpu_s(s.pid) - c for s, c in zip(services, cpu_before, strict=True)]
        broker_cpu_s = _cpu_s(broker.pid) - broker_cpu_before
        pub.join()
        time.sleep(1.5)  # the last windows close
        hwm_kb = [_memory_kb(s.pid, "VmHWM") for s in services]
    finally:
        gc.enable()
        sub.loop_stop()
        sub.disconnect()
        for s in services:
            s.send_signal(signal.SIGTERM)
        for s in services:
            s.wait(30)
        broker.terminate()
        broker.wait(10)
    stats = [json.loads((folder / f"state{k}" / "stats.json").read_text())
             for k in range(len(services))]
    ids = [f"dev{i:04d}" for i in range(args.devices)]
    owners = {d: [k for k, st in enumerate(stats) if d in st["devices"]] for d in ids}
    owner = {d: ks[0] for d, ks in owners.items() if len(ks) == 1}
    cut = began + args.warmup
    window_ms: list[list[float]] = [[] for _ in services]
    packet_ms: list[list[float]] = [[] for _ in services]
    estimated = set()
    for recv, device, t in received:
        estimated.add(device)
        due = t + 1.0 + args.lag  # the end of the window that makes it due (1 s windows)
        if t < cut or due > began + args.seconds or device not in owner:
            continue
        window_ms[owner[device]].append((recv - due) * 1e3)
        i, last = int(device[3:]), int(t) + args.lag  # that window's last reading
        if (i, last) in last_send:
            packet_ms[owner[device]].append((recv - last_send[(i, last)]) * 1e3)
    taken = [st["accepted"].get("rss", 0) for st in stats]
    print(f"devices {args.devices} x {len(NODES)} nodes x {args.hz:g} Hz for "
          f"{args.seconds:g} s, plays of {args.play_seconds:g} s, lag {args.lag} window(s), "
          f"{len(services)} service process(es); load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end")
    print(f"sent {count} readings ({count / duration:.0f}/s); the services took "
          f"{sum(taken)} ({sum(taken) / duration:.0f}/s, {sum(taken) / max(count, 1):.1%})")
    for k, pattern in enumerate(patterns):
        mine = sum(1 for d in owner.values() if d == k)
        shown = pattern if len(pattern) < 40 else f"{pattern[:27]}...({mine} ids)"
        print(f"process {k} (--device '{shown}'): {mine} devices, took {taken[k]} readings "
              f"({taken[k] / duration:.0f}/s), CPU {cpu_s[k] / duration:.0%} of one core, "
              f"resident {peak_rss_kb[k] / 1024:.0f} MB (sampled peak), high-water mark "
              f"{hwm_kb[k] / 1024:.0f} MB")
        _latencies("  ", np.array(window_ms[k]), np.array(packet_ms[k]), args.warmup)
    if len(services) > 1:
        print("overall:")
        _latencies("  ", np.concatenate([np.array(w) for w in window_ms]),
                   np.concatenate([np.array(p) for p in packet_ms]), args.warmup)
        print(f"  services CPU: {sum(cpu_s) / duration:.0%} of one core in all")
    print(f"broker CPU: {broker_cpu_s / duration:.0%} of one core")
    twice = sorted(d for d, ks in owners.items() if len(ks) > 1)
    none = sorted(d for d, ks in owners.items() if not ks)
    silent = sorted(set(ids) - estimated)
    exact = not twice and not none and not silent
    print(f"every device estimated by exactly one process: {'yes' if exact else 'NO'} "
          f"({len(twice)} in several, {len(none)} in none, {len(silent)} without estimates)")
    if exact:
        shutil.rmtree(folder, ignore_errors=True)
    else:
        print(f"(the folders are kept for a look: {folder})")
    return 0 if exact else 1


def _latencies(indent: str, w: np.ndarray, p: np.ndarray, warmup_s: float) -> None:
    """Print the window-end and last-reading latencies (ms) at p50 and p99."""
    print(f"{indent}estimates timed: {w.size} (after a {warmup_s:g} s warm-up)")
    if w.size:
        p99 = float(np.percentile(w, 99))
        print(f"{indent}window end -> estimate:  p50 {np.percentile(w, 50):6.1f} ms   "
              f"p99 {p99:6.1f} ms   max {w.max():6.1f} ms   (target p99 < "
              f"{TARGET_P99_MS:g} ms: {'met' if p99 < TARGET_P99_MS else 'NOT met'})")
    if p.size:
        print(f"{indent}last reading -> estimate: p50 {np.percentile(p, 50):6.1f} ms   "
              f"p99 {np.percentile(p, 99):6.1f} ms")


def _cpu_s(pid: int) -> float:
    """User and system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _memory_kb(pid: int, field: str) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
