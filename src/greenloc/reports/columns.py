"""The record columns the reports read, checked against :mod:`greenloc.records`.

Every study writes its per-play records with one schema
(:data:`greenloc.records.SIMULATION`, :data:`greenloc.records.VALIDATION`); this
module names the columns each table, figure and report needs, checks them at the
boundary of the package (:func:`check_records`), tells whether the optional ones
(energy, the in-sample Underlying error) can be used (:func:`unusable`), and gives
the units for labels (:func:`with_unit`). The quantities the reports derive per run
(energy per run, average power, share saved) are described here in the same
:class:`greenloc.records.Column` form.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from greenloc.errors import GreenlocError
from greenloc.records import COLUMNS, PEER_NAMES, Column, RecordSchema

SIM_CONFIG_KEYS = ("n_aps", "n_cells", "coverage", "policy")
"""The columns that identify a configuration of the simulation sweep."""

SIM_RUN_KEYS = (*SIM_CONFIG_KEYS, "layout")
"""The columns that identify a layout run of the simulation (the unit of its statistics)."""

SIM_ERRORS = ("err_underlying_m", "err_control_m", "err_reinforced_rss_m", "err_reinforced_m")
"""The four distance errors of a simulated play."""

SIM_REQUIRED = (*SIM_RUN_KEYS, "play", "mode", *SIM_ERRORS)
"""Columns every simulation table and figure needs."""

VAL_RUN_KEYS = ("scenario", "policy", "run")
"""The columns that identify a run of the SPHERE validation."""

VAL_ERRORS = ("err_control_m", "err_reinforced_m", "err_reinforced_rss_m")
"""The three distance errors every validation play has."""

UNDERLYING = "err_underlying_m"
"""The in-sample Underlying error of a validation play: optional (NaN in old records)."""

PEER_ERRORS = tuple(f"err_{name}_m" for name in PEER_NAMES)
"""The peers' distance errors of a validation play: optional (absent in old records)."""

ACCURACY = {"err_control_m": "acc_control", "err_reinforced_m": "acc_reinforced",
            "err_reinforced_rss_m": "acc_reinforced_rss", UNDERLYING: "acc_underlying",
            **{f"err_{name}_m": f"acc_{name}" for name in PEER_NAMES}}
"""Each model's room-accuracy column beside its error column: optional (absent in old
records)."""

VAL_REQUIRED = (*VAL_RUN_KEYS, "play", "fraction", "mode", *VAL_ERRORS)
"""Columns every validation table and figure needs."""

ENERGY = ("play_seconds", "energy_j", "energy_always_on_j", "energy_rss_only_j")
"""The energy columns of a play: optional (absent in old records)."""


def _derived(name: str, unit: str, description: str) -> Column:
    return Column(name, "float64", unit, description)


RUN_ENERGY: tuple[Column, ...] = (
    _derived("energy_j", "J", "Energy of the run: the sum of its plays' energy."),
    _derived("power_w", "W", "Average power of the run: its energy over its duration."),
    _derived("saved_pct", "%", "Energy saved against the oracles always on: "
                               "100 (1 - E / E_always_on)."),
    _derived("always_on_power_w", "W", "Average power of the same plays with the oracles "
                                       "always on."),
    _derived("rss_only_power_w", "W", "Average power of the same plays with the oracles "
                                      "never on."),
    _derived("rss_only_saved_pct", "%", "Energy the oracles never on would save against "
                                        "always on: 100 (1 - E_rss_only / E_always_on)."),
)
"""What the reports derive per run from the energy columns, in this order."""

RUN_ENERGY_NAMES = tuple(c.name for c in RUN_ENERGY)
"""Names of :data:`RUN_ENERGY`."""


def unit_of(name: str) -> str:
    """The unit of a record column or of a derived run quantity ("" when unitless)."""
    derived = {c.name: c for c in RUN_ENERGY}
    if name in derived:
        return derived[name].unit
    if name not in COLUMNS:
        raise GreenlocError(f"no record column or derived quantity is called {name!r}")
    return COLUMNS[name].unit


def with_unit(label: str, name: str) -> str:
    """``label (unit)`` with the unit of column ``name``, or ``label`` when it has none."""
    unit = unit_of(name)
    return f"{label} ({unit})" if unit else label


def schema_part(schema: RecordSchema, names: Sequence[str]) -> RecordSchema:
    """The part of ``schema`` made of the columns ``names`` (each must be in it)."""
    by_name = {c.name: c for c in schema.columns}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise GreenlocError(f"the {schema.name} schema has no column(s) {', '.join(unknown)}")
    return RecordSchema(schema.name, tuple(by_name[n] for n in names), sort_by=())


def check_records(records: object, schema: RecordSchema, required: Sequence[str]) -> pd.DataFrame:
    """Check that ``records`` is a non-empty DataFrame with the ``required`` columns of
    ``schema``; return it (not a copy).

    Raises :class:`GreenlocError` naming every missing column, the columns the
    records do have, or saying that the records are empty.
    """
    what = f"{schema.name} records"
    if not isinstance(records, pd.DataFrame):
        raise GreenlocError(f"{what} must be a pandas DataFrame, got {type(records).__name__}")
    try:
        schema_part(schema, required).check(records)
    except GreenlocError as exc:
        have = ", ".join(map(str, records.columns)) or "no columns"
        raise GreenlocError(f"{exc}; they have {have}") from exc
    if records.empty:
        raise GreenlocError(f"{what} are empty: there is nothing to summarise or plot")
    return records


def check_modes(records: pd.DataFrame, what: str) -> pd.Series:
    """Return a boolean Series "this play was in S1", checking ``mode`` is S1 or S2."""
    mode = records["mode"].astype(str)
    bad = sorted(set(mode.unique()) - {"S1", "S2"})
    if bad:
        raise GreenlocError(
            f"{what}: column 'mode' must hold 'S1' or 'S2', found {', '.join(bad[:5])}"
        )
    return mode == "S1"


def unusable(records: pd.DataFrame, names: Sequence[str], *, complete: bool) -> str | None:
    """Why the optional columns ``names`` cannot be used, or None when they can.

    Absent columns and columns without a single value are unusable; with
    ``complete`` every value must be present (energy: a run's sum needs every
    play), otherwise some missing values are allowed (errors of plays without a
    labelled window).
    """
    absent = [n for n in names if n not in records.columns]
    if absent:
        return f"the records have no column(s) {', '.join(absent)}"
    values = records[list(names)].to_numpy(dtype=float)
    empty = [n for n, col in zip(names, values.T, strict=True) if not np.isfinite(col).any()]
    if empty:
        return f"column(s) {', '.join(empty)} hold no values (all missing)"
    if complete:
        gaps = int((~np.isfinite(values)).any(axis=1).sum())
        if gaps:
            return f"{gaps} of {len(records)} plays lack a value in {', '.join(names)}"
    return None
