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
import os
import sys
import tempfile
import time
from pathlib import Path

from builds import (
    TreeMemory,
    alternate,
    builds,
    footprint,
    print_child_result,
    run_child,
    verdict_against,
)

TARGET_S = 60.0
TARGET_MB = 1024.0


def _child(layouts: int, plays: int, workers: int | None, out: Path) -> None:
    """One sweep in this process (the build on ``sys.path``); one JSON line out."""
    import pandas as pd

    from greenloc.experiments.config import SimulationConfig
    from greenloc.experiments.runner import default_workers
    from greenloc.experiments.simulation import run_simulation

    n_workers = workers or default_workers()
    with TreeMemory() as memory:
        start = time.perf_counter()
        records = run_simulation(SimulationConfig(layouts=layouts, plays=plays), out,
                                 workers=n_workers, progress=False)
        wall_s = time.perf_counter() - start
    digest = hashlib.sha256(
        pd.util.hash_pandas_object(records, index=True).to_numpy().tobytes()).hexdigest()
    print_child_result(wall_s, len(records), n_workers, digest[:16], memory)


def _run(src: Path, layouts: int, workers: int | None, tmp: Path, cold: bool,
         plays: int = 100) -> dict[str, float]:
    """One sweep of the build at ``src`` in a fresh interpreter."""
    env = dict(os.environ)
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(dir=tmp, prefix="numba-")
    out = Path(tempfile.mkdtemp(dir=tmp, prefix="sweep-"))
    arguments = ["--layouts", str(layouts), "--plays", str(plays), "--out", str(out / "sim")]
    arguments += ["--workers", str(workers)] if workers else []
    return run_child(__file__, src, arguments, "sweep", env)


def _line(name: str, r: dict[str, float]) -> str:
    return (f"{name:<9} {r['wall_s']:7.1f} s ({r['process_s']:.1f} s with start-up), "
            f"{r['plays'] / r['wall_s']:6.0f} plays/s, {footprint(r)}")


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
        sources = builds(args.against, tmp)
        if not args.cold:  # each build's kernels compiled into its cache first
            for src in sources.values():
                _run(src, 1, args.workers, tmp, cold=False, plays=2)
        best = alternate(sources, args.rounds,
                         lambda src: _run(src, args.layouts, args.workers, tmp, args.cold),
                         _line)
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
    return verdict_against(best, args.against)

if __name__ == "__main__":
    sys.exit(main())
