"""Tables, figures and the report of the simulation study (paper section 4).

Input: per-play records, one row per play, with the columns of
:data:`SIM_REQUIRED` (see ``docs/reports.md``). A *layout run* (the unit of every
statistic here) is one layout of one configuration under one policy: the rows
sharing ``(n_aps, n_cells, coverage, policy, layout)``, one per play.

Aggregation, everywhere in this module:

- errors of a layout run "at the end" are the mean over its last ``last_plays``
  plays (default 10, the largest play indices it has);
- the dependence of a layout run is its share of plays in S1;
- means and standard deviations are taken over layout runs (std with ddof = 1,
  as MATLAB's ``std``; NaN when there is a single layout run);
- bands are +-1 std over layout runs (``band="std"``, the default) or the 95 %
  confidence interval of the mean, +-1.96 std / sqrt(n) (``band="ci95"``).

Figures pool over every configuration left after the optional ``where`` filter:
each (n_aps, n_cells, layout) counts once, and the figure's caption says what was
pooled.
"""

from __future__ import annotations

import json
import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from pandas.api.typing import DataFrameGroupBy

from greenloc.errors import GreenlocError
from greenloc.plots import paper
from greenloc.plots._io import (
    check_modes,
    check_records,
    fmt_mean_std,
    fmt_num,
    markdown_table,
    save_figure,
    write_csv,
    write_text,
)

CONFIG_KEYS = ("n_aps", "n_cells", "coverage", "policy")
"""The columns that identify a configuration of the sweep."""

UNIT_KEYS = (*CONFIG_KEYS, "layout")
"""The columns that identify a layout run (the unit of every statistic)."""

ERROR_COLUMNS = ("err_underlying_m", "err_control_m", "err_reinforced_rss_m", "err_reinforced_m")
"""The four distance errors of a play, in metres."""

SIM_REQUIRED = (*UNIT_KEYS, "play", "mode", *ERROR_COLUMNS)
"""Columns the simulation functions need (``error_t``, ``reward`` and
``oracles_on`` may be present and are ignored)."""

LABELS = {
    "err_underlying_m": "Underlying",
    "err_control_m": "Control",
    "err_reinforced_rss_m": "Reinforced (RSS only)",
    "err_reinforced_m": "Reinforced (system output)",
    "improvement_m": "Improvement (Control - Reinforced RSS only)",
    "dependence": "Dependence",
}
"""Display names of the measured quantities."""

STYLES: dict[str, dict[str, Any]] = {
    "err_control_m": {"color": "tab:red", "linestyle": "-"},
    "err_reinforced_rss_m": {"color": "tab:blue", "linestyle": "-"},
    "err_reinforced_m": {"color": "tab:blue", "linestyle": "--"},
    "err_underlying_m": {"color": "tab:green", "linestyle": "-"},
}

Band = Literal["std", "ci95"]
BAND_TEXT = {"std": "±1 std", "ci95": "95 % CI of the mean"}

Where = Mapping[str, Any] | str | None
"""A filter on records: a dict ``{column: value or list of values}`` (floats are
compared with a tolerance) or a :meth:`pandas.DataFrame.query` string."""


# --------------------------------------------------------------------------- checks


def _check_band(band: str) -> None:
    if band not in BAND_TEXT:
        raise GreenlocError(f"band must be one of {', '.join(BAND_TEXT)}, not {band!r}")


def _check_positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise GreenlocError(f"{name} must be a positive integer, not {value!r}")
    return int(value)


