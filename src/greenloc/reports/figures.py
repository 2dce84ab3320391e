"""Figure builders: bare :class:`matplotlib.figure.Figure` objects, never pyplot.

A bare Figure needs no GUI backend and no global state: it is drawn by Agg (PNG)
or the PDF backend when it is saved, and never registered with pyplot. Each
builder takes records (or a table of :mod:`greenloc.reports.stats`), asks the
statistics for its numbers and only draws them; saving is the study modules' job.

Simulation: Figs 2-4 (error vs coverage), 5, 7, 9 (dependence vs play), 6, 8, 10
(error vs play). SPHERE: Figs 14, 16, 18 (dependence along the stream), 15, 17,
19 (error along the stream). Both: distance error against energy per policy.
"""

from __future__ import annotations

import textwrap
from typing import Any, Literal

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from greenloc.errors import GreenlocError
from greenloc.records import matched_policy
from greenloc.reports import checks, paper, simulation_stats, stats, validation_stats
from greenloc.reports.checks import Where
from greenloc.reports.columns import UNDERLYING, VAL_RUN_KEYS, with_unit
from greenloc.reports.stats import Band, XAxis
from greenloc.reports.text import BAND_TEXT, LABELS, pooled_text, x_text

STYLES: dict[str, dict[str, Any]] = {
    "err_control_m": {"color": "tab:red", "linestyle": "-"},
    "err_reinforced_rss_m": {"color": "tab:blue", "linestyle": "-"},
    "err_reinforced_m": {"color": "tab:blue", "linestyle": "--"},
    "err_underlying_m": {"color": "tab:green", "linestyle": "-"},
}
"""Colour and line style of each distance error in the simulation figures."""

EnergyAxis = Literal["power_w", "saved_pct"]
"""The x axis of a distance error against energy figure."""

DISTANCE_ERROR = with_unit("Distance error", "err_control_m")

REFERENCE_MARKERS = {"always-on": ("s", "Oracles always on"),
                     "always-off": ("v", "Oracles always off")}
"""Marker and label of the fixed controllers in the trade-off figure."""


# --------------------------------------------------------------------------- drawing


def new_figure(width: float = 6.4, height: float = 4.0) -> tuple[Figure, Axes]:
    """A bare figure with one gridded axes, laid out by the constrained layout engine."""
    fig = Figure(figsize=(width, height), layout="constrained")
    ax = fig.add_subplot()
    ax.grid(True, alpha=0.3)
    return fig, ax


def caption(fig: Figure, text: str) -> None:
    """Write ``text`` under the axes, wrapped to the figure's width."""
    # supxlabel is laid out by the constrained layout engine, so the caption never
    # overlaps the axes; it is wrapped by hand to the figure's width.
    width = int(fig.get_figwidth() * 17)
    fig.supxlabel("\n".join(textwrap.wrap(text, width)), x=0.01, ha="left",
                  fontsize=7.5, color="0.25")


def plot_line(ax: Axes, x: np.ndarray, band: tuple[np.ndarray, ...], label: str,
              color: str, linestyle: str = "-", band_alpha: float | None = 0.18,
              marker: str | None = None) -> None:
    """The mean of ``band`` (mean, lower, upper, ...) as a line, and the band when
    ``band_alpha``."""
    mean, lo, hi = band[0], band[1], band[2]
    ax.plot(x, mean, color=color, linestyle=linestyle, label=label, linewidth=1.6,
            marker=marker, markersize=3.5)
    if band_alpha:
        ax.fill_between(x, lo, hi, color=color, alpha=band_alpha, linewidth=0)


def mark_points(ax: Axes, x: str) -> None:
    """Dotted verticals at the 25 % and 50 % points of the stream."""
    if x == "fraction":
        for p in paper.POINTS[:-1]:
            ax.axvline(p * 100, color="0.6", linewidth=0.8, linestyle=":")


