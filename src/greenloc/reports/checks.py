"""The input checks of the statistics, at their boundary: each public function that
takes records checks them once here (:func:`prepare_simulation`,
:func:`prepare_validation`, :func:`select_simulation`, :func:`select_validation`),
and the statistics work on the checked frame; also the checks of their other
arguments (bands, points, windows, axes) and the record filters (:data:`Where`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from greenloc.errors import GreenlocError
from greenloc.records import SIMULATION, VALIDATION
from greenloc.reports.columns import (
    ENERGY,
    SIM_REQUIRED,
    SIM_RUN_KEYS,
    UNDERLYING,
    VAL_REQUIRED,
    VAL_RUN_KEYS,
    check_modes,
    check_records,
    unusable,
)
from greenloc.reports.stats import BANDS

Where = Mapping[str, Any] | str | None
"""A filter on records: a dict ``{column: value or list of values}`` (floats are
compared with a tolerance) or a :meth:`pandas.DataFrame.query` string."""


TOL = 1e-9
"""Tolerance for comparing fractions and coverages."""


def check_band(band: str) -> None:
    """Raise :class:`GreenlocError` unless ``band`` is one of
    :data:`~greenloc.reports.stats.BANDS`."""
    if band not in BANDS:
        raise GreenlocError(f"band must be one of {', '.join(BANDS)}, not {band!r}")


def check_positive_int(value: object, name: str) -> int:
    """``value`` as an int, or :class:`GreenlocError` unless it is a positive integer."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise GreenlocError(f"{name} must be a positive integer, not {value!r}")
    return int(value)


def check_points(points: Sequence[float]) -> tuple[float, ...]:
    """The points of the stream as floats in (0, 1], or :class:`GreenlocError`."""
    try:
        pts = tuple(float(p) for p in points)
    except (TypeError, ValueError) as exc:
        raise GreenlocError(f"points must be numbers in (0, 1], not {points!r}") from exc
    if not pts or any(not (0 < p <= 1) for p in pts):
        raise GreenlocError(f"points must be numbers in (0, 1], not {points!r}")
    return pts


def check_window(window: float) -> float:
    """The Table 1 window as a float in [0, 1], or :class:`GreenlocError`."""
    if not (isinstance(window, int | float) and 0 <= window <= 1):
        raise GreenlocError(f"window must be a share of the stream in [0, 1], not {window!r}")
    return float(window)


def check_x(x: str, bins: int) -> None:
    """Raise :class:`GreenlocError` unless ``x`` is an :data:`XAxis` and ``bins`` >= 1."""
    if x not in ("fraction", "play"):
        raise GreenlocError(f"x must be 'fraction' or 'play', not {x!r}")
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
        raise GreenlocError(f"bins must be a positive integer, not {bins!r}")


def energy_problem(records: pd.DataFrame) -> str | None:
    """Why the records' energy cannot be summarised (absent, incomplete), or None."""
    return unusable(records, ENERGY, complete=True)


def underlying_problem(records: pd.DataFrame) -> str | None:
    """Why the records hold no in-sample Underlying error, or None when they do."""
    return unusable(records, (UNDERLYING,), complete=False)


def check_energy(records: pd.DataFrame, what: str) -> None:
    """Raise :class:`GreenlocError` unless every play has usable energy columns."""
    problem = energy_problem(records)
    if problem is not None:
        raise GreenlocError(f"{what}: energy cannot be summarised: {problem}; "
                            "run the study with a version of greenloc that records energy")
    if (records["play_seconds"] <= 0).any():
        raise GreenlocError(f"{what}: column 'play_seconds' must be positive")
    for col in ENERGY[1:]:
        if (records[col] < 0).any():
            raise GreenlocError(f"{what}: column {col!r} must not be negative")
    if (records["energy_always_on_j"] <= 0).any():
        raise GreenlocError(f"{what}: column 'energy_always_on_j' must be positive "
                            "(the share saved is relative to it)")


def prepare_simulation(records: object) -> pd.DataFrame:
    """Check simulation records and return a copy with a boolean ``in_s1`` column."""
    frame = check_records(records, SIMULATION, SIM_REQUIRED)
    out = frame.copy()
    out["in_s1"] = check_modes(out, "simulation records")
    for col in ("play", "layout", "n_aps", "n_cells"):
        if out[col].isna().any():
            raise GreenlocError(f"simulation records: column {col!r} has missing values")
    if (out["play"] < 0).any():
        raise GreenlocError("simulation records: column 'play' must be 0-based (>= 0)")
    cov = out["coverage"].astype(float)
    if ((cov <= 0) | (cov > 1 + TOL) | cov.isna()).any():
        raise GreenlocError("simulation records: column 'coverage' must lie in (0, 1]")
    out["policy"] = out["policy"].astype(str)
    dup = out.duplicated([*SIM_RUN_KEYS, "play"])
    if dup.any():
        first = out.loc[dup, [*SIM_RUN_KEYS, "play"]].iloc[0].to_dict()
        raise GreenlocError(
            f"simulation records: {int(dup.sum())} duplicated play row(s), e.g. {first}"
        )
    return out


