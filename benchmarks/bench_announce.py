"""How long a real wearable waits to be announced to Home Assistant under ``[live]``'s
announcement rule: SPHERE's eight shared recordings, each RSS reading as ``greenloc
replay`` sends it (one message per access point that heard a packet), a wait measured
from every whole second of each recording (the wearable first seen then, or back after
being forgotten) until the rule holds.

    python benchmarks/bench_announce.py [--sphere DATA] [--seconds 5]

Prints the readings per second and, per rule, the median, 95th and 99th percentile and
longest wait.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from sphere_data import data_folder

RULES = ((2, None), (None, 3), (2, 3), (2, 5))
"""(access points, readings in all) within the span; None: that part not used."""


def readings(recording: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The time and access point of each reading of a SPHERE recording."""
    df = pd.read_csv(recording / "acceleration.csv")
    aps = [c for c in df.columns if c.endswith("_AP")]
    heard = df[aps].notna().to_numpy()
    rows, ap = np.nonzero(heard)
    return df["t"].to_numpy()[rows], ap.astype(np.int64)


def waits(t: NDArray[np.float64], ap: NDArray[np.int64], nodes: int | None,
          total: int | None, span_s: float) -> list[float]:
    """From each whole second (the last minute left out), seconds until the rule holds."""
    out: list[float] = []
    for start in np.arange(t[0], t[-1] - 60.0, 1.0):
        lo = int(np.searchsorted(t, start))
        for i in range(lo, len(t)):
            j = max(lo, int(np.searchsorted(t, t[i] - span_s, side="right")))
            if (total is not None and i + 1 - j >= total) or \
                    (nodes is not None and len(set(ap[j:i + 1].tolist())) >= nodes):
                out.append(float(t[i] - start))
                break
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sphere", default=None, help="SPHERE data folder")
    parser.add_argument("--seconds", type=float, default=5.0, help="announce_seconds")
    args = parser.parse_args()
    root = data_folder(args.sphere) / "train"
    data = [readings(r) for r in sorted(p for p in root.iterdir() if p.is_dir())]
    rates = [len(t) / (t[-1] - t[0]) for t, _ in data]
    print(f"{len(data)} recordings, readings per second {min(rates):.1f}-{max(rates):.1f}")
    print("| announce_nodes | announce_readings | median s | p95 s | p99 s | max s |")
    print("|---|---|---|---|---|---|")
    for nodes, total in RULES:
        w = [x for t, ap in data for x in waits(t, ap, nodes, total, args.seconds)]
        print(f"| {nodes or 'off'} | {total or 'off'} | {np.median(w):.1f} | "
              f"{np.percentile(w, 95):.1f} | {np.percentile(w, 99):.1f} | {max(w):.1f} |")


if __name__ == "__main__":
    main()
