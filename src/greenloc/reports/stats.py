"""The statistics of both studies, as DataFrames: no figure, no prose, no file.

**Simulation** (paper section 4). A *layout run* is one layout of one
configuration under one policy: the rows sharing ``(n_aps, n_cells, coverage,
policy, layout)``, one per play.

- errors of a layout run "at the end" are the mean over its last ``last_plays``
  plays (default 10, the largest play indices it has);
- the dependence of a layout run is its share of plays in S1;
- means and standard deviations are taken over layout runs (std with ddof = 1,
  as MATLAB's ``std``; NaN when there is a single layout run).

**SPHERE validation** (paper section 5). A run is the rows sharing ``(scenario,
policy, run)``; ``fraction`` is the share of the run's test stream processed once
the play is done. The reading of "at 25 % / 50 % / 100 % of the test stream"
(paper Tables 1-2):

- the *point play* of a run at point p is its first play whose ``fraction``
  reaches p;
- Table 2 (dependence) takes the run's state at the point play, a 0/1
  indicator: the paper's stds are those of a Bernoulli variable;
- Table 1 (errors) takes the mean error over the plays of the *window* that ends
  at the point play: the plays with ``fraction`` in (p - window, p], always
  including the point play. The default window is a tenth of the stream: a single
  60 s play is one or two room visits and too noisy to stand for "the error of the
  model at that point", and a tenth is close to the granularity of the paper's
  own reading (one of its 16 test experiments is 1/16 of its stream).
  ``window=0`` gives the point play alone.

A run whose stream never reaches p is left out at p (``n`` counts the runs used).

**Energy** (both studies). Per run, the energy columns of its plays are summed
(for a point of the stream: the plays up to the point play): joules, average
watts (J over the summed ``play_seconds``) and the share saved against the
oracles always on, 100 (1 - E / E_always_on); means and stds are over runs.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from pandas.api.typing import DataFrameGroupBy

from greenloc.energy import saved_pct
from greenloc.errors import GreenlocError
from greenloc.records import DUTY_CYCLE_PREFIX, SIMULATION, VALIDATION
from greenloc.reports import paper
from greenloc.reports.columns import (
    ACCURACY,
    ENERGY,
    PEER_ERRORS,
    RUN_ENERGY_NAMES,
    SIM_CONFIG_KEYS,
    SIM_ERRORS,
    SIM_REQUIRED,
    SIM_RUN_KEYS,
    UNDERLYING,
    VAL_ERRORS,
    VAL_REQUIRED,
    VAL_RUN_KEYS,
    check_modes,
    check_records,
    unusable,
)

Band = Literal["std", "ci95"]
"""Figure bands and error bars: +-1 std over runs, or the 95 % CI of the mean."""

BANDS: tuple[Band, ...] = ("std", "ci95")

XAxis = Literal["fraction", "play"]
"""The x axis of the validation figures: share of the stream, or play."""

Where = Mapping[str, Any] | str | None
"""A filter on records: a dict ``{column: value or list of values}`` (floats are
compared with a tolerance) or a :meth:`pandas.DataFrame.query` string."""

REFERENCE_POLICIES = ("always-on", "always-off")
"""The fixed controllers (oracles always on, never on): references, not choices."""

DEFAULT_WINDOW = 0.1
"""Default Table 1 window, as a share of the test stream."""

TOL = 1e-9
"""Tolerance for comparing fractions and coverages."""

IMPROVEMENT = "improvement_m"
"""Control - Reinforced (RSS only) at the end of a layout run."""

DEPENDENCE = "dependence"
"""A run's share of plays in S1."""


# --------------------------------------------------------------------------- checks


def check_band(band: str) -> None:
    """Raise :class:`GreenlocError` unless ``band`` is one of :data:`BANDS`."""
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


# --------------------------------------------------------------------------- common


def order_policies(policies: Sequence[str]) -> list[str]:
    """The paper's policies in the paper's order, then any other sorted by name, then
    the duty cycles matched to policies (``duty-cycle@<policy>``) in their policies'
    order."""
    timers = {p for p in policies if p.startswith(DUTY_CYCLE_PREFIX)}
    plain = [p for p in dict.fromkeys(policies) if p not in timers]
    first = [p for p in paper.POLICIES if p in plain]
    ordered = first + sorted(p for p in plain if p not in paper.POLICIES)
    by_policy = [f"{DUTY_CYCLE_PREFIX}{p}" for p in ordered]
    return ordered + [t for t in by_policy if t in timers] + sorted(
        t for t in timers if t not in by_policy)


