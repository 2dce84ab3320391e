"""What the benchmarks against a previous build share: the previous build's sources, the
rounds alternated between builds, the verdict on their records, and the memory of a
process tree.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tarfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

Result = dict[str, float]
"""One benchmark run's figures (``wall_s``, ``hash``, ...), as its child printed them."""


def max_rss_mb(who: int) -> float:
    """The largest resident memory of this process (``RUSAGE_SELF``) or of its largest
    descendant (``RUSAGE_CHILDREN``), in MB."""
    return resource.getrusage(who).ru_maxrss / 1024.0  # Linux reports KiB


class TreeMemory:
    """The largest total resident memory of this process and its descendants (the
    workers), sampled from ``/proc`` every ``every_s`` seconds in a thread."""

    def __init__(self, every_s: float = 0.2) -> None:
        self.peak_mb = 0.0
        self._every_s = every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def __enter__(self) -> TreeMemory:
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


def previous_build(ref: str, into: Path) -> Path:
    """``src/`` of commit ``ref`` of this repository, unpacked under ``into``."""
    into.mkdir(parents=True)
    archive = into / "src.tar"
    with archive.open("wb") as handle:
        subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", ref, "src"],
                       stdout=handle, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into / "src"


def builds(against: str | None, tmp: Path) -> dict[str, Path]:
    """The sources of each build to run: ``against``'s first (when given), then this tree's."""
    found = {"this": ROOT / "src"}
    if against:
        found = {against: previous_build(against, tmp / "previous"), **found}
    return found


def alternate(sources: dict[str, Path], rounds: int, run: Callable[[Path], Result],
              line: Callable[[str, Result], str]) -> dict[str, Result]:
    """Run every build once a round, ``rounds`` times, printing each run's ``line``; the
    fastest run of each build."""
    results: dict[str, list[Result]] = {name: [] for name in sources}
    for round_ in range(rounds):
        for name, src in sources.items():
            result = run(src)
            results[name].append(result)
            print(f"round {round_ + 1}: {line(name, result)}", flush=True)
    return {name: min(runs, key=lambda r: r["wall_s"]) for name, runs in results.items()}


def verdict_against(best: dict[str, Result], against: str | None) -> int:
    """Print this build's speed-up over ``against`` and whether their records are
    identical; the exit code (1 when they differ)."""
    if not against:
        return 0
    previous, this = best[against], best["this"]
    same = previous["hash"] == this["hash"]
    print(f"against {against}: {previous['wall_s'] / this['wall_s']:.2f}x faster; "
          f"records {'identical' if same else 'DIFFERENT'}")
    return 0 if same else 1


def print_child_result(wall_s: float, plays: int, workers: int, records_hash: str,
                       memory: TreeMemory) -> None:
    """The child's one JSON line, which :func:`run_child` reads: its time, plays,
    workers, records hash and memory (the tree's at once; this process's and its
    largest child's peaks)."""
    print(json.dumps({"wall_s": wall_s, "plays": plays, "workers": workers,
                      "hash": records_hash,
                      "main_mb": max_rss_mb(resource.RUSAGE_SELF),
                      "worker_mb": max_rss_mb(resource.RUSAGE_CHILDREN),
                      "peak_mb": memory.peak_mb}))


def footprint(r: Result) -> str:
    """The end of a run's line: its memory and its records' hash."""
    return (f"memory {r['peak_mb']:5.0f} MB at once (peaks: main {r['main_mb']:.0f}, "
            f"largest worker {r['worker_mb']:.0f}), records {r['hash']}")


def run_child(script: str, src: Path, arguments: list[str], what: str,
              env: dict[str, str] | None = None) -> Result:
    """Run ``script --child ARGUMENTS`` with the build at ``src`` on the path in a fresh
    interpreter; its last line of output (JSON) with ``process_s``, the whole process's
    time (start-up and imports included)."""
    command = [sys.executable, script, "--child", *arguments]
    start = time.perf_counter()
    done = subprocess.run(command, env={**(env or os.environ), "PYTHONPATH": str(src)},
                          capture_output=True, text=True, check=False)
    elapsed_s = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"the {what} of {src} failed:\n{done.stderr[-2000:]}")
    result: Result = json.loads(done.stdout.strip().splitlines()[-1])
    result["process_s"] = elapsed_s
    return result
