"""Benchmark: greenloc's GaussianHMM.predict_proba against hmmlearn's, same model and data.

Run from the project root::

    python benchmarks/bench_hmm.py            # everything, including a cold compile
    python benchmarks/bench_hmm.py --quick    # skip the cold-compile measurement

For each case, greenloc runs one batched call on (B, T, M) and hmmlearn one call per
sequence (it has no batch axis), the two taking turns repeat by repeat, three calls in a
row each. The table gives the least time of a call of each (on a shared virtual machine
a whole run can be slowed by half: the least is the one other work disturbed least),
the ratio
hmmlearn / greenloc, the largest difference
between the two posteriors (PASS when <= 1e-8), and the tracemalloc peak of one call
of each. tracemalloc sees NumPy allocations (inputs, outputs, hmmlearn's work arrays)
but not the scratch that the numba kernels allocate internally, which is printed
separately.

The hearing model (``missing="hear"``: a missing reading is evidence) is then timed
against today's (``missing="ignore"``) on the same model and the same data, with a
share of readings missing drawn from the hearing probabilities, the two calls
alternated repeat by repeat so that both see the same load; the ratio hear / ignore
of the per-window cost is checked against its target (<= 1.3).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from greenloc import GaussianHMM

TOLERANCE = 1e-8
TARGET_RATIO = 40.0
"""greenloc's batched predict_proba over hmmlearn's, at least (issue 27; the hearing
model's too, by its cost over today's)."""
HEARING_TARGET = 1.3
"""The hearing model's per-window cost over today's, at most."""


@dataclass(frozen=True)
class Case:
    name: str
    n_batch: int
    n_steps: int
    n_states: int
    n_aps: int
    target: float | None = None


CASES = [
    Case("B=100 T=100 N=30 M=8", 100, 100, 30, 8, TARGET_RATIO),
    Case("SPHERE scale B=20 T=2000 N=9 M=4", 20, 2000, 9, 4),
]


def make_model(n_states: int, n_aps: int, seed: int) -> GaussianHMM:
    """A plausible building: sticky rooms, RSS means -90..-40 dBm, stds 2..6 dB."""
    rng = np.random.default_rng(seed)
    trans = rng.random((n_states, n_states)) + np.eye(n_states) * n_states
    trans /= trans.sum(axis=1, keepdims=True)
    start = np.full(n_states, 1.0 / n_states)
    return GaussianHMM.from_params(start, trans, rng.uniform(-90.0, -40.0, (n_states, n_aps)),
                                   rng.uniform(2.0, 6.0, (n_states, n_aps)))


def hmmlearn_twin(model: GaussianHMM):  # type: ignore[no-untyped-def]
    from hmmlearn import hmm

    twin = hmm.GaussianHMM(n_components=model.n_states, covariance_type="diag",
                           init_params="", params="")
    twin.n_features = model.n_aps
    twin.startprob_ = model.startprob_.copy()
    twin.transmat_ = model.transmat_.copy()
    twin.means_ = model.means_.copy()
    twin.covars_ = model.stds_**2
    return twin


def alternated_least(fns: Sequence[Callable[[], object]], repeats: int,
                     run: int = 3) -> list[float]:
    """The least seconds of a call of each of ``fns`` (the one other work disturbed
    least), taking turns repeat by repeat so that all see the same load, ``run`` calls in
    a row each (the first call after another's can find OpenBLAS's threads still spinning
    on both cores)."""
    for fn in fns:
        fn()  # warm-up (compiles or loads the numba cache on the first greenloc call)
    least = [math.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            for _ in range(run):
                t0 = time.perf_counter()
                fn()
                least[i] = min(least[i], time.perf_counter() - t0)
    return least


def peak_bytes(fn: Callable[[], object]) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


_FIRST_CALL = """
import json, time
t0 = time.perf_counter()
import numpy as np
from greenloc import GaussianHMM
t1 = time.perf_counter()
rng = np.random.default_rng(0)
n = 5
trans = rng.random((n, n)) + 1.0
trans /= trans.sum(axis=1, keepdims=True)
model = GaussianHMM.from_params(np.full(n, 1 / n), trans, rng.uniform(-90, -40, (n, 3)),
                                rng.uniform(2, 6, (n, 3)))
