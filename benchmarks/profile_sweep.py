"""Where the simulation sweep's time goes: one worker, a slice of the default grid.

Runs ``run_simulation`` in this process (``workers=1``) on the default grid with
``--layouts`` layouts (default 1: 36 000 plays), first once without a profiler (the
real plays per second of one core, the kernels compiled beforehand by a two-play run),
then under ``cProfile``, and prints the share of the profiled time spent in each part
of a play: the HMM's forward-backward kernel, the rest of the inference (input
checks, batching, emission tables), the update method, the agent, the simulator's
observations, the environment's own bookkeeping, and the scoring of the records.
``cProfile`` slows Python code more than the compiled kernel, so the Python parts'
shares are upper bounds.

    python benchmarks/profile_sweep.py [--layouts 1] [--top 0]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

from greenloc.experiments.config import SimulationConfig
from greenloc.experiments.simulation import run_simulation

FULL_LAYOUTS = SimulationConfig.layouts
"""Layouts of the default grid (the full sweep)."""

PARTS: tuple[tuple[str, str, str], ...] = (
    # (label, file suffix, function): cumulative time of that function
    ("inference: forward-backward kernel (numba)", "hmm/_kernels.py", "forward_backward_serial"),
    ("inference: all (GaussianHMM.score_samples)", "hmm/model.py", "score_samples"),
    ("update method (PaperUpdate.update)", "reestimate/paper.py", "update"),
    ("agent (Controller.next_action)", "controller/policy.py", "next_action"),
    ("simulator's observations (play)", "sim/deployment.py", "play"),
    ("environment step, all (SensingEnv.step)", "envs/sensing.py", "step"),
    ("one Algorithm-1 step (sensing_step)", "controller/step.py", "sensing_step"),
    ("scoring the records (score_episode)", "experiments/evaluation.py", "score_episode"),
    ("the episodes (run_episode)", "experiments/adaptive.py", "run_episode"),
)


def _cumulative(stats: pstats.Stats, suffix: str, name: str) -> float:
    """Cumulative seconds of the functions ``name`` in files ending with ``suffix``."""
    table = stats.stats  # type: ignore[attr-defined]
    return sum(v[3] for (path, _line, func), v in table.items()
               if func == name and path.endswith(suffix))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=1)
    parser.add_argument("--top", type=int, default=0,
                        help="Also print the N functions of most own time.")
    args = parser.parse_args(argv)
    config = SimulationConfig(layouts=args.layouts)
    with tempfile.TemporaryDirectory() as tmp:
        run_simulation(SimulationConfig(layouts=1, plays=2), Path(tmp) / "warm", workers=1,
                       progress=False)  # the kernels compiled (or loaded) first
        start = time.perf_counter()
        records = run_simulation(config, Path(tmp) / "plain", workers=1, progress=False)
        plain_s = time.perf_counter() - start
        profile = cProfile.Profile()
        profile.enable()
        run_simulation(config, Path(tmp) / "profiled", workers=1, progress=False)
        profile.disable()
    stats = pstats.Stats(profile)
    total = stats.total_tt  # type: ignore[attr-defined]
    print(f"{len(records)} plays ({config.layouts} layout(s) of the default grid), one "
          f"worker: {plain_s:.1f} s, {len(records) / plain_s:.0f} plays/s "
          f"({plain_s / len(records) * 1e3:.3f} ms a play); under cProfile {total:.1f} s")
    for label, suffix, name in PARTS:
        seconds = _cumulative(stats, suffix, name)
        print(f"  {label:<48} {seconds:7.2f} s  {100 * seconds / total:5.1f} %")
    # the compiled kernel runs at its own speed under cProfile: its share is real time
    kernel_s = _cumulative(stats, *PARTS[0][1:]) * FULL_LAYOUTS / config.layouts
    print(f"the kernel alone over the full grid ({FULL_LAYOUTS} layouts): {kernel_s:.0f} "
          f"core-seconds, {kernel_s / 2:.0f} s on two cores; the whole at this rate: "
          f"{plain_s * FULL_LAYOUTS / config.layouts / 2:.0f} s on two cores")
    if args.top:
        stats.sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
