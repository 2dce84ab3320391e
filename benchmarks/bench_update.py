"""Benchmark: the cost of one S1 play's update, the default method against a reference.

Fits a Control model on three SPHERE recordings, cuts the others into the validation's
plays (60 s of 1 s windows, cameras and PIRs as the validation gives them) and times
the adaptive update over the whole stream with the oracles on in every play, once with
the update method's defaults and once with the reference options (by default those of
the build before issue 23: ``play_mass_cap = 100``, ``weak_weight = 1``, no forgetting,
``new_ap_readings = 60``), in
alternation, ``--repeats`` times each. Printed: the least time per play of each (the
repeat least disturbed by other work) and their ratio (the target: within 1.5x),
measured in the same run.

    python benchmarks/bench_update.py [--sphere PATH] [--repeats 9]
        [--reference 'play_mass_cap=100,weak_weight=1,forget=1,new_ap_readings=60']

The data folder: --sphere, else $GREENLOC_SPHERE, else <project root>/../shared/sphere.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.validation import fit_train, load_validation_data
from greenloc.hmm import GaussianHMM
from greenloc.home.stream import SequenceStream
from greenloc.observations import Play
from greenloc.reestimate import PlayEvidence, make_update_method
from sphere_data import data_folder

TARGET_RATIO = 1.5
REFERENCE = "play_mass_cap=100,weak_weight=1,forget=1,new_ap_readings=60"
"""The adaptive update's defaults before issue 23."""


def _options(text: str) -> dict[str, Any]:
    """``key=value,...`` as method options (numbers, true/false)."""
    options: dict[str, Any] = {}
    for item in filter(None, text.split(",")):
        key, _, value = item.partition("=")
        lowered = value.strip().lower()
        options[key.strip()] = lowered == "true" if lowered in ("true", "false") \
            else float(value)
    return options


def _stream_time(model: GaussianHMM, plays: list[Play], options: dict[str, Any]) -> float:
    """Seconds per play of the update over ``plays``, each learned in turn."""
    method = make_update_method("adaptive", **options)
    start = time.perf_counter()
    for play in plays:
        model = method.update(model, PlayEvidence(play.rss_dbm, play.oracle_states,
                                                  play.weak_loglik))
    return (time.perf_counter() - start) / len(plays)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sphere", default=None)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--reference", default=REFERENCE)
    args = parser.parse_args(argv)
    config = ValidationConfig()
    data = load_validation_data(data_folder(args.sphere))
    train, test = data.sequences[:3], data.sequences[3:]
    start = fit_train(train, len(data.locations), config)
    stream = SequenceStream(test, config.play_windows, data.coords_m,
                            weak_table=start.weak_table)
    plays = [stream.play(i) for i in range(stream.n_plays)]
    reference = _options(args.reference)
    _stream_time(start.model, plays[:3], {})  # compile the kernels before timing
    default_s, reference_s = [], []
    for _ in range(args.repeats):
        default_s.append(_stream_time(start.model, plays, {}))
        reference_s.append(_stream_time(start.model, plays, reference))
    new, old = min(default_s), min(reference_s)
    ratio = new / old
    rows = [("plays", f"{len(plays)} (recordings {', '.join(s.name for s in test)}), "
                      f"{args.repeats} repeats"),
            ("default update", f"{1e3 * new:.2f} ms per play"),
            ("reference update", f"{1e3 * old:.2f} ms per play ({args.reference})"),
            ("ratio", f"{ratio:.2f}x (target <= {TARGET_RATIO:g}x: "
                      f"{'PASS' if ratio <= TARGET_RATIO else 'FAIL'})")]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    return 0 if ratio <= TARGET_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
