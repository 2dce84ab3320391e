"""Benchmark: the default SPHERE validation protocol on this machine.

Runs scenario A on its defaults (100 runs, three policies with the controller's
peers: each policy's duty cycle, always-on and always-off; 3 random training
sequences, 60 s plays of 1 s windows) into a temporary folder with the default
local process pool, and prints the wall time (data loading, the runs, the
report), plays per second and peak memory. The data are loaded and windowed
once, in the parent; the peers are fitted once per training set (as ``greenloc
validate`` does), and every run fits its Control model and shares its inference
across the policies.

Target: under 2 minutes.

    python benchmarks/bench_validate.py [--sphere PATH] [--runs 100] [--workers N]
        [--scenario A] [--no-report] [--no-duty-cycles]

The data folder: --sphere, else $GREENLOC_SPHERE, else <project root>/../shared/sphere.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from builds import max_rss_mb
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.runner import default_workers
from greenloc.experiments.validation import (
    load_validation_data,
    run_validations,
    scenario_config,
    validation_notes,
)
from sphere_data import data_folder

TARGET_S = 120.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", default=None)
    parser.add_argument("--runs", type=int, default=ValidationConfig.runs)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scenario", default="A")
    parser.add_argument("--no-report", action="store_true",
                        help="Time the runs only (no tables, figures or report).")
    parser.add_argument("--no-duty-cycles", action="store_true",
                        help="The policies alone, without the controller's peers.")
    args = parser.parse_args(argv)
    config = scenario_config(args.scenario, ValidationConfig(
        runs=args.runs, duty_cycles=not args.no_duty_cycles))
    workers = args.workers or default_workers()
    start = time.perf_counter()
    data = load_validation_data(data_folder(args.sphere))
    load_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        # as `greenloc validate` runs it: the peers fitted once per training set first
        records = run_validations([(config.scenario, config, Path(tmp) / "val")], data,
                                  workers=workers, progress=False,
                                  peers_dir=Path(tmp) / "val" / "peers")[0]
        runs_s = time.perf_counter() - t0
        report_s = 0.0
        if not args.no_report:
            from greenloc.reports import write_validation_report

            t1 = time.perf_counter()
            write_validation_report(records, Path(tmp) / "val", config=config.to_dict(),
                                    notes=validation_notes(records, data, [config]),
                                    workers=workers)
            report_s = time.perf_counter() - t1
    wall_s = time.perf_counter() - start
    parent_mb = max_rss_mb(resource.RUSAGE_SELF)
    child_mb = max_rss_mb(resource.RUSAGE_CHILDREN)
    controllers = records["policy"].nunique()
    rows = [
        ("protocol", f"scenario {config.scenario}, {config.runs} runs x {controllers} "
                     f"controllers ({len(config.policies)} policies"
                     + (", their duty cycles, always-on, always-off" if config.duty_cycles
                        else "") + f"), plays of {config.play_seconds:g} s"),
        ("workers", str(workers)),
        ("plays", f"{len(records)}"),
        ("data loading", f"{load_s:.1f} s (once)"),
        ("peers' fits and runs", f"{runs_s:.1f} s ({len(records) / runs_s:.0f} plays per "
                                 "second)"),
        ("report", f"{report_s:.1f} s" if not args.no_report else "skipped"),
        ("wall time", f"{wall_s:.1f} s (target < {TARGET_S:.0f} s: "
                      f"{'PASS' if wall_s < TARGET_S else 'FAIL'})"),
        ("peak memory", f"parent {parent_mb:.0f} MB, largest worker {child_mb:.0f} MB "
                        f"(ru_maxrss)"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    return 0 if wall_s < TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