def describe_where(where: Where) -> str:
    """A short human text for a filter (used in captions and messages)."""
    if where is None:
        return "all records"
    if isinstance(where, str):
        return where
    parts = []
    for col, value in where.items():
        if isinstance(value, list | tuple | set):
            parts.append(f"{col} in {{{', '.join(map(str, value))}}}")
        else:
            parts.append(f"{col} = {value}")
    return ", ".join(parts)


def apply_where(frame: pd.DataFrame, where: Where) -> pd.DataFrame:
    """The rows of ``frame`` that ``where`` keeps; :class:`GreenlocError` if none."""
    if where is None:
        return frame
    if isinstance(where, str):
        try:
            out = frame.query(where)
        except Exception as exc:  # pandas raises many kinds for a bad expression
            raise GreenlocError(f"bad filter {where!r}: {exc}") from exc
    else:
        mask = pd.Series(True, index=frame.index)
        for col, value in where.items():
            if col not in frame.columns:
                raise GreenlocError(
                    f"filter names the column {col!r}, which the records do not have"
                )
            values = list(value) if isinstance(value, list | tuple | set) else [value]
            series = frame[col]
            if pd.api.types.is_float_dtype(series):
                arr = series.to_numpy(dtype=float)
                hit = np.zeros(len(arr), dtype=bool)
                for v in values:
                    hit |= np.isclose(arr, float(v), rtol=0.0, atol=TOL)
                mask &= hit
            else:
                mask &= series.isin(values)
        out = frame[mask.to_numpy()]
    if out.empty:
        raise GreenlocError(f"no records match the filter {describe_where(where)}")
    return out


def select_simulation(records: object, policy: str | None, where: Where) -> pd.DataFrame:
    """Checked simulation records of ``policy`` (all when None) left by ``where``."""
    frame = prepare_simulation(records)
    if policy is not None:
        policies = sorted(frame["policy"].unique())
        if policy not in policies:
            raise GreenlocError(
                f"no simulation records for policy {policy!r}; "
                f"the records hold {', '.join(policies)}"
            )
        frame = frame[frame["policy"] == policy]
    return apply_where(frame, where)


def prepare_validation(records: object, extra: Sequence[str] = ()) -> pd.DataFrame:
    """Check validation records (with the ``extra`` columns); return a sorted copy with
    a boolean ``in_s1`` column."""
    frame = check_records(records, VALIDATION, (*VAL_REQUIRED, *extra))
    out = frame.copy()
    out["in_s1"] = check_modes(out, "validation records")
    out["scenario"] = out["scenario"].astype(str)
    out["policy"] = out["policy"].astype(str)
    frac = out["fraction"].astype(float)
    if (frac.isna() | (frac <= 0) | (frac > 1 + TOL)).any():
        raise GreenlocError("validation records: column 'fraction' must lie in (0, 1]")
    if out["play"].isna().any() or out["run"].isna().any():
        raise GreenlocError("validation records: columns 'play' and 'run' must be complete")
    dup = out.duplicated([*VAL_RUN_KEYS, "play"])
    if dup.any():
        first = out.loc[dup, [*VAL_RUN_KEYS, "play"]].iloc[0].to_dict()
        raise GreenlocError(
            f"validation records: {int(dup.sum())} duplicated play row(s), e.g. {first}"
        )
    return out.sort_values([*VAL_RUN_KEYS, "play"]).reset_index(drop=True)


def pick(frame: pd.DataFrame, column: str, value: str, what: str) -> pd.DataFrame:
    """The rows whose ``column`` is ``value``; :class:`GreenlocError` naming what there is."""
    have = sorted(frame[column].unique())
    if value not in have:
        raise GreenlocError(
            f"no validation records for {what} {value!r}; the records hold {', '.join(have)}"
        )
    return frame[frame[column] == value]


def select_validation(records: pd.DataFrame, policy: str, scenario: str) -> pd.DataFrame:
    """Checked validation records of one policy in one scenario."""
    frame = pick(prepare_validation(records), "scenario", str(scenario), "scenario")
    return pick(frame, "policy", policy, "policy")