def _prepare(records: object) -> pd.DataFrame:
    """Check simulation records and return a copy with a boolean ``in_s1`` column."""
    frame = check_records(records, SIM_REQUIRED, "simulation records")
    out = frame.copy()
    out["in_s1"] = check_modes(out, "simulation records")
    for col in ("play", "layout", "n_aps", "n_cells"):
        if out[col].isna().any():
            raise GreenlocError(f"simulation records: column {col!r} has missing values")
    if (out["play"] < 0).any():
        raise GreenlocError("simulation records: column 'play' must be 0-based (>= 0)")
    cov = out["coverage"].astype(float)
    if ((cov <= 0) | (cov > 1 + 1e-9) | cov.isna()).any():
        raise GreenlocError("simulation records: column 'coverage' must lie in (0, 1]")
    out["policy"] = out["policy"].astype(str)
    dup = out.duplicated([*UNIT_KEYS, "play"])
    if dup.any():
        first = out.loc[dup, [*UNIT_KEYS, "play"]].iloc[0].to_dict()
        raise GreenlocError(
            f"simulation records: {int(dup.sum())} duplicated play row(s), e.g. {first}"
        )
    return out


def _apply_where(frame: pd.DataFrame, where: Where) -> pd.DataFrame:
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
                    hit |= np.isclose(arr, float(v), rtol=0.0, atol=1e-9)
                mask &= hit
            else:
                mask &= series.isin(values)
        out = frame[mask.to_numpy()]
    if out.empty:
        raise GreenlocError(f"no records match the filter {describe_where(where)}")
    return out


def describe_where(where: Where) -> str:
    """A short human text for a filter (used in captions)."""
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


def _select(records: object, policy: str | None, where: Where) -> pd.DataFrame:
    frame = _prepare(records)
    if policy is not None:
        policies = sorted(frame["policy"].unique())
        if policy not in policies:
            raise GreenlocError(
                f"no simulation records for policy {policy!r}; "
                f"the records hold {', '.join(policies)}"
            )
        frame = frame[frame["policy"] == policy]
    return _apply_where(frame, where)


def _order_policies(policies: Sequence[str]) -> list[str]:
    known = [p for p in paper.POLICIES if p in policies]
    return known + sorted(p for p in set(policies) if p not in paper.POLICIES)


# --------------------------------------------------------------------------- units


def layout_runs(records: pd.DataFrame, last_plays: int = 10) -> pd.DataFrame:
    """One row per layout run: the errors averaged over its last ``last_plays`` plays,
    ``improvement_m`` (Control - Reinforced RSS only over the same plays), the
    dependence (share of all its plays in S1) and ``n_plays``."""
    frame = records if "in_s1" in records.columns else _prepare(records)
    last_plays = _check_positive_int(last_plays, "last_plays")
    ordered = frame.sort_values([*UNIT_KEYS, "play"])
    groups = ordered.groupby(list(UNIT_KEYS), sort=True)
    tail = groups.tail(last_plays).groupby(list(UNIT_KEYS), sort=True)
    units = tail[list(ERROR_COLUMNS)].mean()
    units["improvement_m"] = units["err_control_m"] - units["err_reinforced_rss_m"]
    units["dependence"] = groups["in_s1"].mean().astype(float)
    units["n_plays"] = groups["play"].count()
    return units.reset_index()


def _mean_std(frame: pd.DataFrame, by: list[str], columns: Sequence[str]) -> pd.DataFrame:
    grouped = frame.groupby(by, sort=True)
    parts: dict[str, pd.Series] = {"n_layouts": grouped.size()}
    for col in columns:
        parts[f"{col}_mean"] = grouped[col].mean()
        parts[f"{col}_std"] = grouped[col].std(ddof=1)
    return pd.DataFrame(parts).reset_index()


