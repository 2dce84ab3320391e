"""Benchmark: the full default simulation sweep, against a previous build in the same run.

Runs the sweep of ``greenloc simulate`` on its defaults (4 AP counts x 3 layout sizes
x 10 coverages x 3 policies, 20 layouts, 100 plays of 100 steps: 720 000 plays) into a
temporary folder with the default local process pool, each run in a fresh Python
process, and prints its wall time, plays per second, peak memory and a hash of the
records. With ``--against REF`` (a git commit, tag or branch of this repository) the
sweep of that build (its ``src/``, taken with ``git archive``) runs too, alternated
with this tree's ``--rounds`` times, and the script prints both, their ratio and
whether the records are identical (the same hash). ``--cold`` gives every run an
empty numba cache (``NUMBA_CACHE_DIR``), as a fresh clone has. Memory is the largest
total resident memory of the sweep's processes at one time (sampled from ``/proc``),
beside each process's own peak.

Targets: the sweep under 60 s on 2 cores, cold cache included; memory under 1 GB.

    python benchmarks/bench_sweep.py [--layouts 20] [--workers N] [--against REF]
        [--rounds 1] [--cold]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

TARGET_S = 60.0
TARGET_MB = 1024.0
ROOT = Path(__file__).resolve().parents[1]


def _max_rss_mb(who: int) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0  # Linux reports KiB


class _TreeMemory:
    """The largest total resident memory of this process and its descendants (the
    workers), sampled from ``/proc`` every ``every_s`` seconds in a thread."""

    def __init__(self, every_s: float = 0.2) -> None:
        self.peak_mb = 0.0
        self._every_s = every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def __enter__(self) -> _TreeMemory:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()

    def _sample(self) -> None:
        page_mb = os.sysconf("SC_PAGE_SIZE") / 2**20
        while not self._stop.wait(self._every_s):
            total = sum(_resident_pages(pid) for pid in _tree(os.getpid())) * page_mb
            self.peak_mb = max(self.peak_mb, total)


def _tree(root: int) -> list[int]:
    """``root`` and every process below it."""
    parent: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # the process ended
        parent[int(stat.parent.name)] = int(fields[1])
    found, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, ppid in parent.items() if ppid in frontier]
        found += frontier
    return found


def _resident_pages(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return 0


def _child(layouts: int, plays: int, workers: int | None, out: Path) -> None:
    """One sweep in this process (the build on ``sys.path``); one JSON line out."""
    import pandas as pd

    from greenloc.experiments.config import SimulationConfig
    from greenloc.experiments.runner import default_workers
    from greenloc.experiments.simulation import run_simulation

    n_workers = workers or default_workers()
    with _TreeMemory() as memory:
        start = time.perf_counter()
        records = run_simulation(SimulationConfig(layouts=layouts, plays=plays), out,
                                 workers=n_workers, progress=False)
        wall_s = time.perf_counter() - start
    digest = hashlib.sha256(
        pd.util.hash_pandas_object(records, index=True).to_numpy().tobytes()).hexdigest()
    print(json.dumps({"wall_s": wall_s, "plays": len(records), "workers": n_workers,
                      "hash": digest[:16],
                      "main_mb": _max_rss_mb(resource.RUSAGE_SELF),
                      "worker_mb": _max_rss_mb(resource.RUSAGE_CHILDREN),
                      "peak_mb": memory.peak_mb}))


def _previous_build(ref: str, into: Path) -> Path:
    """``src/`` of commit ``ref`` of this repository, unpacked under ``into``."""
    into.mkdir(parents=True)
    archive = into / "src.tar"
    with archive.open("wb") as handle:
        subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", ref, "src"],
                       stdout=handle, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into / "src"


def _run(src: Path, layouts: int, workers: int | None, tmp: Path, cold: bool,
         plays: int = 100) -> dict[str, float]:
    """One sweep of the build at ``src`` in a fresh interpreter."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(dir=tmp, prefix="numba-")
    out = Path(tempfile.mkdtemp(dir=tmp, prefix="sweep-"))
    command = [sys.executable, __file__, "--child", "--layouts", str(layouts), "--plays",
               str(plays), "--out", str(out / "sim")]
    command += ["--workers", str(workers)] if workers else []
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    elapsed_s = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"the sweep of {src} failed:\n{done.stderr[-2000:]}")
    result: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    result["process_s"] = elapsed_s  # with the interpreter's start and imports
    return result


def _line(name: str, r: dict[str, float]) -> str:
    return (f"{name:<9} {r['wall_s']:7.1f} s ({r['process_s']:.1f} s with start-up), "
            f"{r['plays'] / r['wall_s']:6.0f} plays/s, memory {r['peak_mb']:5.0f} MB at once "
            f"(peaks: main {r['main_mb']:.0f}, largest worker {r['worker_mb']:.0f}), "
            f"records {r['hash']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=20)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--against", default=None,
                        help="A git commit/branch/tag whose build runs the same sweep.")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--cold", action="store_true",
                        help="An empty numba cache for every run (a fresh clone's).")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--plays", type=int, default=100, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.layouts, args.plays, args.workers, args.out)
        return 0
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        builds = {"this": ROOT / "src"}
        if args.against:
            builds = {args.against: _previous_build(args.against, tmp / "previous"), **builds}
        results: dict[str, list[dict[str, float]]] = {name: [] for name in builds}
        if not args.cold:  # each build's kernels compiled into its cache first
            for src in builds.values():
                _run(src, 1, args.workers, tmp, cold=False, plays=2)
        for round_ in range(args.rounds):
            for name, src in builds.items():
                result = _run(src, args.layouts, args.workers, tmp, args.cold)
                results[name].append(result)
                print(f"round {round_ + 1}: {_line(name, result)}", flush=True)
    best = {name: min(runs, key=lambda r: r["wall_s"]) for name, runs in results.items()}
    this = best["this"]
    print(f"grid: default, {args.layouts} layouts, {this['plays']:.0f} plays, "
          f"{this['workers']:.0f} workers, {'cold' if args.cold else 'warm'} numba cache; "
          f"best of {args.rounds} round(s)")
    for name, result in best.items():
        print(_line(name, result))
    memory_mb = this["peak_mb"]
    verdict = ("PASS" if this["wall_s"] < TARGET_S else "FAIL") if args.layouts == 20 else \
        "not judged: a part of the grid"
    print(f"this build: {this['wall_s']:.1f} s (target < {TARGET_S:.0f} s for the full grid: "
          f"{verdict}), memory {memory_mb:.0f} MB "
          f"(target < {TARGET_MB:.0f} MB: {'PASS' if memory_mb < TARGET_MB else 'FAIL'})")
    if args.against:
        previous = best[args.against]
        same = previous["hash"] == this["hash"]
        print(f"against {args.against}: {previous['wall_s'] / this['wall_s']:.2f}x faster; "
              f"records {'identical' if same else 'DIFFERENT'}")
        return 0 if same else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
