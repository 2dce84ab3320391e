"""How long the bootstrap's rule keeps the oracles on over SPHERE's recordings streamed
as one home (00001 to 00008, as ``greenloc run --bootstrap`` and ``greenloc serve``
without ``--model`` count them), and which rooms hold it.

Run: ``python benchmarks/bench_bootstrap.py [--sphere DIR] [--windows N ...]``. For each
minimum it prints when each location reached its windows (seconds of plays; ``never``
when the eight recordings do not give them), the room that ended the bootstrap and the
bootstrap's length; then the evidence per location over the whole stream.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from greenloc.datasets.sphere import convert_sphere
from greenloc.home.deployment import read_deployment
from greenloc.home.stream import cut_plays
from greenloc.localiser import FitSettings
from greenloc.localiser.bootstrap import (
    HARD_COVERED,
    BootstrapEvidence,
    BootstrapRule,
    covered_locations,
)
from greenloc.offline.fit import read_recordings
from greenloc.offline.run import bootstrap_plays
from sphere_data import data_folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", help="the SPHERE data folder")
    parser.add_argument("--windows", type=int, nargs="*", default=[10, 30, 60, 120])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        converted = Path(tmp) / "sphere"
        convert_sphere(data_folder(args.sphere), converted)
        dep = read_deployment(converted / "deployment.toml")
        recs = read_recordings(dep, sorted(p for p in converted.iterdir() if p.is_dir()),
                               labelled=False, what="recording")
    settings = FitSettings()
    covered = covered_locations(dep.oracle_info, dep.locations, settings)
    kinds = {n: "camera" if c == HARD_COVERED else "PIR only"
             for n, c in zip(dep.locations, covered, strict=True)}
    play_s = dep.timing.play_seconds
    stream_s = sum(len(cut_plays(r.n_windows, dep.timing.play_windows)) for r in recs) * play_s
    print(f"SPHERE streamed as one: {len(recs)} recordings, {stream_s:.0f} s of plays")
    for n in args.windows:
        rule = BootstrapRule(min_windows=n, max_seconds=90 * 86_400.0)
        need = rule.required(covered)
        evidence = BootstrapEvidence(dep.n_locations, settings)
        reached: dict[str, float] = {}
        ended = None
        for _ in bootstrap_plays(evidence, recs, dep):
            for name, count, k in zip(dep.locations, evidence.counts, need, strict=True):
                if count >= k and name not in reached:
                    reached[name] = evidence.seconds
            if ended is None and rule.done(evidence.counts, covered, evidence.seconds):
                ended = evidence.seconds
        print(f"\nmin_windows {n} (PIR-only rooms {rule.weak_windows}):")
        for name, k in zip(dep.locations, need, strict=True):
            at = reached.get(name)
            print(f"  {name:8s} {kinds[name]:8s} needs {k:4d}: "
                  f"{'never' if at is None else f'{at:6.0f} s'}")
        if ended is None:
            print("  the bootstrap does not end within the stream")
        else:
            last = max(reached, key=lambda k: reached[k] if reached[k] <= ended else -1)
            print(f"  the bootstrap ends after {ended:.0f} s ({ended / 3600:.2f} h), "
                  f"held by {last}")
    total = dict(zip(dep.locations, evidence.counts.tolist(), strict=True))
    print(f"\nevidence windows over the whole stream: {total}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