def band_from(mean: np.ndarray, std: np.ndarray, n: np.ndarray,
              band: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, lower, upper, n; a missing std (a single run) gives a zero-width band."""
    std = np.where(np.isfinite(std), std, 0.0)
    half = std if band == "std" else 1.96 * std / np.sqrt(np.maximum(n, 1.0))
    return mean, mean - half, mean + half, n


def grouped_band(grouped: DataFrameGroupBy, col: str,
                 band: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, lower, upper and n of ``col`` per group."""
    g = grouped[col]
    return band_from(g.mean().to_numpy(dtype=float), g.std(ddof=1).to_numpy(dtype=float),
                     g.count().to_numpy(dtype=float), band)


def matrix_band(matrix: pd.DataFrame, band: str) -> tuple[np.ndarray, ...]:
    """Per column (play or bin) mean, lower, upper and n over the rows (runs) of a matrix."""
    return band_from(matrix.mean(axis=0).to_numpy(dtype=float),
                     matrix.std(axis=0, ddof=1).to_numpy(dtype=float),
                     matrix.count(axis=0).to_numpy(dtype=float), band)


def mean_std(frame: pd.DataFrame, by: Sequence[str], columns: Sequence[str],
             count: str) -> pd.DataFrame:
    """Per group of ``by``: the number of rows (column ``count``), then ``<c>_mean``
    and ``<c>_std`` (ddof = 1) of each of ``columns``."""
    grouped = frame.groupby(list(by), sort=True)
    parts: dict[str, pd.Series] = {count: grouped.size()}
    for col in columns:
        parts[f"{col}_mean"] = grouped[col].mean()
        parts[f"{col}_std"] = grouped[col].std(ddof=1)
    return pd.DataFrame(parts).reset_index()


def energy_quantities(sums: pd.DataFrame) -> pd.DataFrame:
    """The :data:`~greenloc.reports.columns.RUN_ENERGY` quantities from summed energy
    columns (one row per run, or per run and point)."""
    seconds = sums["play_seconds"].to_numpy(dtype=float)
    energy = sums["energy_j"].to_numpy(dtype=float)
    always_on = sums["energy_always_on_j"].to_numpy(dtype=float)
    rss_only = sums["energy_rss_only_j"].to_numpy(dtype=float)
    out = pd.DataFrame({
        "energy_j": energy,
        "power_w": energy / seconds,
        "saved_pct": saved_pct(energy, always_on),
        "always_on_power_w": always_on / seconds,
        "rss_only_power_w": rss_only / seconds,
        "rss_only_saved_pct": saved_pct(rss_only, always_on),
    }, index=sums.index)
    return out[list(RUN_ENERGY_NAMES)]


def run_energy(records: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """Per run (the rows sharing ``keys``): the energy quantities over all its plays."""
    sums = records.groupby(list(keys), sort=True)[list(ENERGY)].sum()
    return energy_quantities(sums).reset_index()


def sort_by_policy(frame: pd.DataFrame, first: Sequence[str] = (),
                   then: Sequence[str] = ()) -> pd.DataFrame:
    """Rows sorted by ``first``, the policy order of :func:`order_policies`, ``then``."""
    order = {p: i for i, p in enumerate(order_policies(list(frame["policy"].unique())))}
    out = frame.assign(_o=frame["policy"].map(order))
    return out.sort_values([*first, "_o", *then], kind="stable").drop(columns="_o") \
        .reset_index(drop=True)


@dataclass(frozen=True)
class Judgement:
    """A measured value against a claim of the paper.

    ``side`` is ``"inside"`` the accepted interval, ``"above"`` or ``"below"`` it,
    or ``"unknown"`` when there is no measurement; ``off`` is the distance to the
    interval (0 inside) and ``from_claim`` the measured minus the claimed value.
    """

    measured: float
    claim: paper.Claim
    side: Literal["inside", "above", "below", "unknown"]
    off: float
    from_claim: float

    @property
    def agrees(self) -> bool | None:
        """True inside the interval, False outside, None without a measurement."""
        return None if self.side == "unknown" else self.side == "inside"


def judge(measured: float, claim: paper.Claim) -> Judgement:
    """Where ``measured`` falls against ``claim`` and its accepted interval."""
    if not math.isfinite(measured):
        return Judgement(measured, claim, "unknown", math.nan, math.nan)
    if claim.accepts(measured):
        side: Literal["inside", "above", "below"] = "inside"
        off = 0.0
    elif measured > claim.high:
        side, off = "above", measured - claim.high
    else:
        side, off = "below", claim.low - measured
    return Judgement(measured, claim, side, off, measured - claim.value)


def tradeoff(runs: pd.DataFrame, error: str, accuracy: str | None = None) -> pd.DataFrame:
    """Per policy, the end-of-run error against the energy of the runs.

    ``runs`` holds one row per run with ``policy``, the error column ``error``,
    ``err_control_m`` and the energy quantities. Columns: policy, ``reference``
    (a fixed controller, :data:`REFERENCE_POLICIES`), n_runs, then ``<q>_mean`` and
    ``<q>_std`` for q in ``error_m`` (the ``error`` column), ``control_m`` and the
    energy quantities; with ``accuracy`` (a room-accuracy column of ``runs``), also
    ``accuracy`` and ``control_accuracy`` (Control's, ``acc_control``).
    """
    frame = runs.rename(columns={error: "error_m"}).assign(control_m=runs["err_control_m"])
    extra: list[str] = []
    if accuracy is not None:
        frame = frame.assign(accuracy=runs[accuracy], control_accuracy=runs["acc_control"])
        extra = ["accuracy", "control_accuracy"]
    out = mean_std(frame, ["policy"], ["error_m", "control_m", *extra, *RUN_ENERGY_NAMES],
                   "n_runs")
    out.insert(1, "reference", out["policy"].isin(REFERENCE_POLICIES))
    return sort_by_policy(out)


# --------------------------------------------------------------------------- simulation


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


def layout_runs(records: pd.DataFrame, last_plays: int = 10) -> pd.DataFrame:
    """One row per layout run: the errors averaged over its last ``last_plays`` plays,
    ``improvement_m`` (Control - Reinforced RSS only over the same plays), the
    dependence (share of all its plays in S1), ``n_plays`` and, when every play has
    energy, the energy quantities over all its plays."""
    frame = records if "in_s1" in records.columns else prepare_simulation(records)
    last_plays = check_positive_int(last_plays, "last_plays")
    ordered = frame.sort_values([*SIM_RUN_KEYS, "play"])
    groups = ordered.groupby(list(SIM_RUN_KEYS), sort=True)
    tail = groups.tail(last_plays).groupby(list(SIM_RUN_KEYS), sort=True)
    units = tail[list(SIM_ERRORS)].mean()
    units[IMPROVEMENT] = units["err_control_m"] - units["err_reinforced_rss_m"]
    units[DEPENDENCE] = groups["in_s1"].mean().astype(float)
    units["n_plays"] = groups["play"].count()
    units = units.reset_index()
    if energy_problem(frame) is None:
        check_energy(frame, "simulation records")
        units = units.merge(run_energy(frame, SIM_RUN_KEYS), on=list(SIM_RUN_KEYS))
    return units


def summarise_simulation(records: pd.DataFrame, last_plays: int = 10,
                         by: Sequence[str] = SIM_CONFIG_KEYS) -> pd.DataFrame:
    """Per configuration, the mean and std over layouts of each distance error at the
    end of the run, of the dependence and (when the records have it) of the energy.

    Each layout run contributes the mean of each error over its last ``last_plays``
    plays, its share of plays in S1 (all plays) and its energy quantities (all
    plays). Columns: the ``by`` keys, ``n_layouts``, then ``<q>_mean`` and
    ``<q>_std`` for q in ``err_underlying_m``, ``err_control_m``,
    ``err_reinforced_rss_m``, ``err_reinforced_m``, ``improvement_m``,
    ``dependence`` and the energy quantities of
    :data:`~greenloc.reports.columns.RUN_ENERGY`. ``by`` may be any subset of the
    configuration keys (the others are pooled, every layout run counting once).
    """
    frame = prepare_simulation(records)
    by = list(by)
    unknown = [k for k in by if k not in SIM_CONFIG_KEYS]
    if unknown:
        raise GreenlocError(
            f"summarise_simulation groups by configuration keys {', '.join(SIM_CONFIG_KEYS)}, "
            f"not {', '.join(unknown)}"
        )
    units = layout_runs(frame, last_plays)
    quantities = [*SIM_ERRORS, IMPROVEMENT, DEPENDENCE,
                  *(q for q in RUN_ENERGY_NAMES if q in units.columns)]
    out = mean_std(units, by, quantities, "n_layouts")
    if "policy" in by:
        out = sort_by_policy(out, then=[k for k in by if k != "policy"])
    return out.reset_index(drop=True)


def play_matrix(frame: pd.DataFrame, col: str) -> pd.DataFrame:
    """Layout runs x plays matrix of ``col`` (NaN where a run lacks a play)."""
    return frame.pivot_table(index=list(SIM_RUN_KEYS), columns="play", values=col,
                             aggfunc="mean", observed=True)


def cumulative_share(matrix: pd.DataFrame) -> pd.DataFrame:
    """Each run's mean of a 0/1 matrix over plays 1..t, for every t."""
    filled = matrix.fillna(0.0).cumsum(axis=1)
    counts = matrix.notna().cumsum(axis=1).replace(0, np.nan)
    return filled / counts


def window_dependence(frame: pd.DataFrame, first: int, last: int) -> tuple[float, int]:
    """Mean over layout runs of each run's share of S1 in plays first..last (1-based),
    and the number of layout runs with a play in the window."""
    sub = frame[(frame["play"] >= first - 1) & (frame["play"] <= last - 1)]
    if sub.empty:
        return math.nan, 0
    per_run = sub.groupby(list(SIM_RUN_KEYS))["in_s1"].mean()
    return float(per_run.mean()), int(per_run.size)


def simulation_claims(records: pd.DataFrame, *, last_plays: int = 10,
                      early: tuple[int, int] = (1, 25),
                      late: tuple[int, int] = (51, 100)) -> pd.DataFrame:
    """Per policy, our simulation numbers beside the paper's claims, judged.

    - ``dependence_plays_a_b``: each layout run's share of plays a..b (1-based,
      inclusive) in S1, averaged over every layout run of the policy (all
      configurations and coverages pooled);
    - ``improvement_max_coverage_m``: Control - Reinforced (RSS only), each over the
      last ``last_plays`` plays of a run, averaged over the runs at the highest
      coverage; ``improvement_mean_over_coverages_m``: the same averaged per coverage,
      then over coverages (each coverage weighing the same);
    - the paper's claims (:mod:`greenloc.reports.paper`), ``dependence_agrees`` (judged
      on the late window, see :func:`judge`) and ``improvement_agrees`` (judged at the
      highest coverage); None where the paper makes no claim or nothing was measured.
    """
    frame = prepare_simulation(records)
    for name, (a, b) in (("early", early), ("late", late)):
        if not (isinstance(a, int) and isinstance(b, int) and 1 <= a <= b):
            raise GreenlocError(f"{name} must be a 1-based play window (first, last)")
    units = layout_runs(frame, last_plays)
    rows = []
    for policy in order_policies(list(frame["policy"].unique())):
        sub = frame[frame["policy"] == policy]
        u = units[units["policy"] == policy]
        dep_early, _ = window_dependence(sub, *early)
        dep_late, _ = window_dependence(sub, *late)
        max_cov = float(u["coverage"].max())
        at_max = u[np.isclose(u["coverage"].astype(float), max_cov, atol=TOL)]
        imp_max = float(at_max[IMPROVEMENT].mean())
        imp_mean = float(u.groupby("coverage")[IMPROVEMENT].mean().mean())
        dep_claim = paper.SIM_DEPENDENCE_CLAIMS.get(policy)
        imp_claim = paper.SIM_IMPROVEMENT_CLAIMS.get(policy)
        dep_ok: bool | None = None
        imp_ok: bool | None = None
        if dep_claim is not None and imp_claim is not None:
            dep_ok = judge(dep_late, dep_claim).agrees
            imp_ok = judge(imp_max, imp_claim).agrees
        rows.append({
            "policy": policy,
            "n_layouts": len(u),
            f"dependence_plays_{early[0]}_{early[1]}": dep_early,
            f"dependence_plays_{late[0]}_{late[1]}": dep_late,
            "paper_dependence": dep_claim.text if dep_claim else "",
            "paper_dependence_value": dep_claim.value if dep_claim else math.nan,
            "max_coverage": max_cov,
            "improvement_max_coverage_m": imp_max,
            "improvement_mean_over_coverages_m": imp_mean,
            "paper_improvement": imp_claim.text if imp_claim else "",
            "paper_improvement_m": imp_claim.value if imp_claim else math.nan,
            "dependence_agrees": dep_ok,
            "improvement_agrees": imp_ok,
        })
    return pd.DataFrame(rows)


def end_of_run_gap(records: pd.DataFrame, last_plays: int) -> tuple[float, float]:
    """Mean Control and Underlying error over the last ``last_plays`` plays of the
    records (the bound on any improvement)."""
    end = records[records["play"] >= records["play"].max() - last_plays + 1]
    return float(end["err_control_m"].mean()), float(end["err_underlying_m"].mean())


def simulation_tradeoff(records: pd.DataFrame, where: Where = None, *, last_plays: int = 10,
                        error: str = "err_reinforced_m") -> pd.DataFrame:
    """Per policy, the end-of-run error ``error`` against the energy (see :func:`tradeoff`),
    over the layout runs left by ``where`` (each counting once)."""
    if error not in SIM_ERRORS:
        raise GreenlocError(f"error must be one of {', '.join(SIM_ERRORS)}, not {error!r}")
    frame = select_simulation(records, None, where)
    check_energy(frame, "simulation records")
    return tradeoff(layout_runs(frame, last_plays), error)


# --------------------------------------------------------------------------- validation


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


def point_label(point: float) -> str:
    """``25``, ``50``, ``100``, ``33.3``: the column label of a point of the stream."""
    return f"{point * 100:.3g}" if point * 100 != round(point * 100) else f"{point * 100:.0f}"


def points_of(table: pd.DataFrame) -> list[tuple[str, float]]:
    """The (label, point) pairs of a table's ``p<label>_mean`` columns."""
    labs = [m.group(1) for c in table.columns if (m := re.fullmatch(r"p([\d.]+)_mean", c))]
    return [(lab, float(lab) / 100.0) for lab in labs]


def validation_errors(frame: pd.DataFrame) -> tuple[str, ...]:
    """The error columns of validation records: the three of every play, then the
    in-sample Underlying error and the peers' errors when the records hold them."""
    peers = tuple(c for c in PEER_ERRORS if unusable(frame, (c,), complete=False) is None)
    return (*VAL_ERRORS, *(() if underlying_problem(frame) else (UNDERLYING,)), *peers)


def validation_accuracies(frame: pd.DataFrame) -> tuple[str, ...]:
    """The room-accuracy columns of the models of :func:`validation_errors` that the
    records hold (none in records written before accuracy was recorded)."""
    return tuple(ACCURACY[e] for e in validation_errors(frame)
                 if unusable(frame, (ACCURACY[e],), complete=False) is None)


def at_points(records: pd.DataFrame, points: Sequence[float] = paper.POINTS,
              window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """One row per run and point: the point play, its S1 indicator, and each error
    averaged over the window of plays ending at the point play.

    Columns: scenario, policy, run, point, play (the point play), fraction (its
    fraction), in_s1 (bool), n_window (plays averaged), the errors of
    :func:`validation_errors` and the accuracies of :func:`validation_accuracies`.
    """
    frame = records if "in_s1" in records.columns else prepare_validation(records)
    pts = check_points(points)
    window = check_window(window)
    errors = (*validation_errors(frame), *validation_accuracies(frame))
    rows = []
    for key, run in frame.groupby(list(VAL_RUN_KEYS), sort=True):
        frac = run["fraction"].to_numpy(dtype=float)
        errs = run[list(errors)].to_numpy(dtype=float)
        plays = run["play"].to_numpy()
        s1 = run["in_s1"].to_numpy(dtype=bool)
        for p in pts:
            reached = np.flatnonzero(frac >= p - TOL)
            if reached.size == 0:
                continue
            i = int(reached[0])
            in_window = (frac > p - window + TOL) & (np.arange(len(frac)) <= i)
            in_window[i] = True
            with warnings.catch_warnings():
                # an all-NaN window (no scored step) gives NaN, silently
                warnings.simplefilter("ignore", category=RuntimeWarning)
                means = np.nanmean(errs[in_window], axis=0)
            row = dict(zip(VAL_RUN_KEYS, key, strict=True))
            row.update(point=p, play=plays[i], fraction=frac[i], in_s1=bool(s1[i]),
                       n_window=int(in_window.sum()))
            row.update(dict(zip(errors, map(float, means), strict=True)))
            rows.append(row)
    columns = [*VAL_RUN_KEYS, "point", "play", "fraction", "in_s1", "n_window", *errors]
    return pd.DataFrame(rows, columns=columns)


def point_columns(values: pd.DataFrame, by: list[str], col: str,
                  pts: tuple[float, ...]) -> pd.DataFrame:
    """Per group of ``by``: ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` of ``col`` over the
    runs at each point P."""
    out = None
    for p in pts:
        sub = values[np.isclose(values["point"], p, atol=TOL)]
        g = sub.groupby(by, sort=True)[col]
        lab = point_label(p)
        part = pd.DataFrame({f"p{lab}_mean": g.mean(), f"p{lab}_std": g.std(ddof=1),
                             f"p{lab}_n": g.count()})
        out = part if out is None else out.join(part, how="outer")
    if out is None:
        raise GreenlocError("point_columns needs at least one point")
    for p in pts:
        lab = point_label(p)
        out[f"p{lab}_n"] = out[f"p{lab}_n"].fillna(0).astype(int)
    return out.reset_index()


MODELS = {
    "err_control_m": "Control",
    "err_reinforced_m": "Reinforced",
    "err_reinforced_rss_m": "Reinforced (RSS only)",
    UNDERLYING: "Underlying (in-sample)",
    "err_nearest_m": "Peer: nearest receiver",
    "err_knn_m": "Peer: k nearest neighbours",
    "err_forest_m": "Peer: random forest",
}
"""Table 1 model names: Reinforced is the system output (oracle-fused in S1), as
the paper's Reinforced row; Reinforced (RSS only) is the re-estimated model alone;
Underlying (in-sample) is a supervised fit of the test recording's own labels, an
upper reference the system never uses (a row only when the records hold it); the
peers are per-window classifiers trained on the same training recordings
(:mod:`greenloc.experiments.peers`)."""


def table1(records: pd.DataFrame, points: Sequence[float] = paper.POINTS, *,
           window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """Paper Table 1: distance error (m) per scenario, policy and model at points of
    the test stream, mean and std over runs.

    Rows: (scenario, policy, model) with model Control, Reinforced (system output),
    Reinforced (RSS only) and, when the records hold them, Underlying (in-sample) and
    the peers. Columns ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` for each point (P = 25,
    50, 100), and, when the records hold room accuracy, ``p<P>_acc_mean`` and
    ``p<P>_acc_std`` (the share of windows in the right room, read the same way).
    See the module docstring for the window reading.
    """
    frame = prepare_validation(records)
    pts = check_points(points)
    values = at_points(frame, pts, window)
    accuracies = set(validation_accuracies(frame))
    parts = []
    for col in validation_errors(frame):
        part = point_columns(values, ["scenario", "policy"], col, pts)
        if ACCURACY[col] in accuracies:
            acc = point_columns(values, ["scenario", "policy"], ACCURACY[col], pts)
            keep = {f"p{point_label(p)}_{s}": f"p{point_label(p)}_acc_{s}"
                    for p in pts for s in ("mean", "std")}
            acc = acc[["scenario", "policy", *keep]].rename(columns=keep)
            part = part.merge(acc, on=["scenario", "policy"], how="left")
        part.insert(2, "model", MODELS[col])
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    out["_m"] = out["model"].map({m: i for i, m in enumerate(MODELS.values())})
    return sort_by_policy(out, ["scenario"], ["_m"]).drop(columns="_m")


def _weighted(values: np.ndarray, weights: np.ndarray, keep: np.ndarray) -> float:
    total = weights[keep].sum()
    return float((values[keep] * weights[keep]).sum() / total) if total else math.nan


def stream_accuracy(records: pd.DataFrame) -> pd.DataFrame:
    """Room accuracy and distance error of every model over the whole stream and over
    its second half, per scenario, policy and model: per run, the share of the labelled
    windows in the right room and the mean error per labelled window (each play
    weighted by ``n_labelled``); then the mean and std over runs.

    Columns: scenario, policy, model, runs, acc_mean, acc_std, err_mean, err_std,
    acc_half2_mean, err_half2_mean. Empty when the records hold no accuracy.
    """
    frame = prepare_validation(records, ("n_labelled",))
    accs = set(validation_accuracies(frame))
    rows = []
    for (scenario, policy), sub in frame.groupby(["scenario", "policy"], sort=True):
        w = sub["n_labelled"].to_numpy(dtype=float)
        second = (sub["fraction"].to_numpy(dtype=float) > 0.5 + TOL)
        for err in validation_errors(frame):
            acc = ACCURACY[err]
            if acc not in accs:
                continue
            per_run = []
            for _, run in sub.assign(_w=w, _h2=second).groupby("run", sort=True):
                a, e = run[acc].to_numpy(float), run[err].to_numpy(float)
                rw, h2 = run["_w"].to_numpy(float), run["_h2"].to_numpy(bool)
                ok = np.isfinite(a) & (rw > 0)
                per_run.append((_weighted(a, rw, ok), _weighted(e, rw, ok),
                                _weighted(a, rw, ok & h2), _weighted(e, rw, ok & h2)))
            v = np.array(per_run)
            rows.append({"scenario": scenario, "policy": policy, "model": MODELS[err],
                         "runs": len(v), "acc_mean": float(np.nanmean(v[:, 0])),
                         "acc_std": float(np.nanstd(v[:, 0], ddof=1)) if len(v) > 1
                         else math.nan,
                         "err_mean": float(np.nanmean(v[:, 1])),
                         "err_std": float(np.nanstd(v[:, 1], ddof=1)) if len(v) > 1
                         else math.nan,
                         "acc_half2_mean": float(np.nanmean(v[:, 2])),
                         "err_half2_mean": float(np.nanmean(v[:, 3]))})
    return pd.DataFrame(rows, columns=["scenario", "policy", "model", "runs", "acc_mean",
                                       "acc_std", "err_mean", "err_std", "acc_half2_mean",
                                       "err_half2_mean"])


def table2(records: pd.DataFrame, points: Sequence[float] = paper.POINTS) -> pd.DataFrame:
    """Paper Table 2: dependence = share of runs in S1 at the point play, mean and std
    over runs of the 0/1 indicator (std with ddof = 1), per scenario and policy.

    Columns ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` for each point.
    """
    frame = prepare_validation(records)
    pts = check_points(points)
    values = at_points(frame, pts, window=0.0)
    values["in_s1"] = values["in_s1"].astype(float)
    return sort_by_policy(point_columns(values, ["scenario", "policy"], "in_s1", pts),
                          ["scenario"])


def energy_at_points(records: pd.DataFrame,
                     points: Sequence[float] = paper.POINTS) -> pd.DataFrame:
    """The energy of the runs up to points of the stream, as Tables 1-2 read them.

    Per run and point, the energy columns are summed over the plays up to and
    including the point play. Rows: (scenario, policy, quantity) for each quantity
    of :data:`~greenloc.reports.columns.RUN_ENERGY`; columns ``p<P>_mean``,
    ``p<P>_std``, ``p<P>_n`` (mean and std over runs).
    """
    frame = prepare_validation(records)
    check_energy(frame, "validation records")
    pts = check_points(points)
    keys = list(VAL_RUN_KEYS)
    cumulative = frame.groupby(keys, sort=False)[list(ENERGY)].cumsum()
    totals = pd.concat([frame[[*keys, "play"]], cumulative], axis=1)
    values = at_points(frame, pts, window=0.0)[[*keys, "point", "play"]]
    sums = values.merge(totals, on=[*keys, "play"], how="left")
    values = pd.concat([values, energy_quantities(sums)], axis=1)
    parts = []
    for i, quantity in enumerate(RUN_ENERGY_NAMES):
        part = point_columns(values, ["scenario", "policy"], quantity, pts)
        part.insert(2, "quantity", quantity)
        part["_q"] = i
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    return sort_by_policy(out, ["scenario"], ["_q"]).drop(columns="_q")


def validation_energy(records: pd.DataFrame) -> pd.DataFrame:
    """Per scenario and policy: ``n_runs`` and the energy quantities of each run's whole
    stream, ``<q>_mean`` and ``<q>_std`` over runs."""
    frame = prepare_validation(records)
    check_energy(frame, "validation records")
    runs = run_energy(frame, VAL_RUN_KEYS)
    return sort_by_policy(mean_std(runs, ["scenario", "policy"], RUN_ENERGY_NAMES, "n_runs"),
                          ["scenario"])


def run_counts(records: pd.DataFrame) -> pd.DataFrame:
    """Runs per scenario and policy (columns scenario, policy, n_runs)."""
    frame = prepare_validation(records)
    runs = frame.drop_duplicates(list(VAL_RUN_KEYS))
    counts = runs.groupby(["scenario", "policy"], sort=True).size().rename("n_runs")
    return sort_by_policy(counts.reset_index(), ["scenario"])


def stream_part(fraction: np.ndarray, parts: int) -> np.ndarray:
    """The part 1..``parts`` of the stream each fraction falls in: (k-1)/parts < f <= k/parts."""
    return np.clip(np.ceil(fraction * parts - TOL), 1, parts).astype(int)


def headroom_share(records: pd.DataFrame, parts: int = 4) -> pd.DataFrame:
    """The share of the headroom closed: (Control - Reinforced RSS only) / (Control -
    Underlying in-sample), per scenario, policy and part of the stream.

    Only plays with the three errors and Control - Underlying > 0 count. Per run and
    part, the share is the sum over those plays of Control - Reinforced (RSS only)
    divided by the sum of Control - Underlying; 1 means the run's model got as close
    as the in-sample fit, 0 no closer than Control, below 0 worse than Control. The
    stream is cut into ``parts`` equal parts of ``fraction`` (default quarters), and
    a last row per scenario and policy covers the whole stream.

    Columns: scenario, policy, stream_from, stream_to (the part is fractions in
    (stream_from, stream_to]), n_runs (runs with a counted play in the part),
    n_plays_mean (counted plays per run), headroom_m_mean and closed_m_mean (the
    run's mean Control - Underlying and Control - Reinforced over its counted plays,
    averaged over runs), share_mean, share_std (ddof = 1) and share_se
    (std / sqrt(n_runs)).
    """
    frame = prepare_validation(records)
    problem = underlying_problem(frame)
    if problem is not None:
        raise GreenlocError(f"validation records: no headroom without the in-sample "
                            f"Underlying error: {problem}")
    parts = check_positive_int(parts, "parts")
    headroom = (frame["err_control_m"] - frame[UNDERLYING]).to_numpy(dtype=float)
    closed = (frame["err_control_m"] - frame["err_reinforced_rss_m"]).to_numpy(dtype=float)
    counted = np.isfinite(headroom) & np.isfinite(closed) & (headroom > 0)
    plays = frame.loc[counted, list(VAL_RUN_KEYS)].assign(
        headroom=headroom[counted], closed=closed[counted],
        part=stream_part(frame.loc[counted, "fraction"].to_numpy(dtype=float), parts))
    per_run = pd.concat([
        plays.groupby([*VAL_RUN_KEYS, "part"], sort=True).agg(
            headroom_sum=("headroom", "sum"), closed_sum=("closed", "sum"),
            n_plays=("headroom", "size")).reset_index(),
        plays.groupby(list(VAL_RUN_KEYS), sort=True).agg(
            headroom_sum=("headroom", "sum"), closed_sum=("closed", "sum"),
            n_plays=("headroom", "size")).reset_index().assign(part=parts + 1),
    ], ignore_index=True)
    per_run["share"] = per_run["closed_sum"] / per_run["headroom_sum"]
    per_run["headroom_m"] = per_run["headroom_sum"] / per_run["n_plays"]
    per_run["closed_m"] = per_run["closed_sum"] / per_run["n_plays"]
    g = per_run.groupby(["scenario", "policy", "part"], sort=True)
    out = pd.DataFrame({
        "n_runs": g.size(), "n_plays_mean": g["n_plays"].mean(),
        "headroom_m_mean": g["headroom_m"].mean(), "closed_m_mean": g["closed_m"].mean(),
        "share_mean": g["share"].mean(), "share_std": g["share"].std(ddof=1),
    }).reset_index()
    out["share_se"] = out["share_std"] / np.sqrt(out["n_runs"])
    whole = out["part"] > parts
    out.insert(2, "stream_from", np.where(whole, 0.0, (out["part"] - 1) / parts))
    out.insert(3, "stream_to", np.where(whole, 1.0, out["part"] / parts))
    return sort_by_policy(out, ["scenario"], ["part"]).drop(columns="part")


def paired_difference(d: NDArray[np.float64]) -> tuple[float, float, float]:
    """Mean, standard deviation and standard error (``std / sqrt(n)``) of paired
    differences ``d`` (one per run); NaN where ``d`` has too few values (none for the
    mean, one for the others)."""
    n = int(d.size)
    mean = float(d.mean()) if n else math.nan
    std = float(d.std(ddof=1)) if n > 1 else math.nan
    return mean, std, std / math.sqrt(n) if n > 1 else math.nan


def reinforced_vs_control_test(records: pd.DataFrame, scenario: str, *, point: float = 1.0,
                               window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """Paired comparison per policy at ``point`` (default 100 %) of the stream.

    For each run d = Control - Reinforced (RSS only), both read as in Table 1.
    Columns: policy, n_runs, control_mean_m, reinforced_rss_mean_m, mean_diff_m,
    std_diff_m, se_m (std / sqrt(n)), t (mean / se) and ``exceeds_2se``: True when
    the mean difference is above twice its standard error (Reinforced better).
    """
    frame = pick(prepare_validation(records), "scenario", str(scenario), "scenario")
    values = at_points(frame, (point,), window)
    rows = []
    for policy in order_policies(list(frame["policy"].unique())):
        sub = values[values["policy"] == policy]
        sub = sub.dropna(subset=["err_control_m", "err_reinforced_rss_m"])
        d = (sub["err_control_m"] - sub["err_reinforced_rss_m"]).to_numpy(dtype=float)
        n = int(d.size)
        mean, std, se = paired_difference(d)
        if n < 2:
            t = math.nan
        elif se > 0:
            t = mean / se
        else:
            t = math.copysign(math.inf, mean) if mean != 0 else math.nan
        rows.append({
            "policy": policy, "n_runs": n,
            "control_mean_m": float(sub["err_control_m"].mean()) if n else math.nan,
            "reinforced_rss_mean_m": float(sub["err_reinforced_rss_m"].mean()) if n else math.nan,
            "mean_diff_m": mean, "std_diff_m": std, "se_m": se, "t": float(t),
            "exceeds_2se": bool(n > 1 and mean > 2 * se),
        })
    return pd.DataFrame(rows)


def oracle_use(records: pd.DataFrame) -> pd.DataFrame:
    """Per scenario and policy: runs, plays per run, the share of all plays in S1 and
    the oracle seconds per run (mean and std over runs)."""
    frame = prepare_validation(records, ("oracle_seconds",))
    per_run = frame.groupby(list(VAL_RUN_KEYS), sort=True).agg(
        plays=("play", "count"), dependence=("in_s1", "mean"),
        oracle_seconds=("oracle_seconds", "sum"),
    ).reset_index()
    g = per_run.groupby(["scenario", "policy"], sort=True)
    out = pd.DataFrame({
        "n_runs": g.size(), "plays_per_run": g["plays"].mean(),
        "dependence_mean": g["dependence"].mean(), "dependence_std": g["dependence"].std(ddof=1),
        "oracle_seconds_mean": g["oracle_seconds"].mean(),
        "oracle_seconds_std": g["oracle_seconds"].std(ddof=1),
    }).reset_index()
    return sort_by_policy(out, ["scenario"])


def validation_tradeoff(records: pd.DataFrame, scenario: str, *,
                        window: float = DEFAULT_WINDOW,
                        error: str = "err_reinforced_m") -> pd.DataFrame:
    """Per policy of ``scenario``, the error at 100 % of the stream (read as in Table 1)
    against the energy of the whole stream (see :func:`tradeoff`); a run that never
    reaches 100 % is left out. With room accuracy in the records, the model's accuracy
    read the same way is in ``accuracy_mean`` and ``accuracy_std``."""
    if error not in VAL_ERRORS:
        raise GreenlocError(f"error must be one of {', '.join(VAL_ERRORS)}, not {error!r}")
    frame = pick(prepare_validation(records), "scenario", str(scenario), "scenario")
    check_energy(frame, "validation records")
    ends = at_points(frame, (1.0,), window)
    runs = ends.merge(run_energy(frame, VAL_RUN_KEYS), on=list(VAL_RUN_KEYS))
    accuracy = ACCURACY[error] if ACCURACY[error] in runs.columns else None
    return tradeoff(runs, error, accuracy)


def run_share_and_accuracy(frame: pd.DataFrame) -> pd.DataFrame:
    """Per run (scenario, policy, run): ``dependence`` (the share of its plays in S1), the
    system output's error ``err_m`` (mean over plays) and room accuracy ``acc`` (the share
    of the labelled windows in the right room, plays weighted by ``n_labelled``; NaN
    without accuracy in the records), over the whole stream."""
    has_acc = "acc_reinforced" in frame.columns and "n_labelled" in frame.columns
    w = frame["n_labelled"].to_numpy(float) if has_acc else np.zeros(len(frame))
    a = frame["acc_reinforced"].to_numpy(float) if has_acc else np.full(len(frame), np.nan)
    ok = np.isfinite(a) & (w > 0)
    tmp = frame[list(VAL_RUN_KEYS)].assign(
        s1=frame["in_s1"].astype(float), err=frame["err_reinforced_m"].astype(float),
        aw=np.where(ok, a * w, 0.0), w=np.where(ok, w, 0.0))
    g = tmp.groupby(list(VAL_RUN_KEYS), sort=True)
    out = pd.DataFrame({"dependence": g["s1"].mean(), "err_m": g["err"].mean(),
                        "acc": g["aw"].sum() / g["w"].sum().replace(0.0, np.nan)})
    return out.reset_index()


def duty_cycle_comparison(records: pd.DataFrame) -> pd.DataFrame:
    """Each learning policy against the duty cycle matched to its energy, run by run.

    The records' ``duty-cycle@<policy>`` runs turned the oracles on in as many plays
    as ``<policy>`` did in the same run
    (:func:`greenloc.experiments.validation.matched_duty_cycle`),
    over the same plays. Per scenario and policy with such a peer, over the runs both
    hold: ``n_runs``; the policy's and the timer's dependence, average power (W),
    whole-stream error of the system output (m) and room accuracy; the paired
    differences timer - policy in error (``err_gain_m``: positive when the policy is
    more accurate) and policy - timer in accuracy (``acc_gain``), each with its
    standard error over runs (``_se``), and ``verdict``: ``"policy"`` when the
    policy's error gain exceeds twice its standard error, ``"timer"`` when the
    timer's does, else ``"tie"``.
    """
    frame = prepare_validation(records)
    runs = run_share_and_accuracy(frame)
    if unusable(frame, ENERGY, complete=True) is None:
        runs = runs.merge(run_energy(frame, VAL_RUN_KEYS)[[*VAL_RUN_KEYS, "power_w"]],
                          on=list(VAL_RUN_KEYS))
    else:
        runs = runs.assign(power_w=np.nan)
    rows = []
    for scenario, sub in runs.groupby("scenario", sort=True):
        for policy in order_policies(list(sub["policy"].unique())):
            peer = f"{DUTY_CYCLE_PREFIX}{policy}"
            if peer not in set(sub["policy"]):
                continue
            both = sub[sub["policy"] == policy].merge(
                sub[sub["policy"] == peer], on=["scenario", "run"], suffixes=("", "_timer"))
            n = len(both)
            err_gain = (both["err_m_timer"] - both["err_m"]).to_numpy(float)
            acc_gain = (both["acc"] - both["acc_timer"]).to_numpy(float)
            row: dict[str, Any] = {"scenario": scenario, "policy": policy, "n_runs": n}
            for q in ("dependence", "power_w", "err_m", "acc"):
                row[q] = float(both[q].mean())
                row[f"{q}_timer"] = float(both[f"{q}_timer"].mean())
            for name, d in (("err_gain_m", err_gain), ("acc_gain", acc_gain)):
                row[name], _, row[f"{name}_se"] = paired_difference(d[np.isfinite(d)])
            gain, se = row["err_gain_m"], row["err_gain_m_se"]
            row["verdict"] = ("policy" if n > 1 and gain > 2 * se else
                              "timer" if n > 1 and gain < -2 * se else "tie")
            rows.append(row)
    columns = ["scenario", "policy", "n_runs", *(f"{q}{t}" for q in ("dependence", "power_w",
               "err_m", "acc") for t in ("", "_timer")), "err_gain_m", "err_gain_m_se",
               "acc_gain", "acc_gain_se", "verdict"]
    return pd.DataFrame(rows, columns=columns)


def stream_matrix(frame: pd.DataFrame, col: str, x: str, bins: int) -> pd.DataFrame:
    """Runs x positions matrix of ``col``: per play (1-based), or per bin of the stream
    (the mean of the run's plays whose fraction falls in the bin, at the bin's end in %)."""
    if x == "play":
        pos = frame["play"].astype(float) + 1.0
    else:
        part = stream_part(frame["fraction"].to_numpy(dtype=float), bins)
        pos = pd.Series(part / bins * 100.0, index=frame.index)
    tmp = frame.assign(_x=pos)
    return tmp.pivot_table(index=list(VAL_RUN_KEYS), columns="_x", values=col,
                           aggfunc="mean", observed=True)


def select_validation(records: pd.DataFrame, policy: str, scenario: str) -> pd.DataFrame:
    """Checked validation records of one policy in one scenario."""
    frame = pick(prepare_validation(records), "scenario", str(scenario), "scenario")
    return pick(frame, "policy", policy, "policy")
