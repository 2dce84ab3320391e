"""How right the bootstrap's live estimate is before any model (``greenloc serve``
without ``--model``): :class:`greenloc.localiser.prior.PriorFilter` window by window
over labelled recordings, scored on their labelled windows, split by its source (a
camera's room, ``oracle``, or the prior's, ``prior``), beside variants.

Run: ``python benchmarks/bench_prior.py [--sphere DIR]``. Over SPHERE's eight
recordings (no AP positions in the release: the path loss cannot be used) and the
example's three (``greenloc example``; APs with positions) it prints the room accuracy of

* ``default``: the weak sensors' table of ``WEAK_HIT_PROB`` (0.95), the moves, the path
  loss where APs have positions;
* ``weak p``: the weak table of hit probability p;
* ``no weak sensors``: the moves and the path loss alone;
* ``no AP positions``: the weak sensors and the moves alone;
* ``last room``: no filter, the last room a camera or a motion sensor reported;
* ``strongest AP``: the location nearest the AP heard loudest (APs with positions).
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from greenloc.datasets.sphere import convert_sphere
from greenloc.home.deployment import Deployment, read_deployment
from greenloc.home.example import copy_example
from greenloc.home.recording import Recording
from greenloc.localiser.prior import WEAK_HIT_PROB, PriorFilter
from greenloc.observations import NO_LABEL, symmetric_weak_table
from greenloc.offline.fit import read_recordings
from sphere_data import data_folder

Estimator = Callable[[Recording], tuple[NDArray[np.int64], NDArray[np.bool_]]]
"""A recording -> each window's location and whether an oracle gave it."""


def prior_estimator(dep: Deployment, hit_prob: float | None, positions: bool) -> Estimator:
    table = None if hit_prob is None else symmetric_weak_table(dep.n_locations, hit_prob)
    aps = dep.ap_positions_m if positions else [None] * len(dep.ap_names)

    def run(rec: Recording) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        prior = PriorFilter(dep.coords_m, aps, dep.timing.window_seconds, table)
        hard, weak = rec.hard_states(), rec.weak_states()
        out = [prior.step(rec.rss_dbm[t], int(weak[t]), int(hard[t]))
               for t in range(rec.n_windows)]
        return (np.array([o[0] for o in out], dtype=np.int64),
                np.array([o[3] == "oracle" for o in out]))
    return run


def last_room(rec: Recording) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    hard, weak = rec.hard_states(), rec.weak_states()
    seen = np.where(hard != NO_LABEL, hard, weak)
    out, last = np.zeros(rec.n_windows, dtype=np.int64), 0
    for t, s in enumerate(seen):
        last = int(s) if s != NO_LABEL else last
        out[t] = last
    return out, hard != NO_LABEL


def strongest_ap(dep: Deployment) -> Estimator | None:
    positions = [p for p in dep.ap_positions_m if p is not None]
    if len(positions) != len(dep.ap_names):
        return None
    dist = np.linalg.norm(np.asarray(dep.coords_m)[:, None, :] -
                          np.asarray(positions)[None, :, :], axis=2)
    nearest = np.argmin(dist, axis=0)  # per AP, the location nearest it

    def run(rec: Recording) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        hard = rec.hard_states()
        loudest = np.argmax(np.nan_to_num(rec.rss_dbm, nan=-np.inf), axis=1)
        heard = ~np.isnan(rec.rss_dbm).all(axis=1)
        guess = np.where(heard, nearest[loudest], 0)
        return np.where(hard != NO_LABEL, hard, guess), hard != NO_LABEL
    return run


def score(recs: list[Recording], estimate: Estimator) -> str:
    ok = {True: 0, False: 0}
    n = {True: 0, False: 0}
    for rec in recs:
        loc, oracle = estimate(rec)
        labelled = rec.labels != NO_LABEL
        for src in (True, False):
            sel = labelled & (oracle == src)
            ok[src] += int((loc[sel] == rec.labels[sel]).sum())
            n[src] += int(sel.sum())
    total = (ok[True] + ok[False]) / max(n[True] + n[False], 1)
    return (f"{100 * total:5.1f} %  (oracle {100 * ok[True] / max(n[True], 1):5.1f} % of "
            f"{n[True]}, prior {100 * ok[False] / max(n[False], 1):5.1f} % of {n[False]})")


def report(name: str, dep: Deployment, recs: list[Recording]) -> None:
    print(f"\n{name}: {len(recs)} recordings, {sum(r.n_windows for r in recs)} windows")
    variants: list[tuple[str, Estimator | None]] = [
        ("default", prior_estimator(dep, WEAK_HIT_PROB, True)),
        *((f"weak {p}", prior_estimator(dep, p, True)) for p in (0.6, 0.8)),
        ("no weak sensors", prior_estimator(dep, None, True)),
        ("no AP positions", prior_estimator(dep, WEAK_HIT_PROB, False)),
        ("last room", last_room), ("strongest AP", strongest_ap(dep))]
    for label, estimate in variants:
        print(f"  {label:16s} "
              f"{'n/a (an AP without position)' if estimate is None else score(recs, estimate)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", help="the SPHERE data folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        converted = Path(tmp) / "sphere"
        convert_sphere(data_folder(args.sphere), converted)
        dep = read_deployment(converted / "deployment.toml")
        report("SPHERE", dep, read_recordings(dep, sorted(p for p in converted.iterdir()
                                                          if p.is_dir()), what="recording"))
        example = copy_example(Path(tmp) / "ex")
        dep = read_deployment(example / "deployment.toml")
        report("example", dep, read_recordings(dep, [example / n for n in
                                                     ("train-1", "train-2", "stream")],
                                               what="recording"))


if __name__ == "__main__":
    main()