def summarise_simulation(records: pd.DataFrame, last_plays: int = 10,
                         by: Sequence[str] = CONFIG_KEYS) -> pd.DataFrame:
    """Per configuration, the mean and std over layouts of each distance error at the
    end of the run and of the dependence.

    Each layout run contributes the mean of each error over its last ``last_plays``
    plays and its share of plays in S1 (all plays). Columns: the ``by`` keys,
    ``n_layouts``, then ``<q>_mean`` and ``<q>_std`` for q in ``err_underlying_m``,
    ``err_control_m``, ``err_reinforced_rss_m``, ``err_reinforced_m``,
    ``improvement_m`` and ``dependence``. ``by`` may be any subset of the
    configuration keys (the others are pooled, every layout run counting once).
    """
    frame = _prepare(records)
    by = list(by)
    unknown = [k for k in by if k not in CONFIG_KEYS]
    if unknown:
        raise GreenlocError(
            f"summarise_simulation groups by configuration keys {', '.join(CONFIG_KEYS)}, "
            f"not {', '.join(unknown)}"
        )
    units = layout_runs(frame, last_plays)
    out = _mean_std(units, by, [*ERROR_COLUMNS, "improvement_m", "dependence"])
    if "policy" in by:
        order = {p: i for i, p in enumerate(_order_policies(list(out["policy"].unique())))}
        out = out.assign(_o=out["policy"].map(order))
        out = out.sort_values(
            ["_o", *[k for k in by if k != "policy"]], kind="stable"
        ).drop(columns="_o")
    return out.reset_index(drop=True)


# --------------------------------------------------------------------------- figures