# --------------------------------------------------------------------------- simulation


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
    checks.check_band(band)
    frame = checks.select_simulation(records, policy, where)
    units = simulation_stats.layout_runs(frame, last_plays)
    grouped = units.groupby("coverage", sort=True)
    x = np.asarray(sorted(units["coverage"].unique()), dtype=float) * 100.0
    fig, ax = new_figure()
    for col in ("err_control_m", "err_reinforced_rss_m", "err_underlying_m"):
        plot_line(ax, x, stats.grouped_band(grouped, col, band), LABELS[col], marker="o",
                  **STYLES[col])
    if show_system:
        plot_line(ax, x, stats.grouped_band(grouped, "err_reinforced_m", band),
                  LABELS["err_reinforced_m"], band_alpha=None, marker=".",
                  **STYLES["err_reinforced_m"])
    ax.set_xlabel("Oracle coverage of the cells (%)")
    ax.set_ylabel(DISTANCE_ERROR)
    ax.set_ylim(bottom=0)
    ax.set_title(f"Distance error vs oracle coverage, {paper.policy_name(policy)}")
    ax.legend(fontsize=8, loc="best")
    caption(fig, f"Mean of the last {last_plays} plays of each layout run, averaged over "
            f"{pooled_text(frame, where, exclude=('coverage',))}; "
            f"band: {BAND_TEXT[band]} over layout runs.")
    return fig


