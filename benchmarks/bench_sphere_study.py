"""Benchmark: reproduce's SPHERE validation study, against a previous build in the same run.

Runs the SPHERE part of ``greenloc reproduce`` on its defaults (scenarios A and B, 100
runs each, L and S, 104 runs each, with the adaptive update and the paper's update
for comparison: 247 016 plays, then the report) into a temporary folder with the
default local process pool, each study in a fresh Python process, and prints its wall
time, plays per second, peak memory and a hash of the records of both methods. With
``--against REF`` (a git commit, tag or branch of this repository) the same study of
that build (its ``src/``, taken with ``git archive``) runs too, alternated with this
tree's ``--rounds`` times, and the script prints both, their ratio and whether the
records are identical. ``--runs N`` runs N runs of A and B (L and S rounded up to a
multiple of the recordings), a part of the study.

Target (issue 27): ``reproduce`` with SPHERE under 3 minutes on 2 cores, the sweep
(``bench_sweep.py``) included.

    python benchmarks/bench_sphere_study.py [--sphere PATH] [--runs 100] [--workers N]
        [--against REF] [--rounds 1]

The data folder: --sphere, else $GREENLOC_SPHERE, else <project root>/../shared/sphere.
"""

from __future__ import annotations

import argparse
import hashlib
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
from sphere_data import data_folder


def _child(sphere: Path, runs: int, workers: int | None, out: Path) -> None:
    """One study in this process (the build on ``sys.path``); one JSON line out."""
    import pandas as pd

    from greenloc.experiments.config import ValidationConfig
    from greenloc.experiments.runner import default_workers
    from greenloc.experiments.validation import (
        LEAVE_ONE_OUT,
        SEQUENTIAL,
        apply_scenario,
        balanced_config,
        load_study,
        run_validation_study,
        scenario_config,
    )

    n_workers = workers or default_workers()
    base = apply_scenario(ValidationConfig(runs=runs))
    with TreeMemory() as memory:
        start = time.perf_counter()
        configs = [scenario_config(name, base) for name in ("A", "B")]
        loaded = load_study(sphere, configs)
        configs += [balanced_config(name, base, len(loaded.data.sequences))
                    for name in (LEAVE_ONE_OUT, SEQUENTIAL)]
        records, _ = run_validation_study(sphere, out, configs, workers=n_workers,
                                          progress=False, log=lambda _line: None,
                                          compare_methods=("paper",))
        wall_s = time.perf_counter() - start
    digest = hashlib.sha256()
    # every records file: all scenarios', each's, and each's of the paper's method
    for path in sorted(out.rglob("records.parquet")):
        digest.update(path.relative_to(out).as_posix().encode())
        frame = pd.read_parquet(path)
        digest.update(pd.util.hash_pandas_object(frame, index=True).to_numpy().tobytes())
    print_child_result(wall_s, len(records), n_workers, digest.hexdigest()[:16], memory)


def _run(src: Path, sphere: Path, runs: int, workers: int | None,
         tmp: Path) -> dict[str, float]:
    """One study of the build at ``src`` in a fresh interpreter."""
    out = Path(tempfile.mkdtemp(dir=tmp, prefix="sphere-"))
    arguments = ["--sphere", str(sphere), "--runs", str(runs), "--out", str(out / "sphere")]
    arguments += ["--workers", str(workers)] if workers else []
    return run_child(__file__, src, arguments, "study")


def _line(name: str, r: dict[str, float]) -> str:
    return (f"{name:<9} {r['wall_s']:7.1f} s, {r['plays'] / r['wall_s']:6.0f} plays/s "
            f"(adaptive method's; the paper's as many again), {footprint(r)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", default=None)
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--against", default=None,
                        help="A git commit/branch/tag whose build runs the same study.")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    sphere = Path(data_folder(args.sphere))
    if args.child:
        _child(sphere, args.runs, args.workers, args.out)
        return 0
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        best = alternate(builds(args.against, tmp), args.rounds,
                         lambda src: _run(src, sphere, args.runs, args.workers, tmp), _line)
    this = best["this"]
    print(f"SPHERE study of reproduce: A and B {args.runs} runs, L and S rounded up, both "
          f"methods, {this['workers']:.0f} workers; best of {args.rounds} round(s)")
    for name, result in best.items():
        print(_line(name, result))
    return verdict_against(best, args.against)

if __name__ == "__main__":
    sys.exit(main())
