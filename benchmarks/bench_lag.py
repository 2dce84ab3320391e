"""Benchmark: accuracy against delay of the live estimate on SPHERE, and the cost of a lag.

Prints the table of :func:`greenloc.experiments.lag.lag_study` (each recording left out
in turn, the Control fitted on the others as ``greenloc validate`` fits it, every play
one stretch as in ``greenloc serve``): the filtered estimate, each fixed lag and the
play's smoothed estimate, pooled over the labelled windows and per recording. Then the
seconds per window of ``FixedLagSmoother.step`` at each lag against
``ForwardFilter.step``, measured in the same run on the same windows (every
recording's plays through the Control fitted on all but the first recording), in
alternation, ``--repeats`` times; the least CPU time of each is printed.

    python benchmarks/bench_lag.py [--sphere PATH] [--lags 0,2,5,10] [--repeats 5]

The data folder: --sphere, else $GREENLOC_SPHERE, else <project root>/../shared/sphere.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np

from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.lag import LAGS, estimate_name, lag_markdown, lag_study
from greenloc.experiments.validation import fit_train, load_validation_data
from greenloc.hmm import FixedLagSmoother, ForwardFilter, GaussianHMM
from greenloc.home.stream import SequenceStream
from sphere_data import data_folder


def _filter_pass(model: GaussianHMM) -> Callable[[list[np.ndarray]], None]:
    filt = ForwardFilter(model)

    def run(plays: list[np.ndarray]) -> None:
        for rss in plays:
            filt.reset()
            for x in rss:
                filt.step(x)
    return run


def _smoother_pass(model: GaussianHMM, lag: int) -> Callable[[list[np.ndarray]], None]:
    smoother = FixedLagSmoother(model, lag)

    def run(plays: list[np.ndarray]) -> None:
        for rss in plays:
            for x in rss:
                smoother.step(x)
            smoother.flush()
    return run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", default=None)
    parser.add_argument("--lags", default=",".join(map(str, LAGS)))
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    lags = [int(v) for v in args.lags.split(",")]
    config = ValidationConfig()
    data = load_validation_data(data_folder(args.sphere))
    start = time.perf_counter()
    study = lag_study(data, config, lags)
    study_s = time.perf_counter() - start
    print(f"SPHERE, {len(data.names)} recordings left out in turn, plays of "
          f"{config.play_windows} windows of {config.window_seconds:g} s "
          f"({study_s:.1f} s):\n")
    print(lag_markdown(study))

    model = fit_train(data.sequences[1:], len(data.locations), config).model
    stream = SequenceStream(data.sequences, config.play_windows, data.coords_m)
    plays = [stream.play(i).rss_dbm for i in range(stream.n_plays)]
    n_windows = sum(p.shape[0] for p in plays)
    passes = {"filter": _filter_pass(model),
              **{estimate_name(lag) if lag else "lag 0": _smoother_pass(model, lag)
                 for lag in lags}}
    best = dict.fromkeys(passes, np.inf)
    for _ in range(args.repeats):
        for name, run in passes.items():
            began = time.process_time()  # CPU time: less moved by other work on the machine
            run(plays)
            best[name] = min(best[name], time.process_time() - began)
    print(f"CPU time per window ({n_windows} windows, {model.n_states} locations, "
          f"{model.n_aps} APs, least of {args.repeats} repeats):\n")
    print("| estimate | us per window | against the filter |\n|---|---:|---:|")
    for name, seconds in best.items():
        print(f"| {name} | {1e6 * seconds / n_windows:.1f} | "
              f"{seconds / best['filter']:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
