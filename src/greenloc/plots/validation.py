"""Tables, figures and the report of the SPHERE validation (paper section 5).

Input: per-play records, one row per run and play, with the columns of
:data:`VAL_REQUIRED` (see ``docs/reports.md``). A run is the rows sharing
``(scenario, policy, run)``; ``fraction`` is the share of the run's test stream
processed once the play is done.

The reading of "at 25 % / 50 % / 100 % of the test stream" (paper Tables 1-2):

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
Means and stds are over runs (std with ddof = 1, as MATLAB's ``std``).
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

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
from greenloc.plots.simulation import (
    BAND_TEXT,
    STYLES,
    Band,
    _band_from,
    _caption,
    _check_band,
    _config_markdown,
    _new_figure,
    _order_policies,
    _plot_line,
    figure_stem,
)

ERROR_COLUMNS = ("err_control_m", "err_reinforced_m", "err_reinforced_rss_m")
"""The three distance errors of a validation play, in metres."""

RUN_KEYS = ("scenario", "policy", "run")
"""The columns that identify a run."""

VAL_REQUIRED = (*RUN_KEYS, "play", "fraction", "mode", *ERROR_COLUMNS)
"""Columns the validation tables and figures need (``oracle_seconds`` is needed by
:func:`oracle_use` only)."""

MODELS = {
    "err_control_m": "Control",
    "err_reinforced_m": "Reinforced",
    "err_reinforced_rss_m": "Reinforced (RSS only)",
}
"""Table 1 model names: Reinforced is the system output (oracle-fused in S1), as
the paper's Reinforced row; Reinforced (RSS only) is the re-estimated model alone."""

PAPER_MODEL = {"Control": "Control", "Reinforced": "Reinforced",
               "Reinforced (RSS only)": "Reinforced"}
"""Which of the paper's Table 1 rows is laid beside each of ours (the paper has one
Reinforced row; it is laid beside both of our readings)."""

DEFAULT_WINDOW = 0.1
"""Default Table 1 window, as a share of the test stream."""

_TOL = 1e-9


# --------------------------------------------------------------------------- checks


def _prepare(records: object, extra: Sequence[str] = ()) -> pd.DataFrame:
    frame = check_records(records, (*VAL_REQUIRED, *extra), "validation records")
    out = frame.copy()
    out["in_s1"] = check_modes(out, "validation records")
    out["scenario"] = out["scenario"].astype(str)
    out["policy"] = out["policy"].astype(str)
    frac = out["fraction"].astype(float)
    if (frac.isna() | (frac <= 0) | (frac > 1 + _TOL)).any():
        raise GreenlocError("validation records: column 'fraction' must lie in (0, 1]")
    if out["play"].isna().any() or out["run"].isna().any():
        raise GreenlocError("validation records: columns 'play' and 'run' must be complete")
    dup = out.duplicated([*RUN_KEYS, "play"])
    if dup.any():
        first = out.loc[dup, [*RUN_KEYS, "play"]].iloc[0].to_dict()
        raise GreenlocError(
            f"validation records: {int(dup.sum())} duplicated play row(s), e.g. {first}"
        )
    return out.sort_values([*RUN_KEYS, "play"]).reset_index(drop=True)


def _check_points(points: Sequence[float]) -> tuple[float, ...]:
    try:
        pts = tuple(float(p) for p in points)
    except (TypeError, ValueError) as exc:
        raise GreenlocError(f"points must be numbers in (0, 1], not {points!r}") from exc
    if not pts or any(not (0 < p <= 1) for p in pts):
        raise GreenlocError(f"points must be numbers in (0, 1], not {points!r}")
    return pts


def _check_window(window: float) -> float:
    if not (isinstance(window, int | float) and 0 <= window <= 1):
        raise GreenlocError(f"window must be a share of the stream in [0, 1], not {window!r}")
    return float(window)


def _pick(frame: pd.DataFrame, column: str, value: str, what: str) -> pd.DataFrame:
    have = sorted(frame[column].unique())
    if value not in have:
        raise GreenlocError(
            f"no validation records for {what} {value!r}; the records hold {', '.join(have)}"
        )
    return frame[frame[column] == value]