X = model.sample(50, rng=1)[0]
t2 = time.perf_counter()
model.predict_proba(X)
t3 = time.perf_counter()
model.predict_proba(X)
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first": t3 - t2, "second": t4 - t3}))
"""


def first_call(cold: bool) -> dict[str, float]:
    """Import and first predict_proba in a fresh interpreter (cold: empty numba cache)."""
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache_dir:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache_dir
        out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, check=True,
                             capture_output=True, text=True).stdout
    result: dict[str, float] = json.loads(out.strip().splitlines()[-1])
    return result


@dataclass(frozen=True)
class Result:
    case: Case
    ours: float  # seconds, least of the repeats
    theirs: float
    diff: float  # max |posterior difference|
    peak_ours: int  # bytes, tracemalloc
    peak_theirs: int
    scratch: int  # bytes allocated inside the kernels (not traced)

    @property
    def ratio(self) -> float:
        return self.theirs / self.ours


def run_case(case: Case, repeats: int, seed: int) -> Result:
    import numba

    model = make_model(case.n_states, case.n_aps, seed)
    twin = hmmlearn_twin(model)
    X = np.stack([model.sample(case.n_steps, rng=seed + 1 + b)[0] for b in range(case.n_batch)])

    def ours() -> np.ndarray:
        return model.predict_proba(X)

    def theirs() -> np.ndarray:
        return np.stack([twin.predict_proba(x) for x in X])

    t_ours, t_theirs = alternated_least((ours, theirs), repeats)
    diff = float(np.max(np.abs(ours() - theirs())))
    # emission terms and scaled emissions: two (T, N) arrays per running sequence
    scratch = 2 * min(numba.get_num_threads(), case.n_batch) * case.n_steps * case.n_states * 8
    return Result(case, t_ours, t_theirs, diff, peak_bytes(ours), peak_bytes(theirs), scratch)


@dataclass(frozen=True)
class HearingResult:
    case: Case
    ignore: float  # seconds per window, median
    hear: float
    missing: float  # share of readings missing

    @property
    def ratio(self) -> float:
        return self.hear / self.ignore


def run_hearing(case: Case, repeats: int, seed: int) -> HearingResult:
    """Per-window cost of predict_proba with and without hearing, same model and data."""
    model = make_model(case.n_states, case.n_aps, seed)
    rng = np.random.default_rng(seed + 7)
    hearing = model.with_params(hearprob=rng.uniform(0.3, 0.95, model.means_.shape))
    X = np.stack([hearing.sample(case.n_steps, rng=seed + 1 + b)[0]
                  for b in range(case.n_batch)])
    hearing.predict_proba(X)
    model.predict_proba(X)
    t_ignore, t_hear = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.predict_proba(X)
        t1 = time.perf_counter()
        hearing.predict_proba(X)
        t2 = time.perf_counter()
        t_ignore.append(t1 - t0)
        t_hear.append(t2 - t1)
    windows = case.n_batch * case.n_steps
    return HearingResult(case, statistics.median(t_ignore) / windows,
                         statistics.median(t_hear) / windows, float(np.isnan(X).mean()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--seed", type=int, default=2018)
    parser.add_argument("--quick", action="store_true", help="skip the cold-compile timing")
    args = parser.parse_args()

    import hmmlearn
    import numba

    print(f"greenloc GaussianHMM vs hmmlearn {hmmlearn.__version__} | numba {numba.__version__}"
          f" ({numba.get_num_threads()} threads) | numpy {np.__version__} | "
          f"{os.cpu_count()} CPUs | load average {os.getloadavg()[0]:.2f} | "
          f"least of {args.repeats} alternated repeats")
    first_call(cold=False)  # makes sure the on-disk numba cache is there and current
    warm = first_call(cold=False)
    print(f"fresh process, numba cache on disk: import {warm['import']:.2f} s, first "
          f"predict_proba {warm['first']:.2f} s (cache load), second {warm['second'] * 1e3:.2f} ms")
    if not args.quick:
        cold = first_call(cold=True)
        print(f"fresh process, empty numba cache: first predict_proba {cold['first']:.1f} s "
              "(compile)")
    print()
    header = (f"{'case':34s} {'greenloc':>10s} {'hmmlearn':>10s} {'ratio':>7s} "
              f"{'max |diff|':>11s} {'check':>5s} {'peak ours':>10s} {'peak hmml':>10s}")
    print(header)
    print("-" * len(header))
    results = [run_case(case, args.repeats, args.seed) for case in CASES]
    for r in results:
        check = "PASS" if r.diff <= TOLERANCE else "FAIL"
        print(f"{r.case.name:34s} {r.ours * 1e3:8.2f}ms {r.theirs * 1e3:8.1f}ms "
              f"{r.ratio:6.1f}x {r.diff:11.2e} {check:>5s} "
              f"{r.peak_ours / 2**20:8.2f}MB {r.peak_theirs / 2**20:8.2f}MB")
    print()
    for r in results:
        print(f"{r.case.name}: numba kernel scratch not seen by tracemalloc ~ "
              f"{r.scratch / 2**20:.2f} MB (two (T, N) arrays per running sequence)")
        if r.case.target is not None:
            met = "MET" if r.ratio >= r.case.target else "NOT MET"
            print(f"{r.case.name}: target ratio >= {r.case.target:.0f}x {met} ({r.ratio:.1f}x)")
    print()
    print(f"hearing model (missing=\"hear\") against today's (missing=\"ignore\"), "
          f"predict_proba, same data, median of {3 * args.repeats} alternated repeats")
    header = (f"{'case':34s} {'missing':>8s} {'ignore/win':>11s} {'hear/win':>10s} "
              f"{'ratio':>7s} {'target':>8s}")
    print(header)
    print("-" * len(header))
    hearing = [run_hearing(case, 3 * args.repeats, args.seed) for case in CASES]
    for h in hearing:
        met = "MET" if h.ratio <= HEARING_TARGET else "NOT MET"
        print(f"{h.case.name:34s} {h.missing:7.0%} {h.ignore * 1e9:9.0f}ns "
              f"{h.hear * 1e9:8.0f}ns {h.ratio:6.2f}x {'<= ' + str(HEARING_TARGET):>6s} {met}")
    for r, h in zip(results, hearing, strict=True):
        if r.case.target is not None:
            hear_ratio = r.ratio / h.ratio
            met = "MET" if hear_ratio >= r.case.target else "NOT MET"
            print(f"{r.case.name}: the hearing model about {hear_ratio:.1f}x hmmlearn (the "
                  f"ratio over the hearing cost): target >= {r.case.target:.0f}x {met}")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (timings are unreliable when "
          "other work shares the CPUs)")
    return 0 if all(r.diff <= TOLERANCE for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
