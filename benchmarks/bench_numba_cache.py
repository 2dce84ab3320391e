"""Benchmark: what numba's on-disk cache saves, the kernels compiled in every process
(caching off, a read-only install without a writable folder) against loaded from disk.

Run from the project root::

    python benchmarks/bench_numba_cache.py              # 2 repeats of each case
    python benchmarks/bench_numba_cache.py --repeats 1

Each measurement is a fresh interpreter, in three cases:

* **off**: numba finds no cache folder (``NUMBA_CACHE_LOCATOR_CLASSES`` names a locator
  that applies to no ordinary file, which is what a read-only install with no writable
  HOME amounts to); greenloc compiles the kernels without a cache;
* **cold**: an empty ``NUMBA_CACHE_DIR``: compiled, then written to the cache;
* **warm**: the same folder again: loaded from the cache.

Two workloads: ``kernels`` imports greenloc and times the first call of each
compiled entry point of the engine (predict_proba, score, decode; ``GaussianHMM.fit``
and ``ForwardFilter`` are NumPy) on a SPHERE-sized model (N = 9 locations, M = 4 APs);
``run`` is ``greenloc run`` over the example deployment (``greenloc example``), whole,
as a command. The table gives the median seconds of each; off minus warm is what the cache
saves every process start.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_KERNELS = """
import json, time
t0 = time.perf_counter()
import numpy as np
from greenloc import GaussianHMM
t1 = time.perf_counter()
rng = np.random.default_rng(0)
n, m, steps = 9, 4, 600
means = rng.uniform(-90.0, -50.0, (n, m))
trans = np.full((n, n), 0.02 / (n - 1)) + np.eye(n) * (0.98 - 0.02 / (n - 1))
model = GaussianHMM.from_params(np.full(n, 1.0 / n), trans, means, np.full((n, m), 5.0))
x, _ = model.sample(steps, rng=1)
times = {"import": t1 - t0}
def timed(name, fn):
    t = time.perf_counter(); fn(); times[name] = time.perf_counter() - t
timed("predict_proba", lambda: model.predict_proba(x[None]))
timed("score", lambda: model.score(x[None]))
timed("decode", lambda: model.decode(x[None]))
times["total"] = time.perf_counter() - t0
print(json.dumps(times))
"""

CASES = ("off", "cold", "warm")


def _env(case: str, cache_dir: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    if case == "off":
        env["NUMBA_CACHE_LOCATOR_CLASSES"] = "ZipCacheLocator"  # applies to .zip files only
    else:
        env["NUMBA_CACHE_DIR"] = cache_dir
    return env


def kernels(case: str, cache_dir: str) -> dict[str, float]:
    """The kernels workload in a fresh interpreter: seconds per step and in total."""
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", _KERNELS],
                         env=_env(case, cache_dir), check=True, capture_output=True,
                         text=True).stdout
    result: dict[str, float] = json.loads(out.strip().splitlines()[-1])
    return result


def run_command(case: str, cache_dir: str, work: Path) -> float:
    """``greenloc run`` over the example deployment: wall seconds."""
    example = work / "example"
    if not example.is_dir():
        subprocess.run([sys.executable, "-m", "greenloc", "example", str(example)],
                       check=True, capture_output=True)
    out = work / f"run-{case}-{time.monotonic_ns()}"
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "greenloc", "run", "--deployment",
                    str(example / "deployment.toml"), "--train", str(example / "train-1"),
                    "--train", str(example / "train-2"), "--stream", str(example / "stream"),
                    "--out", str(out), "--no-progress"], env=_env(case, cache_dir),
                   check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    steps: dict[str, list[dict[str, float]]] = {c: [] for c in CASES}
    runs: dict[str, list[float]] = {c: [] for c in CASES}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for r in range(args.repeats):
            cache = str(work / f"cache-{r}")  # empty for cold, then warm
            for case in CASES:
                steps[case].append(kernels(case, cache))
            run_cache = str(work / f"run-cache-{r}")
            for case in CASES:
                runs[case].append(run_command(case, run_cache, work))
    names = list(steps["off"][0])
    print(f"numba cache: median seconds of {args.repeats} fresh process(es) per case, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"| step | {' | '.join(CASES)} |")
    print(f"|---|{'---|' * len(CASES)}")
    for name in names:
        cells = [f"{statistics.median(s[name] for s in steps[c]):.2f}" for c in CASES]
        print(f"| {name} | {' | '.join(cells)} |")
    cells = [f"{statistics.median(runs[c]):.2f}" for c in CASES]
    print(f"| greenloc run (example) | {' | '.join(cells)} |")
    saved = statistics.median(s["total"] for s in steps["off"]) - \
        statistics.median(s["total"] for s in steps["warm"])
    print(f"caching off costs {saved:.1f} s of compiling per process start (kernels); "
          f"greenloc run: {statistics.median(runs['off']) - statistics.median(runs['warm']):.1f} s")


if __name__ == "__main__":
    main()