def figure_dependence_vs_play(records: pd.DataFrame, policy: str, where: Where = None, *,
                              band: Band = "std") -> Figure:
    """Dependence on the oracles vs play for one policy (paper Figs 5, 7, 9).

    Two curves over the layout runs left by ``where``: the share of runs in S1 at
    each play (no band: it is a mean of 0/1 indicators, whose std sqrt(p (1 - p))
    says nothing the share does not), and the cumulative dependence (each run's
    share of plays 1..t in S1, averaged over runs) with ``band`` over layout runs.
    """
    checks.check_band(band)
    frame = checks.select_simulation(records, policy, where)
    matrix = simulation_stats.play_matrix(frame.assign(in_s1=frame["in_s1"].astype(float)), "in_s1")
    x = np.asarray(matrix.columns, dtype=float) + 1.0
    fig, ax = new_figure()
    plot_line(ax, x, stats.matrix_band(matrix, band), "Share of runs in S1 at this play",
              color="tab:orange", band_alpha=None)
    plot_line(ax, x, stats.matrix_band(simulation_stats.cumulative_share(matrix), band),
              "Cumulative dependence (plays 1..t)", color="tab:purple", band_alpha=0.22)
    ax.set_xlabel("Play")
    ax.set_ylabel("Dependence on oracles (share in S1)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(x.min(), x.max() if x.max() > x.min() else x.min() + 1)
    ax.set_title(f"Oracle sensors dependence, {paper.policy_name(policy)}")
    ax.legend(fontsize=8, loc="upper right")
    caption(fig, f"{pooled_text(frame, where)}; band (cumulative dependence): "
            f"{BAND_TEXT[band]} over layout runs.")
    return fig


def figure_error_vs_play(records: pd.DataFrame, policy: str, where: Where = None, *,
                         band: Band = "std", show_system: bool = True) -> Figure:
    """Control, Reinforced and Underlying distance error vs play (paper Figs 6, 8, 10).

    At each play the curve is the mean over the layout runs left by ``where`` and the
    band is ``band`` over them. Reinforced is the model on RSS alone (solid, with a
    band); the system output (oracle-fused in S1) is dashed when ``show_system``.
    """
    checks.check_band(band)
    frame = checks.select_simulation(records, policy, where)
    grouped = frame.groupby("play", sort=True)
    x = np.asarray(sorted(frame["play"].unique()), dtype=float) + 1.0
    fig, ax = new_figure()
    for col in ("err_control_m", "err_reinforced_rss_m", "err_underlying_m"):
        plot_line(ax, x, stats.grouped_band(grouped, col, band), LABELS[col], **STYLES[col])
    if show_system:
        plot_line(ax, x, stats.grouped_band(grouped, "err_reinforced_m", band),
                  LABELS["err_reinforced_m"], band_alpha=None, **STYLES["err_reinforced_m"])
    ax.set_xlabel("Play")
    ax.set_ylabel(DISTANCE_ERROR)
    ax.set_ylim(bottom=0)
    ax.set_xlim(x.min(), x.max() if x.max() > x.min() else x.min() + 1)
    ax.set_title(f"Distance error vs play, {paper.policy_name(policy)}")
    ax.legend(fontsize=8, loc="best")
    caption(fig, f"{pooled_text(frame, where)}; band: {BAND_TEXT[band]} over layout runs.")
    return fig


# --------------------------------------------------------------------------- validation


def figure_validation_dependence(records: pd.DataFrame, policy: str, scenario: str, *,
                                 x: XAxis = "fraction", bins: int = 20,
                                 band: Band = "std") -> Figure:
    """Dependence on the oracles along the test stream (paper Figs 14, 16, 18).

    Curves: the share of runs in S1 (per bin of the stream, or per play; no band)
    and the cumulative dependence (each run's share of its plays so far in S1) with
    ``band`` over runs, both averaged over runs. Dotted lines mark 25 % and 50 %.
    """
    checks.check_band(band)
    checks.check_x(x, bins)
    frame = checks.select_validation(records, policy, scenario)
    frame = frame.assign(in_s1=frame["in_s1"].astype(float))
    frame["cum"] = frame.groupby(list(VAL_RUN_KEYS))["in_s1"].transform(
        lambda s: s.expanding().mean()
    )
    share = validation_stats.stream_matrix(frame, "in_s1", x, bins)
    cum = validation_stats.stream_matrix(frame, "cum", x, bins)
    xs = np.asarray(share.columns, dtype=float)
    fig, ax = new_figure()
    plot_line(ax, xs, stats.matrix_band(share, band), "Share of runs in S1", color="tab:orange",
              band_alpha=None)
    plot_line(ax, xs, stats.matrix_band(cum, band), "Cumulative dependence",
              color="tab:purple", band_alpha=0.22)
    mark_points(ax, x)
    xlabel, how = x_text(x, bins)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Dependence on oracles (share in S1)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Oracle sensors dependence, {paper.policy_name(policy)}, scenario {scenario}")
    ax.legend(fontsize=8, loc="upper right")
    n_runs = frame.drop_duplicates(list(VAL_RUN_KEYS)).shape[0]
    caption(fig, f"SPHERE, scenario {scenario}, {n_runs} runs; mean {how}; band "
            f"(cumulative dependence): {BAND_TEXT[band]} over runs.")
    return fig


VALIDATION_STYLES: dict[str, dict[str, Any]] = {
    "err_control_m": STYLES["err_control_m"],
    "err_reinforced_m": {"color": "tab:blue", "linestyle": "-"},
    "err_reinforced_rss_m": {"color": "tab:cyan", "linestyle": "--"},
    UNDERLYING: {"color": "tab:green", "linestyle": ":"},
}
"""Colour and line style of each distance error in the SPHERE figures."""

VALIDATION_LABELS = {"err_control_m": "Control", "err_reinforced_m": "Reinforced (system output)",
                     "err_reinforced_rss_m": "Reinforced (RSS only)",
                     UNDERLYING: "Underlying (in-sample)"}
"""Legend of each distance error in the SPHERE figures."""


def figure_validation_error(records: pd.DataFrame, policy: str, scenario: str, *,
                            x: XAxis = "fraction", bins: int = 20, band: Band = "std",
                            show_rss: bool = True) -> Figure:
    """Control vs Reinforced distance error along the test stream (paper Figs 15, 17, 19).

    Curves: Control, Reinforced (system output, oracle-fused in S1) and, when
    ``show_rss``, Reinforced (RSS only), averaged over runs (per bin of the stream
    or per play) with ``band`` over runs. When the records hold the in-sample
    Underlying error, it is drawn dotted without a band: the reference the
    re-estimated model could at best reach.
    """
    checks.check_band(band)
    checks.check_x(x, bins)
    frame = checks.select_validation(records, policy, scenario)
    fig, ax = new_figure()
    cols = ["err_control_m", "err_reinforced_m"] + (["err_reinforced_rss_m"] if show_rss else [])
    for col in cols:
        matrix = validation_stats.stream_matrix(frame, col, x, bins)
        plot_line(ax, np.asarray(matrix.columns, dtype=float), stats.matrix_band(matrix, band),
                  VALIDATION_LABELS[col],
                  band_alpha=0.15 if col != "err_reinforced_rss_m" else 0.08,
                  **VALIDATION_STYLES[col])
    if checks.underlying_problem(frame) is None:
        matrix = validation_stats.stream_matrix(frame, UNDERLYING, x, bins)
        plot_line(ax, np.asarray(matrix.columns, dtype=float), stats.matrix_band(matrix, band),
                  VALIDATION_LABELS[UNDERLYING], band_alpha=None, **VALIDATION_STYLES[UNDERLYING])
    mark_points(ax, x)
    xlabel, how = x_text(x, bins)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(DISTANCE_ERROR)
    ax.set_ylim(bottom=0)
    ax.set_title(f"Distance error, {paper.policy_name(policy)}, scenario {scenario}")
    ax.legend(fontsize=8, loc="best")
    n_runs = frame.drop_duplicates(list(VAL_RUN_KEYS)).shape[0]
    caption(fig, f"SPHERE, scenario {scenario}, {n_runs} runs; mean {how}; band: "
            f"{BAND_TEXT[band]} over runs.")
    return fig


# --------------------------------------------------------------------------- energy


def _pooled(table: pd.DataFrame, column: str) -> float:
    """The mean over every run of ``column``: the per-policy means weighted by runs."""
    means = table[f"{column}_mean"].to_numpy(dtype=float)
    weights = table["n_runs"].to_numpy(dtype=float)
    ok = np.isfinite(means) & (weights > 0)
    return float(np.average(means[ok], weights=weights[ok])) if ok.any() else float("nan")


def _tradeoff_panel(ax: Axes, tradeoff: pd.DataFrame, x: EnergyAxis, band: Band,
                    quantity: str, control: str) -> None:
    """One panel of the trade-off figure: ``quantity`` (``error_m`` or ``accuracy``)
    against energy, one marker per controller; a duty cycle (``duty-cycle@<policy>``)
    is a diamond in its policy's colour."""
    palette = iter(["tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
                    "tab:olive", "tab:cyan", "tab:gray"])
    colours: dict[str, str] = {}
    records = tradeoff.to_dict("records")
    for rec in records:  # the policies' colours first, for their duty cycles
        policy = str(rec["policy"])
        if policy not in REFERENCE_MARKERS and matched_policy(policy) is None:
            colours[policy] = next(palette, "tab:gray")
    scale = 100.0 if quantity == "accuracy" else 1.0
    for rec in records:
        n = np.asarray([rec["n_runs"]], dtype=float)
        _, x_lo, x_hi, _ = stats.band_from(np.asarray([rec[f"{x}_mean"]]),
                                           np.asarray([rec[f"{x}_std"]]), n, band)
        y, y_std = rec[f"{quantity}_mean"] * scale, rec[f"{quantity}_std"] * scale
        _, y_lo, y_hi, _ = stats.band_from(np.asarray([y]), np.asarray([y_std]), n, band)
        policy = str(rec["policy"])
        matched = matched_policy(policy)
        if policy in REFERENCE_MARKERS:
            (marker, label), colour = REFERENCE_MARKERS[policy], "black"
        elif matched is not None:
            marker = "D"
            label = f"Duty cycle at {paper.policy_name(matched)}'s energy"
            colour = colours.setdefault(matched, next(palette, "tab:gray"))
        else:
            marker, label, colour = "o", paper.policy_name(policy), colours[policy]
        ax.errorbar([rec[f"{x}_mean"]], [y],
                    xerr=[[rec[f"{x}_mean"] - x_lo[0]], [x_hi[0] - rec[f"{x}_mean"]]],
                    yerr=[[y - y_lo[0]], [y_hi[0] - y]], fmt=marker, color=colour,
                    markersize=6, capsize=3, linewidth=1.0, label=label,
                    markerfacecolor="white" if matched is not None else colour)
    ax.axhline(_pooled(tradeoff, control) * scale, color=STYLES["err_control_m"]["color"],
               linewidth=1.2, label="Control (static model)")
    always_on = 0.0 if x == "saved_pct" else _pooled(tradeoff, "always_on_power_w")
    never_on = _pooled(tradeoff, "rss_only_saved_pct" if x == "saved_pct"
                       else "rss_only_power_w")
    ax.axvline(always_on, color="0.4", linestyle=":", linewidth=1.0,
               label="Energy, oracles always on")
    ax.axvline(never_on, color="0.6", linestyle=":", linewidth=1.0,
               label="Energy, oracles never on")
    ax.set_xlabel(with_unit("Average power", "power_w") if x == "power_w"
                  else with_unit("Energy saved against always-on", "saved_pct"))


def figure_energy_tradeoff(tradeoff: pd.DataFrame, *, x: EnergyAxis = "power_w",
                           band: Band = "std", title: str = "Distance error against energy",
                           note: str = "") -> Figure:
    """Distance error against energy, one marker per policy (the trade-off to choose from).

    ``tradeoff`` is a table of :func:`greenloc.reports.stats.tradeoff`. Each policy is
    a marker at its mean energy (``x``: average power in W, or the share saved
    against always-on in %) and mean error, with ``band`` error bars over runs on
    both axes; the fixed controllers (always on, always off) get their own markers
    and a duty cycle matched to a policy (``duty-cycle@<policy>``) an open diamond in
    the policy's colour, when present. Dotted verticals mark the energy of the same
    plays with the oracles always on and never on, and a horizontal line the static
    Control model (both the mean over every run). With room accuracy in the table
    (``accuracy_mean``), a second panel shows it the same way. ``note`` starts the
    caption.
    """
    checks.check_band(band)
    if x not in ("power_w", "saved_pct"):
        raise GreenlocError(f"x must be 'power_w' or 'saved_pct', not {x!r}")
    if tradeoff.empty:
        raise GreenlocError("the trade-off table is empty: there is no policy to draw")
    accuracy = ("accuracy_mean" in tradeoff.columns
                and bool(np.isfinite(tradeoff["accuracy_mean"].to_numpy(float)).any()))
    if accuracy:
        fig = Figure(figsize=(11.0, 4.4), layout="constrained")
        ax, ax_acc = fig.subplots(1, 2)
        for a in (ax, ax_acc):
            a.grid(True, alpha=0.3)
    else:
        fig, ax = new_figure()
    _tradeoff_panel(ax, tradeoff, x, band, "error_m", "control_m")
    ax.set_ylabel(with_unit("Distance error, system output", "err_reinforced_m"))
    ax.set_ylim(bottom=0)
    if accuracy:
        _tradeoff_panel(ax_acc, tradeoff, x, band, "accuracy", "control_accuracy")
        ax_acc.set_ylabel("Room accuracy, system output (%)")
        ax_acc.set_title("Room accuracy against energy")
        ax.legend(fontsize=7.0, loc="best")
        fig.suptitle(title)
        ax.set_title("Distance error against energy")
    else:
        ax.set_title(title)
        ax.legend(fontsize=7.5, loc="best")
    caption(fig, f"{note}{' ' if note else ''}Marker: mean over a policy's runs; error bars: "
            f"{BAND_TEXT[band]} over runs on both axes.")
    return fig


def figure_simulation_tradeoff(records: pd.DataFrame, where: Where = None, *,
                               last_plays: int = 10, band: Band = "std",
                               x: EnergyAxis = "power_w") -> Figure:
    """Distance error (system output, mean of the last ``last_plays`` plays) against the
    energy of each layout run, per policy, over the layout runs left by ``where``."""
    frame = checks.select_simulation(records, None, where)
    table = simulation_stats.simulation_tradeoff(frame, last_plays=last_plays)
    return figure_energy_tradeoff(
        table, x=x, band=band, title="Distance error against energy, simulation",
        note=f"Error: mean of the last {last_plays} plays of each layout run; energy: over "
             f"all its plays; {pooled_text(frame, where)}.")


def figure_validation_tradeoff(records: pd.DataFrame, scenario: str, *,
                               window: float = validation_stats.DEFAULT_WINDOW, band: Band = "std",
                               x: EnergyAxis = "power_w") -> Figure:
    """Distance error (system output at 100 % of the stream, read as in Table 1) against
    the energy of each run's whole stream, per policy, in ``scenario``."""
    return figure_tradeoff_table(validation_stats.validation_tradeoff(records, scenario,
                                                                      window=window),
                                 scenario, window=window, band=band, x=x)


def figure_tradeoff_table(table: pd.DataFrame, scenario: str, *, window: float, band: Band,
                          x: EnergyAxis = "power_w") -> Figure:
    """:func:`figure_validation_tradeoff` of the scenario's trade-off table
    (:func:`~greenloc.reports.validation_stats.validation_tradeoff`), already computed."""
    return figure_energy_tradeoff(
        table, x=x, band=band, title=f"Distance error against energy, scenario {scenario}",
        note=f"SPHERE, scenario {scenario}, {int(table['n_runs'].sum())} runs; error (and room "
             "accuracy) over the "
             f"last {window * 100:g} % of the stream (Table 1 at 100 %), energy over the "
             "whole stream.")
