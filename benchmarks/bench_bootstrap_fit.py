"""How long the bootstrap's first fit takes (the thread ``greenloc serve`` runs it in
while the messages go on), on SPHERE's recordings streamed as one up to the play the
default rule ends the bootstrap at, with the numba cache as it is and empty.

Run: ``python benchmarks/bench_bootstrap_fit.py [--sphere DIR]``. It prints the plays
fitted and the fit's seconds in a thread, with the largest gap between the ticks of the
main thread meanwhile (the message loop's share of the interpreter), in a process whose
numba cache is the usual one, and in one with an empty cache (``NUMBA_CACHE_DIR`` a new
folder: every kernel compiled).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from greenloc.datasets.sphere import convert_sphere
from greenloc.home.deployment import read_deployment
from greenloc.localiser import FitSettings
from greenloc.localiser.bootstrap import (
    BootstrapEvidence,
    BootstrapRule,
    covered_locations,
    fit_sequences,
)
from greenloc.offline.fit import read_recordings
from greenloc.offline.run import bootstrap_plays
from sphere_data import data_folder


def fit_once(converted: Path) -> None:
    """Gather the evidence as the rule does, then time the fit (printed)."""
    dep = read_deployment(converted / "deployment.toml")
    recs = read_recordings(dep, sorted(p for p in converted.iterdir() if p.is_dir()),
                           labelled=False, what="recording")
    settings, rule = FitSettings(), BootstrapRule()
    covered = covered_locations(dep.oracle_info, dep.locations, settings)
    evidence = BootstrapEvidence(dep.n_locations, settings)
    for _ in bootstrap_plays(evidence, recs, dep):  # the plays up to the rule's end
        if rule.done(evidence.counts, covered, evidence.seconds):
            break
    sequences = evidence.sequences()
    worker = threading.Thread(target=fit_sequences, args=(
        sequences, dep.n_locations, settings, dep.coords_m, dep.ap_positions_m))
    start_s = last_s = time.perf_counter()
    worker.start()
    gap_s = 0.0
    while worker.is_alive():  # the message loop's stand-in: a tick every 10 ms
        time.sleep(0.01)
        now_s = time.perf_counter()
        gap_s, last_s = max(gap_s, now_s - last_s), now_s
    print(f"{evidence.plays} plays fitted in {time.perf_counter() - start_s:.1f} s in a "
          f"thread; the largest gap between the main thread's 10 ms ticks {gap_s:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", help="the SPHERE data folder")
    parser.add_argument("--fit", help=argparse.SUPPRESS)  # the child process: this folder
    args = parser.parse_args()
    if args.fit:
        fit_once(Path(args.fit))
        return
    with tempfile.TemporaryDirectory() as tmp:
        converted = Path(tmp) / "sphere"
        convert_sphere(data_folder(args.sphere), converted)
        for label, env in (("numba cache as it is", {}),
                           ("numba cache empty", {"NUMBA_CACHE_DIR": str(Path(tmp) / "nc")})):
            print(f"{label}: ", end="", flush=True)
            subprocess.run([sys.executable, __file__, "--fit", str(converted)], check=True,
                           env={**os.environ, **env})


if __name__ == "__main__":
    main()
