"""Play records with every column of greenloc.records, for the plots tests.

``sim_play`` and ``val_play`` give one play's row with neutral values for the
columns a test does not care about; the tests set the ones they check.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from greenloc.records import (
    ACCURACY_COLUMNS,
    PEER_COLUMNS,
    ROOM_KIND_COLUMNS,
    ROOM_KINDS,
    SIMULATION,
    VALIDATION,
)


def _play(mode: str) -> dict[str, Any]:
    on = mode == "S1"
    return {
        "play": 0, "mode": mode, "action": 0 if on else 1, "error_t": 0.0, "boost": 1.0,
        "reward": 0.0, "oracles_on": on, "oracle_seconds": 0.0, "n_oracle_labels": 0,
        "err_underlying_m": math.nan, "err_control_m": math.nan, "err_reinforced_m": math.nan,
        "err_reinforced_rss_m": math.nan, "play_seconds": math.nan, "energy_j": math.nan,
        "energy_always_on_j": math.nan, "energy_rss_only_j": math.nan,
    }


def sim_play(mode: str = "S2", **values: Any) -> dict[str, Any]:
    """A simulation play: 5 APs, 10 cells, full coverage, greedy, layout 0, then ``values``."""
    row = {"n_aps": 5, "n_cells": 10, "coverage": 1.0, "policy": "greedy", "layout": 0,
           **_play(mode)}
    row.update(values)
    return row


def val_play(mode: str = "S2", **values: Any) -> dict[str, Any]:
    """A validation play: scenario A, run 0, greedy, the first recording of the stream
    (position 0), no window counted by room kind, then ``values``."""
    row = {"scenario": "A", "run": 0, "policy": "greedy", **_play(mode), "fraction": 1.0,
           "sequence": "s01", "position": 0, "n_windows": 60, "n_labelled": 60,
           "train_sequences": "s02",
           **{c.name: math.nan for c in (*ACCURACY_COLUMNS, *ROOM_KIND_COLUMNS, *PEER_COLUMNS)},
           **{f"n_labelled_{kind}": 0 for kind in ROOM_KINDS}}
    row.update(values)
    return row


def sim_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Simulation records with exactly the schema's columns."""
    return SIMULATION.frame(rows)


def val_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Validation records with exactly the schema's columns."""
    return VALIDATION.frame(rows)