def point_label(point: float) -> str:
    """``25``, ``50``, ``100``, ``33.3``: the column label of a point of the stream."""
    return f"{point * 100:.3g}" if point * 100 != round(point * 100) else f"{point * 100:.0f}"


# --------------------------------------------------------------------------- points


def at_points(records: pd.DataFrame, points: Sequence[float] = paper.POINTS,
              window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """One row per run and point: the point play, its S1 indicator, and each error
    averaged over the window of plays ending at the point play.

    Columns: scenario, policy, run, point, play (the point play), fraction (its
    fraction), in_s1 (bool), n_window (plays averaged), and the three errors.
    """
    frame = records if "in_s1" in records.columns else _prepare(records)
    pts = _check_points(points)
    window = _check_window(window)
    rows = []
    for key, run in frame.groupby(list(RUN_KEYS), sort=True):
        frac = run["fraction"].to_numpy(dtype=float)
        errs = run[list(ERROR_COLUMNS)].to_numpy(dtype=float)
        plays = run["play"].to_numpy()
        s1 = run["in_s1"].to_numpy(dtype=bool)
        for p in pts:
            reached = np.flatnonzero(frac >= p - _TOL)
            if reached.size == 0:
                continue
            i = int(reached[0])
            in_window = (frac > p - window + _TOL) & (np.arange(len(frac)) <= i)
            in_window[i] = True
            with warnings.catch_warnings():
                # an all-NaN window (no scored step) gives NaN, silently
                warnings.simplefilter("ignore", category=RuntimeWarning)
                means = np.nanmean(errs[in_window], axis=0)
            row = dict(zip(RUN_KEYS, key, strict=True))
            row.update(point=p, play=plays[i], fraction=frac[i], in_s1=bool(s1[i]),
                       n_window=int(in_window.sum()))
            row.update(dict(zip(ERROR_COLUMNS, map(float, means), strict=True)))
            rows.append(row)
    columns = [*RUN_KEYS, "point", "play", "fraction", "in_s1", "n_window", *ERROR_COLUMNS]
    return pd.DataFrame(rows, columns=columns)


def _point_columns(values: pd.DataFrame, by: list[str], col: str,
                   pts: tuple[float, ...]) -> pd.DataFrame:
    out = None
    for p in pts:
        sub = values[np.isclose(values["point"], p, atol=_TOL)]
        g = sub.groupby(by, sort=True)[col]
        lab = point_label(p)
        part = pd.DataFrame({f"p{lab}_mean": g.mean(), f"p{lab}_std": g.std(ddof=1),
                             f"p{lab}_n": g.count()})
        out = part if out is None else out.join(part, how="outer")
    assert out is not None
    for p in pts:
        lab = point_label(p)
        out[f"p{lab}_n"] = out[f"p{lab}_n"].fillna(0).astype(int)
    return out.reset_index()


def _sort(frame: pd.DataFrame, extra: Sequence[str] = ()) -> pd.DataFrame:
    order = {p: i for i, p in enumerate(_order_policies(list(frame["policy"].unique())))}
    out = frame.assign(_o=frame["policy"].map(order))
    return out.sort_values(["scenario", "_o", *extra], kind="stable").drop(columns="_o") \
        .reset_index(drop=True)


def table1(records: pd.DataFrame, points: Sequence[float] = paper.POINTS, *,
           window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """Paper Table 1: distance error (m) per scenario, policy and model at points of
    the test stream, mean and std over runs.

    Rows: (scenario, policy, model) with model Control, Reinforced (system output)
    and Reinforced (RSS only). Columns ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` for
    each point (P = 25, 50, 100). See the module docstring for the window reading.
    """
    frame = _prepare(records)
    pts = _check_points(points)
    values = at_points(frame, pts, window)
    parts = []
    for col, model in MODELS.items():
        part = _point_columns(values, ["scenario", "policy"], col, pts)
        part.insert(2, "model", model)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    out["_m"] = out["model"].map({m: i for i, m in enumerate(MODELS.values())})
    return _sort(out, ["_m"]).drop(columns="_m")


def table2(records: pd.DataFrame, points: Sequence[float] = paper.POINTS) -> pd.DataFrame:
    """Paper Table 2: dependence = share of runs in S1 at the point play, mean and std
    over runs of the 0/1 indicator (std with ddof = 1), per scenario and policy.

    Columns ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` for each point.
    """
    frame = _prepare(records)
    pts = _check_points(points)
    values = at_points(frame, pts, window=0.0)
    values["in_s1"] = values["in_s1"].astype(float)
    return _sort(_point_columns(values, ["scenario", "policy"], "in_s1", pts))


def reinforced_vs_control_test(records: pd.DataFrame, scenario: str, *, point: float = 1.0,
                               window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """Paired comparison per policy at ``point`` (default 100 %) of the stream.

    For each run d = Control - Reinforced (RSS only), both read as in Table 1.
    Columns: policy, n_runs, control_mean_m, reinforced_rss_mean_m, mean_diff_m,
    std_diff_m, se_m (std / sqrt(n)), t (mean / se) and ``exceeds_2se``: True when
    the mean difference is above twice its standard error (Reinforced better).
    """
    frame = _pick(_prepare(records), "scenario", str(scenario), "scenario")
    values = at_points(frame, (point,), window)
    rows = []
    for policy in _order_policies(list(frame["policy"].unique())):
        sub = values[values["policy"] == policy]
        sub = sub.dropna(subset=["err_control_m", "err_reinforced_rss_m"])
        d = (sub["err_control_m"] - sub["err_reinforced_rss_m"]).to_numpy(dtype=float)
        n = int(d.size)
        mean = float(d.mean()) if n else math.nan
        std = float(d.std(ddof=1)) if n > 1 else math.nan
        se = std / math.sqrt(n) if n > 1 else math.nan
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
    frame = _prepare(records, ("oracle_seconds",))
    per_run = frame.groupby(list(RUN_KEYS), sort=True).agg(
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
    return _sort(out)


# --------------------------------------------------------------------------- Markdown


def _paper_cell(table: str, policy: str, model: str | None, point: float) -> str:
    idx = next((i for i, q in enumerate(paper.POINTS) if abs(q - point) < _TOL), None)
    if idx is None:
        return "—"
    if table == "1":
        models = paper.TABLE1.get(policy)
        if models is None or model is None or PAPER_MODEL[model] not in models:
            return "—"
        return str(models[PAPER_MODEL[model]][idx])
    row = paper.TABLE2.get(policy)
    return "—" if row is None else str(row[idx])


def _points_of(table: pd.DataFrame) -> list[tuple[str, float]]:
    labs = [m.group(1) for c in table.columns if (m := re.fullmatch(r"p([\d.]+)_mean", c))]
    return [(lab, float(lab) / 100.0) for lab in labs]


def table1_markdown(t1: pd.DataFrame) -> str:
    """Table 1 (from :func:`table1`) as Markdown, one table per scenario, ours beside
    the paper's "mean (std)"."""
    pts = _points_of(t1)
    blocks = []
    for scenario, sub in t1.groupby("scenario", sort=True):
        header = ["Selection", "Model"]
        for lab, _ in pts:
            header += [f"{lab} % ours", f"{lab} % paper"]
        header.append("runs")
        rows = []
        for rec in sub.to_dict("records"):
            row: list[object] = [paper.policy_name(str(rec["policy"])), rec["model"]]
            for lab, p in pts:
                row += [fmt_mean_std(rec[f"p{lab}_mean"], rec[f"p{lab}_std"]),
                        _paper_cell("1", str(rec["policy"]), str(rec["model"]), p)]
            row.append(max(int(rec[f"p{lab}_n"]) for lab, _ in pts))
            rows.append(row)
        blocks.append(f"#### Scenario {scenario}: distance error (m), mean (std) over runs\n\n"
                      + markdown_table(header, rows, ["l", "l", *["r"] * (2 * len(pts) + 1)]))
    note = ("\nThe paper reports one Reinforced row; it is laid beside both of our "
            "readings, the system output (Reinforced) and the re-estimated model on RSS "
            "alone (Reinforced (RSS only)). The paper's numbers come from its own protocol "
            f"({paper.PAPER_SEQUENCES} labelled sequences, n = {paper.PAPER_RUNS} runs).\n")
    return "\n".join(blocks) + note


def table2_markdown(t2: pd.DataFrame) -> str:
    """Table 2 (from :func:`table2`) as Markdown, ours beside the paper's."""
    pts = _points_of(t2)
    blocks = []
    for scenario, sub in t2.groupby("scenario", sort=True):
        header = ["Selection"]
        for lab, _ in pts:
            header += [f"{lab} % ours", f"{lab} % paper"]
        header.append("runs")
        rows = []
        for rec in sub.to_dict("records"):
            row: list[object] = [paper.policy_name(str(rec["policy"]))]
            for lab, p in pts:
                row += [fmt_mean_std(rec[f"p{lab}_mean"], rec[f"p{lab}_std"]),
                        _paper_cell("2", str(rec["policy"]), None, p)]
            row.append(max(int(rec[f"p{lab}_n"]) for lab, _ in pts))
            rows.append(row)
        blocks.append(f"#### Scenario {scenario}: share of runs in S1, mean (std) over runs\n\n"
                      + markdown_table(header, rows, ["l", *["r"] * (2 * len(pts) + 1)]))
    return "\n".join(blocks)


def _test_markdown(test: pd.DataFrame, scenario: str, point: float) -> str:
    header = ["Selection", "runs", "Control (m)", "Reinforced RSS only (m)",
              "Control - Reinforced (m)", "s.e. (m)", "> 2 s.e."]
    rows = [[paper.policy_name(str(r["policy"])), r["n_runs"], fmt_num(r["control_mean_m"]),
             fmt_num(r["reinforced_rss_mean_m"]), fmt_num(r["mean_diff_m"]), fmt_num(r["se_m"]),
             "yes" if r["exceeds_2se"] else "no"] for r in test.to_dict("records")]
    sentences = []
    for r in test.to_dict("records"):
        name = paper.policy_name(str(r["policy"]))
        if r["n_runs"] < 2:
            sentences.append(f"- {name}: fewer than two runs, no standard error.")
            continue
        verdict = ("exceeds twice its standard error: the reinforced model is better than "
                   "Control" if r["exceeds_2se"] else "does not exceed twice its standard error")
        sentences.append(
            f"- {name}: Control - Reinforced (RSS only) at {point_label(point)} % of the stream "
            f"is {fmt_num(r['mean_diff_m'])} m (s.e. {fmt_num(r['se_m'])} m, n = {r['n_runs']} "
            f"runs), which {verdict}."
        )
    return (f"#### Scenario {scenario}\n\n" + markdown_table(header, rows,
            ["l", "r", "r", "r", "r", "r", "l"]) + "\n" + "\n".join(sentences) + "\n")


def _oracle_markdown(use: pd.DataFrame) -> str:
    header = ["Scenario", "Selection", "runs", "plays per run", "dependence, whole stream",
              "oracle seconds per run"]
    rows = [[r["scenario"], paper.policy_name(str(r["policy"])), r["n_runs"],
             fmt_num(r["plays_per_run"], 1),
             fmt_mean_std(r["dependence_mean"], r["dependence_std"]),
             fmt_mean_std(r["oracle_seconds_mean"], r["oracle_seconds_std"], 0)]
            for r in use.to_dict("records")]
    return markdown_table(header, rows, ["l", "l", "r", "r", "r", "r"])


# --------------------------------------------------------------------------- figures

XAxis = Literal["fraction", "play"]


def _series(frame: pd.DataFrame, col: str, x: str, bins: int) -> pd.DataFrame:
    """Runs x positions matrix of ``col``: per play, or per bin of the stream (the mean
    of the run's plays whose fraction falls in the bin)."""
    if x == "play":
        pos = frame["play"].astype(float) + 1.0
    else:
        pos = np.clip(np.ceil(frame["fraction"].to_numpy(dtype=float) * bins - _TOL), 1, bins)
        pos = pd.Series(pos / bins * 100.0, index=frame.index)
    tmp = frame.assign(_x=pos)
    return tmp.pivot_table(index=list(RUN_KEYS), columns="_x", values=col, aggfunc="mean",
                           observed=True)


def _stats(matrix: pd.DataFrame, band: str) -> tuple[np.ndarray, ...]:
    return _band_from(matrix.mean(axis=0).to_numpy(dtype=float),
                      matrix.std(axis=0, ddof=1).to_numpy(dtype=float),
                      matrix.count(axis=0).to_numpy(dtype=float), band)


def _check_x(x: str, bins: int) -> None:
    if x not in ("fraction", "play"):
        raise GreenlocError(f"x must be 'fraction' or 'play', not {x!r}")
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
        raise GreenlocError(f"bins must be a positive integer, not {bins!r}")


def _x_text(x: str, bins: int) -> tuple[str, str]:
    if x == "play":
        return "Play", "at each play, over the runs that reach it"
    return ("Share of the test stream processed (%)",
            f"per {100 / bins:g} % bin of the stream (each run's plays in the bin averaged)")


def _run_subset(records: pd.DataFrame, policy: str, scenario: str) -> pd.DataFrame:
    frame = _prepare(records)
    frame = _pick(frame, "scenario", str(scenario), "scenario")
    return _pick(frame, "policy", policy, "policy")


def _mark_points(ax: Any, x: str) -> None:
    if x == "fraction":
        for p in paper.POINTS[:-1]:
            ax.axvline(p * 100, color="0.6", linewidth=0.8, linestyle=":")


def figure_validation_dependence(records: pd.DataFrame, policy: str, scenario: str, *,
                                 x: XAxis = "fraction", bins: int = 20,
                                 band: Band = "std") -> Figure:
    """Dependence on the oracles along the test stream (paper Figs 14, 16, 18).

    Curves: the share of runs in S1 (per bin of the stream, or per play; no band)
    and the cumulative dependence (each run's share of its plays so far in S1) with
    ``band`` over runs, both averaged over runs. Dotted lines mark 25 % and 50 %.
    """
    _check_band(band)
    _check_x(x, bins)
    frame = _run_subset(records, policy, scenario)
    frame = frame.assign(in_s1=frame["in_s1"].astype(float))
    frame["cum"] = frame.groupby(list(RUN_KEYS))["in_s1"].transform(
        lambda s: s.expanding().mean()
    )
    share = _series(frame, "in_s1", x, bins)
    cum = _series(frame, "cum", x, bins)
    xs = np.asarray(share.columns, dtype=float)
    fig, ax = _new_figure()
    _plot_line(ax, xs, _stats(share, band), "Share of runs in S1", color="tab:orange",
               band_alpha=None)
    _plot_line(ax, xs, _stats(cum, band), "Cumulative dependence", color="tab:purple",
               band_alpha=0.22)
    _mark_points(ax, x)
    xlabel, how = _x_text(x, bins)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Dependence on oracles (share in S1)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Oracle sensors dependence, {paper.policy_name(policy)}, scenario {scenario}")
    ax.legend(fontsize=8, loc="upper right")
    n_runs = frame.drop_duplicates(list(RUN_KEYS)).shape[0]
    _caption(fig, f"SPHERE, scenario {scenario}, {n_runs} runs; mean {how}; band "
             f"(cumulative dependence): {BAND_TEXT[band]} over runs.")
    return fig


def figure_validation_error(records: pd.DataFrame, policy: str, scenario: str, *,
                            x: XAxis = "fraction", bins: int = 20, band: Band = "std",
                            show_rss: bool = True) -> Figure:
    """Control vs Reinforced distance error along the test stream (paper Figs 15, 17, 19).

    Curves: Control, Reinforced (system output, oracle-fused in S1) and, when
    ``show_rss``, Reinforced (RSS only), averaged over runs (per bin of the stream
    or per play) with ``band`` over runs.
    """
    _check_band(band)
    _check_x(x, bins)
    frame = _run_subset(records, policy, scenario)
    fig, ax = _new_figure()
    cols = ["err_control_m", "err_reinforced_m"] + (["err_reinforced_rss_m"] if show_rss else [])
    styles = {"err_control_m": STYLES["err_control_m"],
              "err_reinforced_m": {"color": "tab:blue", "linestyle": "-"},
              "err_reinforced_rss_m": {"color": "tab:cyan", "linestyle": "--"}}
    labels = {"err_control_m": "Control", "err_reinforced_m": "Reinforced (system output)",
              "err_reinforced_rss_m": "Reinforced (RSS only)"}
    for col in cols:
        matrix = _series(frame, col, x, bins)
        _plot_line(ax, np.asarray(matrix.columns, dtype=float), _stats(matrix, band),
                   labels[col], band_alpha=0.15 if col != "err_reinforced_rss_m" else 0.08,
                   **styles[col])
    _mark_points(ax, x)
    xlabel, how = _x_text(x, bins)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Distance error (m)")
    ax.set_ylim(bottom=0)
    ax.set_title(f"Distance error, {paper.policy_name(policy)}, scenario {scenario}")
    ax.legend(fontsize=8, loc="best")
    n_runs = frame.drop_duplicates(list(RUN_KEYS)).shape[0]
    _caption(fig, f"SPHERE, scenario {scenario}, {n_runs} runs; mean {how}; band: "
             f"{BAND_TEXT[band]} over runs.")
    return fig


# --------------------------------------------------------------------------- report


def write_validation_report(records: pd.DataFrame, out_dir: str | Path,
                            config: Mapping[str, Any] | None = None, notes: str = "", *,
                            points: Sequence[float] = paper.POINTS,
                            window: float = DEFAULT_WINDOW, x: XAxis = "fraction",
                            bins: int = 20, band: Band = "std",
                            formats: tuple[str, ...] = ("png", "pdf")) -> Path:
    """Write the validation report into ``out_dir`` and return the path of report.md.

    Files: ``table1.csv``, ``table2.csv``, ``table1.md``, ``table2.md`` (ours beside
    the paper's), ``paired_test.csv`` (:func:`reinforced_vs_control_test` per
    scenario), ``oracle_use.csv`` (when the records have ``oracle_seconds``),
    ``figures/fig14_dependence_<policy>_<scenario>.png|pdf`` .. ``fig19_error_...``
    and ``report.md`` with the tables, the paired test, the figures and ``notes``.
    Every file is written atomically; the records are checked first.
    """
    _check_band(band)
    _check_x(x, bins)
    frame = _prepare(records)
    pts = _check_points(points)
    window = _check_window(window)
    out = Path(out_dir)
    fig_dir = out / "figures"
    t1 = table1(frame, pts, window=window)
    t2 = table2(frame, pts)
    scenarios = sorted(frame["scenario"].unique())
    tests = {s: reinforced_vs_control_test(frame, s, window=window) for s in scenarios}
    paired = pd.concat([t.assign(scenario=s) for s, t in tests.items()], ignore_index=True)
    paired = paired[["scenario", *[c for c in paired.columns if c != "scenario"]]]
    t1_md, t2_md = table1_markdown(t1), table2_markdown(t2)

    write_csv(out / "table1.csv", t1)
    write_csv(out / "table2.csv", t2)
    write_text(out / "table1.md", "### Table 1: SPHERE distance error\n\n" + t1_md)
    write_text(out / "table2.md", "### Table 2: SPHERE dependence on oracles\n\n" + t2_md)
    write_csv(out / "paired_test.csv", paired)
    use_md = ""
    if "oracle_seconds" in frame.columns:
        use = oracle_use(frame)
        write_csv(out / "oracle_use.csv", use)
        use_md = "## Oracle use\n\n" + _oracle_markdown(use)

    figure_md: list[str] = []
    for scenario in scenarios:
        figure_md.append(f"### Scenario {scenario}\n")
        sub = frame[frame["scenario"] == scenario]
        for policy in _order_policies(list(sub["policy"].unique())):
            name = paper.policy_name(policy)
            for kind, title in (("validation_dependence", f"Oracle sensors dependence, {name}"),
                                ("validation_error", f"Distance error, {name}")):
                if kind == "validation_dependence":
                    fig = figure_validation_dependence(sub, policy, scenario, x=x, bins=bins,
                                                       band=band)
                else:
                    fig = figure_validation_error(sub, policy, scenario, x=x, bins=bins,
                                                  band=band)
                slug = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in scenario)
                paths = save_figure(fig, fig_dir / figure_stem(kind, policy, slug), formats)
                number = paper.figure_number(kind, policy)
                ref = f" (paper Fig. {number})" if number is not None else ""
                links = ", ".join(f"[{p.suffix[1:].upper()}](figures/{p.name})" for p in paths)
                png = next((p for p in paths if p.suffix == ".png"), None)
                if png is not None:
                    figure_md.append(f"![{title}, scenario {scenario}](figures/{png.name})\n")
                figure_md.append(f"*{title}, scenario {scenario}{ref}.* {links}\n")

    run_counts = frame.drop_duplicates(list(RUN_KEYS)).groupby(["scenario", "policy"]).size()
    runs_text = "; ".join(
        f"scenario {s}: " + ", ".join(
            f"{paper.policy_name(p)} {int(run_counts[(s, p)])}"
            for p in _order_policies([q for (t, q) in run_counts.index if t == s])
        )
        for s in scenarios
    )
    lines = [
        "# greenloc SPHERE validation: report\n",
        "Reproduction of section 5 of Kozlowski et al. (2018) on the public SPHERE "
        "Challenge data.\n",
        f"- records: {len(frame)} plays; runs per scenario/policy: {runs_text}",
        f"- points of the test stream: {', '.join(point_label(p) + ' %' for p in pts)}; "
        "the point play of a run is its first play whose fraction of the stream reaches "
        "the point",
        f"- Table 1 errors: mean over the plays in the last {fmt_num(window * 100, 0)} % of "
        "the stream up to the point play (a window of 0 means the point play alone); "
        "Table 2 dependence: the 0/1 state of the point play; mean and std (ddof = 1) "
        "over runs",
        f"- figures: {_x_text(x, bins)[1]}; bands {BAND_TEXT[band]} over runs",
        "- Reinforced is the system output (fused with the cameras in S1); Reinforced "
        "(RSS only) is the re-estimated model on RSS alone\n",
        "## Configuration\n",
        _config_markdown(config),
        "## Notes\n",
        (notes.strip() + "\n") if notes.strip() else "No notes were passed.\n",
        "## Table 1: distance error (m)\n",
        "Also in [table1.md](table1.md) and [table1.csv](table1.csv).\n",
        t1_md,
        "## Table 2: dependence on the oracles\n",
        "Also in [table2.md](table2.md) and [table2.csv](table2.csv).\n",
        t2_md,
        "## Reinforced (RSS only) against Control at 100 % of the stream\n",
        "Per run, d = Control - Reinforced (RSS only), both read as in Table 1; the mean of "
        "d over runs is compared with twice its standard error. Also in "
        "[paired_test.csv](paired_test.csv).\n",
        *(_test_markdown(tests[s], s, 1.0) for s in scenarios),
        use_md,
        "## Figures\n",
        "The paper's SPHERE figures are numbered 14-19 as in the project's specification "
        "(in the LaTeX source they are the 11th-16th figure captions, labels "
        "fig:sc_g_dep .. fig:sc_sm_per).\n",
        *figure_md,
    ]
    return write_text(out / "report.md", "\n".join(lines))