def _band_from(mean: np.ndarray, std: np.ndarray, n: np.ndarray,
               band: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, lower, upper, n; a missing std (a single run) gives a zero-width band."""
    std = np.where(np.isfinite(std), std, 0.0)
    half = std if band == "std" else 1.96 * std / np.sqrt(np.maximum(n, 1.0))
    return mean, mean - half, mean + half, n


def _band(grouped: DataFrameGroupBy, col: str,
          band: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, lower, upper and n of ``col`` per group."""
    g = grouped[col]
    return _band_from(g.mean().to_numpy(dtype=float), g.std(ddof=1).to_numpy(dtype=float),
                      g.count().to_numpy(dtype=float), band)


def _plot_line(ax: Axes, x: np.ndarray, stats: tuple[np.ndarray, ...], label: str,
               color: str, linestyle: str = "-", band_alpha: float | None = 0.18,
               marker: str | None = None) -> None:
    mean, lo, hi = stats[0], stats[1], stats[2]
    ax.plot(x, mean, color=color, linestyle=linestyle, label=label, linewidth=1.6,
            marker=marker, markersize=3.5)
    if band_alpha:
        ax.fill_between(x, lo, hi, color=color, alpha=band_alpha, linewidth=0)


def _new_figure(width: float = 6.4, height: float = 4.0) -> tuple[Figure, Axes]:
    # A bare Figure needs no pyplot and no GUI backend: it is drawn by Agg (PNG)
    # or the PDF backend at savefig time, and never registered with pyplot.
    fig = Figure(figsize=(width, height), layout="constrained")
    ax = fig.add_subplot()
    ax.grid(True, alpha=0.3)
    return fig, ax


def _caption(fig: Figure, text: str) -> None:
    # supxlabel is laid out by the constrained layout engine, so the caption never
    # overlaps the axes; it is wrapped by hand to the figure's width.
    width = int(fig.get_figwidth() * 17)
    fig.supxlabel("\n".join(textwrap.wrap(text, width)), x=0.01, ha="left",
                  fontsize=7.5, color="0.25")


def _pooled_text(frame: pd.DataFrame, where: Where, exclude: Sequence[str] = ()) -> str:
    units = frame.drop_duplicates(list(UNIT_KEYS))
    parts = []
    for col in ("n_aps", "n_cells", "coverage"):
        if col in exclude:
            continue
        vals = sorted(units[col].unique())
        shown = [f"{v:g}" if isinstance(v, float) else str(v) for v in vals]
        parts.append(f"{col} {{{', '.join(shown)}}}")
    pooled = ", ".join(parts)
    text = f"{len(units)} layout runs" + (f" pooled over {pooled}" if parts else "")
    return text + (f" (filter: {describe_where(where)})" if where is not None else "")


def figure_error_vs_coverage(records: pd.DataFrame, policy: str, where: Where = None, *,
                             last_plays: int = 10, band: Band = "std",
                             show_system: bool = True) -> Figure:
    """Distance error vs oracle coverage for one policy (paper Figs 2-4).

    Each layout run contributes the mean of each error over its last ``last_plays``
    plays; at each coverage the curve is the mean over the layout runs of every
    AP/cell configuration left by ``where`` (each counting once) and the band is
    ``band`` over those runs. Curves: Control, Reinforced (RSS only: the model's own
    quality), Underlying and, when ``show_system``, the system output (Reinforced,
    oracle-fused in S1) dashed without a band.
    """
    _check_band(band)
    frame = _select(records, policy, where)
    units = layout_runs(frame, last_plays)
    grouped = units.groupby("coverage", sort=True)
    x = np.asarray(sorted(units["coverage"].unique()), dtype=float) * 100.0
    fig, ax = _new_figure()
    for col in ("err_control_m", "err_reinforced_rss_m", "err_underlying_m"):
        _plot_line(ax, x, _band(grouped, col, band), LABELS[col], marker="o",
                   **STYLES[col])
    if show_system:
        _plot_line(ax, x, _band(grouped, "err_reinforced_m", band), LABELS["err_reinforced_m"],
                   band_alpha=None, marker=".", **STYLES["err_reinforced_m"])
    ax.set_xlabel("Oracle coverage of the cells (%)")
    ax.set_ylabel("Distance error (m)")
    ax.set_ylim(bottom=0)
    ax.set_title(f"Distance error vs oracle coverage, {paper.policy_name(policy)}")
    ax.legend(fontsize=8, loc="best")
    _caption(fig, f"Mean of the last {last_plays} plays of each layout run, averaged over "
             f"{_pooled_text(frame, where, exclude=('coverage',))}; "
             f"band: {BAND_TEXT[band]} over layout runs.")
    return fig


def _play_matrix(frame: pd.DataFrame, col: str) -> pd.DataFrame:
    """Layout runs x plays matrix of ``col`` (NaN where a run lacks a play)."""
    return frame.pivot_table(index=list(UNIT_KEYS), columns="play", values=col,
                             aggfunc="mean", observed=True)


def _cumulative_share(matrix: pd.DataFrame) -> pd.DataFrame:
    filled = matrix.fillna(0.0).cumsum(axis=1)
    counts = matrix.notna().cumsum(axis=1).replace(0, np.nan)
    return filled / counts


def _matrix_stats(matrix: pd.DataFrame, band: str) -> tuple[np.ndarray, ...]:
    """Per column (play) statistics over the rows (runs) of a matrix."""
    return _band_from(matrix.mean(axis=0).to_numpy(dtype=float),
                      matrix.std(axis=0, ddof=1).to_numpy(dtype=float),
                      matrix.count(axis=0).to_numpy(dtype=float), band)


def figure_dependence_vs_play(records: pd.DataFrame, policy: str, where: Where = None, *,
                              band: Band = "std") -> Figure:
    """Dependence on the oracles vs play for one policy (paper Figs 5, 7, 9).

    Two curves over the layout runs left by ``where``: the share of runs in S1 at
    each play (no band: it is a mean of 0/1 indicators, whose std sqrt(p (1 - p))
    says nothing the share does not), and the cumulative dependence (each run's
    share of plays 1..t in S1, averaged over runs) with ``band`` over layout runs.
    """
    _check_band(band)
    frame = _select(records, policy, where)
    matrix = _play_matrix(frame.assign(in_s1=frame["in_s1"].astype(float)), "in_s1")
    x = np.asarray(matrix.columns, dtype=float) + 1.0
    fig, ax = _new_figure()
    _plot_line(ax, x, _matrix_stats(matrix, band), "Share of runs in S1 at this play",
               color="tab:orange", band_alpha=None)
    _plot_line(ax, x, _matrix_stats(_cumulative_share(matrix), band),
               "Cumulative dependence (plays 1..t)", color="tab:purple", band_alpha=0.22)
    ax.set_xlabel("Play")
    ax.set_ylabel("Dependence on oracles (share in S1)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(x.min(), x.max() if x.max() > x.min() else x.min() + 1)
    ax.set_title(f"Oracle sensors dependence, {paper.policy_name(policy)}")
    ax.legend(fontsize=8, loc="upper right")
    _caption(fig, f"{_pooled_text(frame, where)}; band (cumulative dependence): "
             f"{BAND_TEXT[band]} over layout runs.")
    return fig


def figure_error_vs_play(records: pd.DataFrame, policy: str, where: Where = None, *,
                         band: Band = "std", show_system: bool = True) -> Figure:
    """Control, Reinforced and Underlying distance error vs play (paper Figs 6, 8, 10).

    At each play the curve is the mean over the layout runs left by ``where`` and the
    band is ``band`` over them. Reinforced is the model on RSS alone (solid, with a
    band); the system output (oracle-fused in S1) is dashed when ``show_system``.
    """
    _check_band(band)
    frame = _select(records, policy, where)
    grouped = frame.groupby("play", sort=True)
    x = np.asarray(sorted(frame["play"].unique()), dtype=float) + 1.0
    fig, ax = _new_figure()
    for col in ("err_control_m", "err_reinforced_rss_m", "err_underlying_m"):
        _plot_line(ax, x, _band(grouped, col, band), LABELS[col], **STYLES[col])
    if show_system:
        _plot_line(ax, x, _band(grouped, "err_reinforced_m", band), LABELS["err_reinforced_m"],
                   band_alpha=None, **STYLES["err_reinforced_m"])
    ax.set_xlabel("Play")
    ax.set_ylabel("Distance error (m)")
    ax.set_ylim(bottom=0)
    ax.set_xlim(x.min(), x.max() if x.max() > x.min() else x.min() + 1)
    ax.set_title(f"Distance error vs play, {paper.policy_name(policy)}")
    ax.legend(fontsize=8, loc="best")
    _caption(fig, f"{_pooled_text(frame, where)}; band: {BAND_TEXT[band]} over layout runs.")
    return fig


# --------------------------------------------------------------------------- the paper


def _window_dependence(frame: pd.DataFrame, first: int, last: int) -> tuple[float, int]:
    """Mean over layout runs of each run's share of S1 in plays first..last (1-based)."""
    sub = frame[(frame["play"] >= first - 1) & (frame["play"] <= last - 1)]
    if sub.empty:
        return math.nan, 0
    per_run = sub.groupby(list(UNIT_KEYS))["in_s1"].mean()
    return float(per_run.mean()), int(per_run.size)


def _judge(measured: float, claim: paper.Claim, unit: str, digits: int = 2) -> str:
    if not math.isfinite(measured):
        return "cannot be judged (no data)"
    if claim.accepts(measured):
        return (f"agrees with the paper's \"{claim.text}\" (accepted "
                f"{claim.low:g}-{claim.high:g}{unit})")
    if measured > claim.high:
        off, side = measured - claim.high, "above"
    else:
        off, side = claim.low - measured, "below"
    return (
        f"differs from the paper's \"{claim.text}\": {off:.{digits}f}{unit} {side} the accepted "
        f"{claim.low:g}-{claim.high:g}{unit} ({measured - claim.value:+.{digits}f}{unit} "
        f"from {claim.value:g}{unit})"
    )


def paper_comparison_simulation(records: pd.DataFrame, *, last_plays: int = 10,
                                early: tuple[int, int] = (1, 25),
                                late: tuple[int, int] = (51, 100)) -> pd.DataFrame:
    """Per policy, our simulation numbers beside the paper's claims, with a verdict.

    - ``dependence_plays_a_b``: each layout run's share of plays a..b (1-based,
      inclusive) in S1, averaged over every layout run of the policy (all
      configurations and coverages pooled);
    - ``improvement_max_coverage_m``: Control - Reinforced (RSS only), each over the
      last ``last_plays`` plays of a run, averaged over the runs at the highest
      coverage; ``improvement_mean_over_coverages_m``: the same averaged per coverage,
      then over coverages (each coverage weighing the same);
    - the paper's claims (:mod:`greenloc.plots.paper`), ``dependence_agrees`` (judged
      on the late window) and ``improvement_agrees`` (judged at the highest
      coverage), and a one-sentence ``verdict`` generated from these numbers.
    """
    frame = _prepare(records)
    for name, (a, b) in (("early", early), ("late", late)):
        if not (isinstance(a, int) and isinstance(b, int) and 1 <= a <= b):
            raise GreenlocError(f"{name} must be a 1-based play window (first, last)")
    units = layout_runs(frame, last_plays)
    dep_early_col = f"dependence_plays_{early[0]}_{early[1]}"
    dep_late_col = f"dependence_plays_{late[0]}_{late[1]}"
    rows = []
    for policy in _order_policies(list(frame["policy"].unique())):
        sub = frame[frame["policy"] == policy]
        u = units[units["policy"] == policy]
        dep_early, _ = _window_dependence(sub, *early)
        dep_late, n_late = _window_dependence(sub, *late)
        max_cov = float(u["coverage"].max())
        at_max = u[np.isclose(u["coverage"].astype(float), max_cov, atol=1e-9)]
        imp_max = float(at_max["improvement_m"].mean())
        imp_mean = float(u.groupby("coverage")["improvement_m"].mean().mean())
        dep_claim = paper.SIM_DEPENDENCE_CLAIMS.get(policy)
        imp_claim = paper.SIM_IMPROVEMENT_CLAIMS.get(policy)
        name = paper.policy_name(policy)
        if dep_claim is None or imp_claim is None:
            dep_ok: bool | None = None
            imp_ok: bool | None = None
            verdict = f"{name}: the paper makes no claim for this policy."
        else:
            dep_ok = dep_claim.accepts(dep_late) if math.isfinite(dep_late) else None
            imp_ok = imp_claim.accepts(imp_max) if math.isfinite(imp_max) else None
            dep_text = (
                f"dependence over plays {late[0]}-{late[1]} is {fmt_num(dep_late)}, which "
                + _judge(dep_late, dep_claim, "")
                if n_late
                else f"no layout run reaches plays {late[0]}-{late[1]}, so the dependence "
                "claim cannot be judged"
            )
            verdict = (
                f"{name}: {dep_text}; the improvement at {max_cov * 100:g} % coverage is "
                f"{fmt_num(imp_max)} m, which {_judge(imp_max, imp_claim, ' m')}, and "
                f"{fmt_num(imp_mean)} m averaged over coverages."
            )
        rows.append(
            {
                "policy": policy,
                "n_layouts": len(u),
                dep_early_col: dep_early,
                dep_late_col: dep_late,
                "paper_dependence": dep_claim.text if dep_claim else "",
                "paper_dependence_value": dep_claim.value if dep_claim else math.nan,
                "max_coverage": max_cov,
                "improvement_max_coverage_m": imp_max,
                "improvement_mean_over_coverages_m": imp_mean,
                "paper_improvement": imp_claim.text if imp_claim else "",
                "paper_improvement_m": imp_claim.value if imp_claim else math.nan,
                "dependence_agrees": dep_ok,
                "improvement_agrees": imp_ok,
                "verdict": verdict,
            }
        )
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- report


def summary_markdown(summary: pd.DataFrame) -> str:
    """A summary table (from :func:`summarise_simulation`) as Markdown, 2 decimals,
    each cell "mean (std)"."""
    keys = [k for k in CONFIG_KEYS if k in summary.columns]
    quantities = [*ERROR_COLUMNS, "improvement_m", "dependence"]
    header = [*keys, "layouts", *(LABELS[q] for q in quantities)]
    rows = []
    for rec in summary.to_dict("records"):
        row: list[object] = []
        for k in keys:
            if k == "coverage":
                row.append(f"{float(rec[k]) * 100:g} %")
            elif k == "policy":
                row.append(paper.policy_name(str(rec[k])))
            else:
                row.append(rec[k])
        row.append(rec["n_layouts"])
        row.extend(fmt_mean_std(rec[f"{q}_mean"], rec[f"{q}_std"]) for q in quantities)
        rows.append(row)
    align = ["l" if k == "policy" else "r" for k in keys] + ["r"] * (1 + len(quantities))
    return markdown_table(header, rows, align)


def comparison_markdown(comparison: pd.DataFrame) -> str:
    """The paper comparison (from :func:`paper_comparison_simulation`) as Markdown."""
    dep_cols = [c for c in comparison.columns if c.startswith("dependence_plays_")]
    header = ["Policy", "layout runs",
              *(f"dependence, plays {c.split('_')[2]}-{c.split('_')[3]}" for c in dep_cols),
              "paper: dependence", "improvement at max coverage (m)",
              "improvement, mean over coverages (m)", "paper: improvement"]
    rows = []
    for rec in comparison.to_dict("records"):
        rows.append([paper.policy_name(str(rec["policy"])), rec["n_layouts"],
                     *(fmt_num(rec[c]) for c in dep_cols), rec["paper_dependence"],
                     fmt_num(rec["improvement_max_coverage_m"]),
                     fmt_num(rec["improvement_mean_over_coverages_m"]),
                     rec["paper_improvement"]])
    table = markdown_table(header, rows, ["l", "r", *["r"] * len(dep_cols), "l", "r", "r", "l"])
    sentences = "\n".join(f"- {rec['verdict']}" for rec in comparison.to_dict("records"))
    return table + "\n" + sentences + "\n"


def _config_markdown(config: Mapping[str, Any] | None) -> str:
    if not config:
        return "No configuration was passed to the report writer.\n"
    text = json.dumps(config, indent=2, sort_keys=True, default=str)
    return f"```json\n{text}\n```\n"


def figure_stem(kind: str, policy: str, suffix: str = "") -> str:
    """File stem of a figure: ``figNN_<kind>_<policy>[_<suffix>]`` with the paper's
    figure number NN, or without the number for a policy the paper did not run."""
    slug = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in policy)
    number = paper.figure_number(kind, policy)
    short = kind.removeprefix("validation_")
    stem = f"{short}_{slug}" + (f"_{suffix}" if suffix else "")
    return f"fig{number:02d}_{stem}" if number is not None else stem


def _room_for_improvement(frame: pd.DataFrame, last_plays: int) -> str:
    """Why our improvements in metres differ from the paper's: the Control-Underlying gap."""
    end = frame[frame["play"] >= frame["play"].max() - last_plays + 1]
    control = float(end["err_control_m"].mean())
    underlying = float(end["err_underlying_m"].mean())
    return (
        "**Why the improvements in metres differ.** An improvement is bounded by the gap "
        f"between Control and Underlying, here {control:.2f} m - {underlying:.2f} m = "
        f"{control - underlying:.2f} m on average. The Control model follows the authors' "
        "recipe (MATLAB `awgn(x, 3, 'measured')` on the calibration RSS in dBm), whose noise "
        "power is the mean square of the dBm values over 10^0.3: a noise std of about 0.71 "
        "|RSS|, some 45-50 dB at -65 dBm (docs/simulation.md). The paper's figures are not "
        "available to compare the gap, but an improvement of 0.5-1.5 m implies a Control "
        "much closer to Underlying than this recipe gives; the order of the policies "
        "(Greedy < epsilon-Greedy < Softmax) is the comparable part.\n")


def write_simulation_report(records: pd.DataFrame, out_dir: str | Path,
                            config: Mapping[str, Any] | None = None, *,
                            last_plays: int = 10, band: Band = "std",
                            play_where: Where = None,
                            formats: tuple[str, ...] = ("png", "pdf")) -> Path:
    """Write the simulation report into ``out_dir`` and return the path of report.md.

    Files: ``summary.csv`` (per configuration), ``summary_by_coverage.csv`` (pooled
    over AP/cell configurations), ``paper_comparison.csv``, ``figures/figNN_*.png``
    and ``.pdf`` (Figs 2-4 error vs coverage, Figs 5-10 dependence and error vs play,
    per policy; the per-play figures use ``play_where``, default every record) and
    ``report.md``. Every file is written atomically; the records are checked before
    anything is written.
    """
    _check_band(band)
    frame = _prepare(records)
    out = Path(out_dir)
    fig_dir = out / "figures"
    summary = summarise_simulation(frame, last_plays)
    by_cov = summarise_simulation(frame, last_plays, by=("policy", "coverage"))
    comparison = paper_comparison_simulation(frame, last_plays=last_plays)
    policies = _order_policies(list(frame["policy"].unique()))

    write_csv(out / "summary.csv", summary)
    write_csv(out / "summary_by_coverage.csv", by_cov)
    write_csv(out / "paper_comparison.csv", comparison)

    figure_md: list[str] = []
    for policy in policies:
        name = paper.policy_name(policy)
        items = [
            ("error_vs_coverage",
             lambda p=policy: figure_error_vs_coverage(frame, p, last_plays=last_plays,
                                                       band=band),
             f"Distance error vs oracle coverage, {name}"),
            ("dependence",
             lambda p=policy: figure_dependence_vs_play(frame, p, play_where, band=band),
             f"Oracle sensors dependence vs play, {name}"),
            ("error_vs_play",
             lambda p=policy: figure_error_vs_play(frame, p, play_where, band=band),
             f"Distance error vs play, {name}"),
        ]
        figure_md.append(f"### {name}\n")
        for kind, make, title in items:
            stem = figure_stem(kind, policy)
            fig = make()
            paths = save_figure(fig, fig_dir / stem, formats)
            number = paper.figure_number(kind, policy)
            ref = f" (paper Fig. {number})" if number is not None else ""
            links = ", ".join(f"[{p.suffix[1:].upper()}](figures/{p.name})" for p in paths)
            png = next((p for p in paths if p.suffix == ".png"), None)
            if png is not None:
                figure_md.append(f"![{title}](figures/{png.name})\n")
            figure_md.append(f"*{title}{ref}.* {links}\n")

    lines = [
        "# greenloc simulation study: report\n",
        "Reproduction of section 4 of Kozlowski et al. (2018), \"Energy Efficiency in "
        "Reinforcement Learning for Wireless Sensor Networks\".\n",
        f"- records: {len(frame)} plays, {len(summary)} configurations, "
        f"{int(summary['n_layouts'].sum())} layout runs, policies "
        f"{', '.join(paper.policy_name(p) for p in policies)}",
        f"- errors at the end of a run: mean over its last {last_plays} plays; "
        "dependence: share of its plays in S1",
        f"- statistics over layout runs: mean and std (ddof = 1); figure bands: "
        f"{BAND_TEXT[band]}",
        f"- per-play figures: {describe_where(play_where)} "
        "(every AP/cell configuration and coverage pooled unless filtered)",
        "- Reinforced (RSS only) is the re-estimated model on RSS alone (the model's own "
        "quality); Reinforced (system output) is what the system reports (oracle-fused "
        "in S1)\n",
        "## Configuration\n",
        _config_markdown(config),
        "## Comparison with the paper\n",
        f"Paper, section 4: \"{paper.SIM_CLAIM_TEXT}\" Dependence claims: "
        + "; ".join(f"{paper.policy_name(p)} {c.text}"
                    for p, c in paper.SIM_DEPENDENCE_CLAIMS.items())
        + ". The accepted intervals are greenloc's reading of these qualitative claims "
        "(see docs/reports.md).\n",
        comparison_markdown(comparison),
        _room_for_improvement(frame, last_plays),
        "## Summary by policy and coverage\n",
        "Pooled over the AP/cell configurations (each layout run counts once). Each cell: "
        "mean (std) over layout runs; errors in metres.\n",
        summary_markdown(by_cov),
        "## Figures\n",
        *figure_md,
        "## Summary per configuration\n",
        "Also in [summary.csv](summary.csv) (full precision). Each cell: mean (std) "
        "over layouts; errors in metres.\n",
        summary_markdown(summary),
    ]
    return write_text(out / "report.md", "\n".join(lines))
