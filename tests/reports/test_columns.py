"""The record columns the plots read: checks against greenloc.records, units."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.records import SIMULATION, VALIDATION
from greenloc.reports import columns


def test_required_columns_are_in_the_schemas() -> None:
    for names in (columns.SIM_REQUIRED, columns.ENERGY):
        assert set(names) <= set(SIMULATION.names)
    for names in (columns.VAL_REQUIRED, columns.ENERGY, (columns.UNDERLYING,)):
        assert set(names) <= set(VALIDATION.names)


def test_check_records() -> None:
    frame = pd.DataFrame({"play": [1], "mode": ["S1"]})
    assert columns.check_records(frame, SIMULATION, ["play"]) is frame
    with pytest.raises(GreenlocError,
                       match=r"simulation records lack column\(s\) layout, coverage; "
                             r"they have play, mode"):
        columns.check_records(frame, SIMULATION, ["play", "layout", "coverage"])
    with pytest.raises(GreenlocError, match="validation records are empty"):
        columns.check_records(frame.iloc[:0], VALIDATION, ["play"])
    with pytest.raises(GreenlocError, match="DataFrame"):
        columns.check_records({"play": [1]}, SIMULATION, ["play"])
    with pytest.raises(GreenlocError, match="no column"):
        columns.check_records(frame, SIMULATION, ["fraction"])  # a validation column


def test_unusable() -> None:
    frame = pd.DataFrame({"a": [1.0, math.nan], "b": [math.nan, math.nan]})
    assert columns.unusable(frame, ["a"], complete=False) is None
    assert "1 of 2 plays lack" in str(columns.unusable(frame, ["a"], complete=True))
    assert "b hold no values" in str(columns.unusable(frame, ["a", "b"], complete=False))
    assert "no column(s) c" in str(columns.unusable(frame, ["a", "c"], complete=False))


def test_units() -> None:
    assert columns.with_unit("Distance error", "err_control_m") == "Distance error (m)"
    assert columns.with_unit("Energy", "energy_always_on_j") == "Energy (J)"
    assert columns.with_unit("Average power", "power_w") == "Average power (W)"
    assert columns.with_unit("Play", "play") == "Play"
    assert columns.unit_of("saved_pct") == "%"
    with pytest.raises(GreenlocError, match="watts"):
        columns.unit_of("watts")
