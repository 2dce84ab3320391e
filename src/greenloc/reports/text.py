"""Report text: Markdown tables and prose from the statistics of :mod:`greenloc.reports.stats`.

Nothing here computes a statistic or writes a file: each function lays out a
DataFrame the statistics made (or numbers they gave) as Markdown. Cells are
"mean (std)"; distance errors and shares have 2 decimals, energy per run 1,
power 2 and shares saved 1.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from greenloc.reports import paper
from greenloc.reports.checks import TOL, Where, describe_where
from greenloc.reports.columns import ENERGY, SIM_CONFIG_KEYS, SIM_ERRORS, with_unit
from greenloc.reports.simulation_stats import DEPENDENCE, IMPROVEMENT
from greenloc.reports.stats import Judgement, judge
from greenloc.reports.validation_stats import point_label, points_of

BAND_TEXT = {"std": "±1 std", "ci95": "95 % CI of the mean"}
"""How each band of :data:`greenloc.reports.stats.BANDS` is described."""

LABELS = {
    "err_underlying_m": "Underlying",
    "err_control_m": "Control",
    "err_reinforced_rss_m": "Reinforced (RSS only)",
    "err_reinforced_m": "Reinforced (system output)",
    IMPROVEMENT: "Improvement (Control - Reinforced RSS only)",
    DEPENDENCE: "Dependence",
}
"""Display names of the measured quantities."""

ENERGY_LABELS = {
    "energy_j": "Energy per run",
    "power_w": "Average power",
    "saved_pct": "Saved vs always-on",
    "always_on_power_w": "Oracles always on",
    "rss_only_power_w": "Oracles never on",
    "rss_only_saved_pct": "Saved by never on",
}
"""Display names of the energy quantities (units from the column descriptions)."""

ENERGY_DIGITS = {"energy_j": 1, "power_w": 2, "saved_pct": 1, "always_on_power_w": 2,
                 "rss_only_power_w": 2, "rss_only_saved_pct": 1}
"""Decimals of each energy quantity in Markdown."""

ENERGY_SHOWN = ("energy_j", "power_w", "saved_pct", "always_on_power_w", "rss_only_power_w")
"""The energy quantities of the Markdown energy tables (the CSV files hold them all)."""

PAPER_MODEL = {"Control": "Control", "Reinforced": "Reinforced",
               "Reinforced (RSS only)": "Reinforced"}
"""Which of the paper's Table 1 rows is laid beside each of ours (the paper has one
Reinforced row; it is laid beside both of our readings, and has no Underlying row)."""


# --------------------------------------------------------------------------- helpers


def fmt_num(value: object, digits: int = 2) -> str:
    """A number for a Markdown table: rounded, ``n/a`` when missing."""
    if value is None:
        return "n/a"
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value)
    if not np.isfinite(number):
        return "n/a"
    text = f"{number:.{digits}f}"
    return "0." + "0" * digits if text == "-0." + "0" * digits else text


def fmt_mean_std(mean: object, std: object, digits: int = 2) -> str:
    """``mean (std)``, the paper's "mean (+- std)" layout."""
    return f"{fmt_num(mean, digits)} ({fmt_num(std, digits)})"


def fmt_percent_std(mean: object, std: object) -> str:
    """A share as ``85.9 % (2.1)`` (percent and its std in points); ``—`` when missing."""
    try:
        m, sd = float(mean), float(std)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "—"
    if not np.isfinite(m):
        return "—"
    return f"{100 * m:.1f} % ({100 * sd:.1f})" if np.isfinite(sd) else f"{100 * m:.1f} %"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]],
                   align: Sequence[str] | None = None) -> str:
    """A GitHub-flavoured Markdown table; ``align`` holds ``"l"`` or ``"r"`` per column."""
    def cell(value: object) -> str:
        return str(value).replace("|", "\\|").replace("\n", " ")

    align = align or ["l"] * len(header)
    rule = ["---:" if a == "r" else ":---" for a in align]
    lines = ["| " + " | ".join(cell(h) for h in header) + " |",
             "| " + " | ".join(rule) + " |"]
    for row in rows:
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def config_markdown(config: Mapping[str, Any] | None) -> str:
    """The study's configuration as a JSON block."""
    if not config:
        return "No configuration was passed to the report writer.\n"
    text = json.dumps(config, indent=2, sort_keys=True, default=str)
    return f"```json\n{text}\n```\n"


def energy_header(quantity: str) -> str:
    """Column header of an energy quantity, with its unit."""
    return with_unit(ENERGY_LABELS[quantity], quantity)


def figure_entry(title: str, paths: Sequence[Path], number: int | None = None) -> list[str]:
    """The Markdown of a saved figure: the PNG inline, the title and links to each file
    (``paths`` are inside the report's ``figures/`` folder)."""
    ref = f" (paper Fig. {number})" if number is not None else ""
    links = ", ".join(f"[{p.suffix[1:].upper()}](figures/{p.name})" for p in paths)
    png = next((p for p in paths if p.suffix == ".png"), None)
    lines = [f"![{title}](figures/{png.name})\n"] if png is not None else []
    return [*lines, f"*{title}{ref}.* {links}\n"]


def skipped_energy(problem: str) -> str:
    """Why a report has no energy section."""
    return (f"Energy is not reported: {problem}. Records that carry "
            f"{', '.join(f'`{c}`' for c in ENERGY)} for every play get an energy table and "
            "a figure of distance error against energy.\n")


def tradeoff_sentence(study: str) -> str:
    """What the distance error against energy figure shows."""
    return (f"Each marker is a controller: its mean {study} error of the system output "
            "against its mean average power, with error bars over runs on both axes; the "
            "fixed controllers (oracles always on, always off) are references, the "
            "dotted verticals the power of the same plays with the oracles always on and "
            "never on, and the horizontal line the static Control model. A controller "
            "further left spends less; lower is more accurate.\n")


# --------------------------------------------------------------------------- simulation


def pooled_text(frame: pd.DataFrame, where: Where, exclude: Sequence[str] = ()) -> str:
    """What a simulation figure pooled: layout runs over which values, and the filter."""
    units = frame.drop_duplicates(["n_aps", "n_cells", "coverage", "policy", "layout"])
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


def _key_cell(key: str, value: object) -> object:
    if key == "coverage":
        return f"{float(value) * 100:g} %"  # type: ignore[arg-type]
    if key == "policy":
        return paper.policy_name(str(value))
    return value


def summary_markdown(summary: pd.DataFrame) -> str:
    """A summary table (from :func:`~greenloc.reports.simulation_stats.summarise_simulation`) as
    Markdown, 2 decimals, each cell "mean (std)"; with the share saved when the
    summary has energy."""
    keys = [k for k in SIM_CONFIG_KEYS if k in summary.columns]
    quantities = [*SIM_ERRORS, IMPROVEMENT, DEPENDENCE]
    saved = "saved_pct_mean" in summary.columns
    header = [*keys, "layouts", *(LABELS[q] for q in quantities),
              *([energy_header("saved_pct")] if saved else [])]
    rows = []
    for rec in summary.to_dict("records"):
        row: list[object] = [_key_cell(k, rec[k]) for k in keys]
        row.append(rec["n_layouts"])
        row.extend(fmt_mean_std(rec[f"{q}_mean"], rec[f"{q}_std"]) for q in quantities)
        if saved:
            row.append(fmt_mean_std(rec["saved_pct_mean"], rec["saved_pct_std"],
                                    ENERGY_DIGITS["saved_pct"]))
        rows.append(row)
    align = ["l" if k == "policy" else "r" for k in keys] + ["r"] * (len(header) - len(keys))
    return markdown_table(header, rows, align)


def energy_markdown(summary: pd.DataFrame, keys: Sequence[str], count: str,
                    count_header: str) -> str:
    """An energy table: one row per group of ``keys``, the energy quantities of
    :data:`ENERGY_SHOWN` as "mean (std)" over the runs (``count`` of them)."""
    header = [*(k.capitalize() for k in keys), count_header, *map(energy_header, ENERGY_SHOWN)]
    rows = []
    for rec in summary.to_dict("records"):
        row: list[object] = [_key_cell(k, rec[k]) for k in keys]
        row.append(rec[count])
        row.extend(fmt_mean_std(rec[f"{q}_mean"], rec[f"{q}_std"], ENERGY_DIGITS[q])
                   for q in ENERGY_SHOWN)
        rows.append(row)
    align = ["l" if k in ("policy", "scenario") else "r" for k in keys]
    return markdown_table(header, rows, [*align, *["r"] * (len(header) - len(keys))])


def verdict(rec: Mapping[str, Any]) -> str:
    """One sentence judging a row of :func:`~greenloc.reports.simulation_stats.simulation_claims`
    against the paper."""
    policy = str(rec["policy"])
    name = paper.policy_name(policy)
    dep_claim = paper.SIM_DEPENDENCE_CLAIMS.get(policy)
    imp_claim = paper.SIM_IMPROVEMENT_CLAIMS.get(policy)
    if dep_claim is None or imp_claim is None:
        return f"{name}: the paper makes no claim for this policy."
    late_col = [c for c in rec if str(c).startswith("dependence_plays_")][-1]
    first, last = late_col.split("_")[2:4]
    dep_late = float(rec[late_col])
    dep_text = (
        f"dependence over plays {first}-{last} is {fmt_num(dep_late)}, which "
        + judgement_text(judge(dep_late, dep_claim), "")
        if math.isfinite(dep_late)
        else f"no layout run reaches plays {first}-{last}, so the dependence "
        "claim cannot be judged"
    )
    imp_max = float(rec["improvement_max_coverage_m"])
    return (
        f"{name}: {dep_text}; the improvement at {float(rec['max_coverage']) * 100:g} % "
        f"coverage is {fmt_num(imp_max)} m, which "
        f"{judgement_text(judge(imp_max, imp_claim), ' m')}, and "
        f"{fmt_num(rec['improvement_mean_over_coverages_m'])} m averaged over coverages."
    )


def judgement_text(j: Judgement, unit: str, digits: int = 2) -> str:
    """A :class:`~greenloc.reports.stats.Judgement` in words."""
    claim = j.claim
    if j.side == "unknown":
        return "cannot be judged (no data)"
    if j.side == "inside":
        return (f"agrees with the paper's \"{claim.text}\" (accepted "
                f"{claim.low:g}-{claim.high:g}{unit})")
    return (
        f"differs from the paper's \"{claim.text}\": {j.off:.{digits}f}{unit} {j.side} the "
        f"accepted {claim.low:g}-{claim.high:g}{unit} ({j.from_claim:+.{digits}f}{unit} "
        f"from {claim.value:g}{unit})"
    )


def comparison_markdown(comparison: pd.DataFrame) -> str:
    """The paper comparison (``paper_comparison_simulation``) as Markdown: the table
    and its verdicts."""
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


def room_for_improvement(control_m: float, underlying_m: float) -> str:
    """Why our improvements in metres differ from the paper's: the Control-Underlying gap."""
    return (
        "**Why the improvements in metres differ.** An improvement is bounded by the gap "
        f"between Control and Underlying, here {control_m:.2f} m - {underlying_m:.2f} m = "
        f"{control_m - underlying_m:.2f} m on average. The Control model follows the authors' "
        "recipe (MATLAB `awgn(x, 3, 'measured')` on the calibration RSS in dBm), whose noise "
        "power is the mean square of the dBm values over 10^0.3: a noise std of about 0.71 "
        "|RSS|, some 45-50 dB at -65 dBm (docs/simulation.md). The paper's figures are not "
        "available to compare the gap, but an improvement of 0.5-1.5 m implies a Control "
        "much closer to Underlying than this recipe gives; the order of the policies "
        "(Greedy < epsilon-Greedy < Softmax) is the comparable part.\n")


def simulation_energy_section(by_policy: pd.DataFrame, by_coverage: pd.DataFrame,
                              figure: list[str]) -> str:
    """The simulation report's energy section: per policy, per policy and coverage,
    then the distance error against energy figure."""
    return "\n".join([
        "Per layout run, the energy of its plays is summed (J); its average power is that "
        "energy over the run's duration (W), and the share saved is 100 (1 - E / "
        "E_always_on) against the same plays with the oracles always on. \"Oracles always "
        "on\" and \"never on\" are the average power of the same plays under those two "
        "fixed choices: the range any controller spends in. Each cell: mean (std) over "
        "layout runs; also in [summary.csv](summary.csv) and "
        "[summary_by_coverage.csv](summary_by_coverage.csv).\n",
        "### By policy\n",
        energy_markdown(by_policy, ["policy"], "n_layouts", "layout runs"),
        "### By policy and coverage\n",
        energy_markdown(by_coverage, ["policy", "coverage"], "n_layouts", "layout runs"),
        "### Distance error against energy\n",
        tradeoff_sentence("end-of-run"),
        "The numbers are in [energy_tradeoff.csv](energy_tradeoff.csv).\n",
        *figure,
    ])


def simulation_report(*, n_plays: int, summary: pd.DataFrame, by_coverage: pd.DataFrame,
                      comparison: pd.DataFrame, gap: tuple[float, float],
                      policies: Sequence[str], config: Mapping[str, Any] | None,
                      last_plays: int, band: str, play_where: Where, figures: list[str],
                      energy: str) -> str:
    """The simulation ``report.md``: the reading, the configuration, the paper
    comparison, the summaries, the energy section (``energy``, already laid out) and
    the ``figures`` (Markdown lines)."""
    lines = [
        "# greenloc simulation study: report\n",
        "Reproduction of section 4 of Kozlowski et al. (2018), \"Energy Efficiency in "
        "Reinforcement Learning for Wireless Sensor Networks\".\n",
        f"- records: {n_plays} plays, {len(summary)} configurations, "
        f"{int(summary['n_layouts'].sum())} layout runs, policies "
        f"{', '.join(paper.policy_name(p) for p in policies)}",
        f"- errors at the end of a run: mean over its last {last_plays} plays; "
        "dependence: share of its plays in S1; energy: sum over all its plays",
        f"- statistics over layout runs: mean and std (ddof = 1); figure bands: "
        f"{BAND_TEXT[band]}",
        f"- per-play and energy figures: {describe_where(play_where)} "
        "(every AP/cell configuration and coverage pooled unless filtered)",
        "- Reinforced (RSS only) is the re-estimated model on RSS alone (the model's own "
        "quality); Reinforced (system output) is what the system reports (oracle-fused "
        "in S1)\n",
        "## Configuration\n",
        config_markdown(config),
        "## Comparison with the paper\n",
        f"Paper, section 4: \"{paper.SIM_CLAIM_TEXT}\" Dependence claims: "
        + "; ".join(f"{paper.policy_name(p)} {c.text}"
                    for p, c in paper.SIM_DEPENDENCE_CLAIMS.items())
        + ". The accepted intervals are greenloc's reading of these qualitative claims "
        "(see docs/reports.md).\n",
        comparison_markdown(comparison),
        room_for_improvement(*gap),
        "## Summary by policy and coverage\n",
        "Pooled over the AP/cell configurations (each layout run counts once). Each cell: "
        "mean (std) over layout runs; errors in metres.\n",
        summary_markdown(by_coverage),
        "## Energy\n",
        energy,
        "## Figures\n",
        *figures,
        "## Summary per configuration\n",
        "Also in [summary.csv](summary.csv) (full precision). Each cell: mean (std) "
        "over layouts; errors in metres.\n",
        summary_markdown(summary),
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- validation


def _paper_cell(table: str, policy: str, model: str | None, point: float) -> str:
    idx = next((i for i, q in enumerate(paper.POINTS) if abs(q - point) < TOL), None)
    if idx is None:
        return "—"
    if table == "1":
        models = paper.TABLE1.get(policy)
        paper_model = PAPER_MODEL.get(model or "")
        if models is None or paper_model is None or paper_model not in models:
            return "—"
        return str(models[paper_model][idx])
    row = paper.TABLE2.get(policy)
    return "—" if row is None else str(row[idx])


def table1_markdown(t1: pd.DataFrame) -> str:
    """Table 1 (from :func:`~greenloc.reports.validation_stats.table1`) as Markdown, one table per
    scenario, ours beside the paper's "mean (std)"."""
    pts = points_of(t1)
    with_acc = all(f"p{lab}_acc_mean" in t1.columns for lab, _ in pts)
    per_point = 3 if with_acc else 2
    blocks = []
    for scenario, sub in t1.groupby("scenario", sort=True):
        header = ["Selection", "Model"]
        for lab, _ in pts:
            header += [f"{lab} % ours", f"{lab} % paper"]
            if with_acc:
                header.append(f"{lab} % room accuracy")
        header.append("runs")
        rows = []
        for rec in sub.to_dict("records"):
            row: list[object] = [paper.policy_name(str(rec["policy"])), rec["model"]]
            for lab, p in pts:
                row += [fmt_mean_std(rec[f"p{lab}_mean"], rec[f"p{lab}_std"]),
                        _paper_cell("1", str(rec["policy"]), str(rec["model"]), p)]
                if with_acc:
                    row.append(fmt_percent_std(rec[f"p{lab}_acc_mean"],
                                               rec[f"p{lab}_acc_std"]))
            row.append(max(int(rec[f"p{lab}_n"]) for lab, _ in pts))
            rows.append(row)
        title = ("distance error (m) and room accuracy (% of the labelled windows in the "
                 "right room)" if with_acc else "distance error (m)")
        blocks.append(f"#### Scenario {scenario}: {title}, mean (std) over runs\n\n"
                      + markdown_table(header, rows,
                                       ["l", "l", *["r"] * (per_point * len(pts) + 1)]))
    note = ("\nThe paper reports one Reinforced row; it is laid beside both of our "
            "readings, the system output (Reinforced) and the re-estimated model on RSS "
            "alone (Reinforced (RSS only)). The paper's numbers come from its own protocol "
            f"({paper.PAPER_SEQUENCES} labelled sequences, n = {paper.PAPER_RUNS} runs).\n")
    if "Underlying (in-sample)" in set(t1["model"]):
        note += ("Underlying (in-sample) is a supervised fit of each test recording's own "
                 "labels, scored on the same recording: an upper reference the system never "
                 "uses, which the paper does not report.\n")
    if any(str(m).startswith("Peer:") for m in set(t1["model"])):
        note += ("The peers classify each window on its own from its RSS (a missing reading "
                 "at -110 dBm), trained on the run's training recordings and scored on the "
                 "same windows: the nearest receiver (the strongest AP's room), k nearest "
                 "neighbours (k = 15) and a random forest (100 trees, at least 5 windows per "
                 "leaf). They do not depend on the policy.\n")
    return "\n".join(blocks) + note


def stream_accuracy_markdown(table: pd.DataFrame) -> str:
    """The whole-stream room accuracy table
    (:func:`~greenloc.reports.validation_stats.stream_accuracy`)."""
    if table.empty:
        return "The records hold no room accuracy (written before it was recorded).\n"
    header = ["Scenario", "Selection", "Model", "room accuracy", "error (m)",
              "second half: accuracy", "second half: error (m)", "runs"]
    rows = [[r.scenario, paper.policy_name(str(r.policy)), r.model,
             fmt_percent_std(r.acc_mean, r.acc_std), fmt_mean_std(r.err_mean, r.err_std),
             fmt_percent_std(r.acc_half2_mean, math.nan), fmt_num(r.err_half2_mean, 2),
             int(r.runs)] for r in table.itertuples()]
    return ("Per run, over every labelled window of the stream (each play weighted by its "
            "labelled windows): the share in the right room and the mean distance between "
            "room centroids; mean (std) over runs. The second half is the plays after half "
            "of the stream. Also in [accuracy.csv](accuracy.csv).\n\n"
            + markdown_table(header, rows, ["l", "l", "l", "r", "r", "r", "r", "r"]))


def table2_markdown(t2: pd.DataFrame) -> str:
    """Table 2 (from :func:`~greenloc.reports.validation_stats.table2`) as Markdown, ours beside the
    paper's."""
    pts = points_of(t2)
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


def paired_test_markdown(test: pd.DataFrame, scenario: str, point: float) -> str:
    """The paired test of one scenario (``reinforced_vs_control_test``): table and one
    sentence per policy."""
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
        judged = ("exceeds twice its standard error: the reinforced model is better than "
                  "Control" if r["exceeds_2se"] else "does not exceed twice its standard error")
        sentences.append(
            f"- {name}: Control - Reinforced (RSS only) at {point_label(point)} % of the stream "
            f"is {fmt_num(r['mean_diff_m'])} m (s.e. {fmt_num(r['se_m'])} m, n = {r['n_runs']} "
            f"runs), which {judged}."
        )
    return (f"#### Scenario {scenario}\n\n" + markdown_table(header, rows,
            ["l", "r", "r", "r", "r", "r", "l"]) + "\n" + "\n".join(sentences) + "\n")


def oracle_markdown(use: pd.DataFrame) -> str:
    """Oracle use (``oracle_use``) as Markdown."""
    header = ["Scenario", "Selection", "runs", "plays per run", "dependence, whole stream",
              "oracle seconds per run"]
    rows = [[r["scenario"], paper.policy_name(str(r["policy"])), r["n_runs"],
             fmt_num(r["plays_per_run"], 1),
             fmt_mean_std(r["dependence_mean"], r["dependence_std"]),
             fmt_mean_std(r["oracle_seconds_mean"], r["oracle_seconds_std"], 0)]
            for r in use.to_dict("records")]
    return markdown_table(header, rows, ["l", "l", "r", "r", "r", "r"])


def saved_at_points_markdown(table: pd.DataFrame) -> str:
    """The share saved against always-on at each point of the stream (rows of
    ``energy_at_points`` with quantity ``saved_pct``), one table per scenario."""
    saved = table[table["quantity"] == "saved_pct"]
    pts = points_of(saved)
    blocks = []
    for scenario, sub in saved.groupby("scenario", sort=True):
        header = ["Selection", *(f"{lab} %" for lab, _ in pts), "runs"]
        rows = [[paper.policy_name(str(rec["policy"])),
                 *(fmt_mean_std(rec[f"p{lab}_mean"], rec[f"p{lab}_std"],
                                ENERGY_DIGITS["saved_pct"]) for lab, _ in pts),
                 max(int(rec[f"p{lab}_n"]) for lab, _ in pts)]
                for rec in sub.to_dict("records")]
        blocks.append(f"#### Scenario {scenario}: {energy_header('saved_pct')} up to each "
                      "point of the stream, mean (std) over runs\n\n"
                      + markdown_table(header, rows, ["l", *["r"] * (len(pts) + 1)]))
    return "\n".join(blocks)


def validation_energy_section(whole: pd.DataFrame, at_points_table: pd.DataFrame,
                              figures: list[str]) -> str:
    """The validation report's energy section: the whole stream per scenario and policy,
    the share saved at the points of Tables 1-2, then the trade-off figures."""
    return "\n".join([
        "Per run, the energy of its plays is summed (J); its average power is that energy "
        "over the plays' duration (W), and the share saved is 100 (1 - E / E_always_on) "
        "against the same plays with the oracles always on. \"Oracles always on\" and "
        "\"never on\" are the average power of the same plays under those two fixed "
        "choices. At a point of the stream the sums run over the plays up to the point "
        "play, as Tables 1-2 read it. Each cell: mean (std) over runs; all quantities at "
        "every point are in [energy.csv](energy.csv).\n",
        "### Whole stream\n",
        energy_markdown(whole, ["scenario", "policy"], "n_runs", "runs"),
        "### Share saved along the stream\n",
        saved_at_points_markdown(at_points_table),
        "### Distance error against energy\n",
        tradeoff_sentence("100 %-of-the-stream (Table 1)"),
        "The numbers are in [energy_tradeoff.csv](energy_tradeoff.csv).\n",
        *figures,
    ])


def _part_label(start: float, stop: float) -> str:
    if start <= 0 and stop >= 1:
        return "whole stream"
    return f"{start * 100:g}-{stop * 100:g} %"


def headroom_markdown(share: pd.DataFrame) -> str:
    """The share of the headroom closed (``headroom_share``): per scenario, one row per
    policy and one column per part of the stream, "share (s.e.)"."""
    blocks = []
    for scenario, sub in share.groupby("scenario", sort=True):
        parts = sub.drop_duplicates(["stream_from", "stream_to"]) \
            .sort_values(["stream_to", "stream_from"], ascending=[True, False])
        spans = list(zip(parts["stream_from"], parts["stream_to"], strict=True))
        header = ["Selection", "headroom, whole stream (m)",
                  *(_part_label(a, b) for a, b in spans), "runs"]
        rows = []
        for policy in dict.fromkeys(sub["policy"]):
            mine = sub[sub["policy"] == policy]
            cells = {(a, b): fmt_mean_std(m, s) for a, b, m, s in zip(
                mine["stream_from"], mine["stream_to"], mine["share_mean"], mine["share_se"],
                strict=True)}
            whole = mine[(mine["stream_from"] <= 0) & (mine["stream_to"] >= 1)]
            rows.append([paper.policy_name(str(policy)),
                         fmt_num(whole["headroom_m_mean"].iloc[0]) if len(whole) else "n/a",
                         *(cells.get(span, "n/a") for span in spans),
                         int(mine["n_runs"].max())])
        blocks.append(f"#### Scenario {scenario}: share of the headroom closed, mean (s.e.) "
                      "over runs\n\n"
                      + markdown_table(header, rows, ["l", *["r"] * (len(header) - 1)]))
    return "\n".join(blocks)


def headroom_section(share: pd.DataFrame) -> str:
    """The validation report's headroom section: the definition and the tables."""
    return "\n".join([
        "The headroom of a play is Control - Underlying (in-sample): how much better than "
        "the static model a supervised fit of the test recording's own labels does. The "
        "share of it closed is (Control - Reinforced (RSS only)) / (Control - Underlying), "
        "over the plays where Control - Underlying > 0: per run, the sum over those plays "
        "of Control - Reinforced divided by the sum of Control - Underlying. 1 means the "
        "re-estimated model is as good as the in-sample fit, 0 no better than Control, "
        "below 0 worse. Each cell: mean (standard error, std / sqrt(n), ddof = 1) over "
        "runs; \"headroom\" is the run's mean Control - Underlying over its counted plays, "
        "averaged over runs. Also in [headroom.csv](headroom.csv).\n",
        headroom_markdown(share),
    ])


def runs_text(counts: pd.DataFrame) -> str:
    """``scenario A: Greedy 4, ε-Greedy 4; scenario B: ...`` from ``run_counts``."""
    return "; ".join(
        f"scenario {s}: " + ", ".join(f"{paper.policy_name(str(p))} {int(n)}" for p, n in
                                      zip(sub["policy"], sub["n_runs"], strict=True))
        for s, sub in counts.groupby("scenario", sort=True)
    )


def x_text(x: str, bins: int) -> tuple[str, str]:
    """The x label of a validation figure and how its values were formed."""
    if x == "play":
        return "Play", "at each play, over the runs that reach it"
    return ("Share of the test stream processed (%)",
            f"per {100 / bins:g} % bin of the stream (each run's plays in the bin averaged)")


def duty_cycle_markdown(table: pd.DataFrame) -> str:
    """The learned controller against the duty cycle at its energy
    (:func:`~greenloc.reports.validation_stats.duty_cycle_comparison`): one table per scenario and a
    sentence per policy that answers whether the controller beats the timer."""
    header = ["Policy", "runs", "dependence", "power (W): policy / timer",
              "error (m): policy / timer", "timer - policy (m)", "s.e. (m)",
              "accuracy: policy / timer", "policy - timer (points)", "s.e. (points)",
              "verdict"]
    verdicts = {"policy": "the controller is more accurate",
                "timer": "the timer is more accurate",
                "tie": "no difference beyond twice the standard error"}
    blocks = [
        "Each learning policy's duty cycle (`duty-cycle@<policy>`) turned the oracles on in "
        "as many plays as the policy did in the same run, spread evenly at a seeded phase, "
        "over the same plays: the same dependence, so the same oracle energy (its power "
        "differs only by the oracles' switch-ons: a timer spreads them). Error and room "
        "accuracy of the system output over the whole stream (accuracy: plays weighted by "
        "their labelled windows), mean over runs; the differences are paired by run, with "
        "their standard error. Also in [duty_cycles.csv](duty_cycles.csv).\n"]
    for scenario, sub in table.groupby("scenario", sort=True):
        rows = [[paper.policy_name(str(r["policy"])), r["n_runs"], fmt_num(r["dependence"]),
                 f"{fmt_num(r['power_w'])} / {fmt_num(r['power_w_timer'])}",
                 f"{fmt_num(r['err_m'], 3)} / {fmt_num(r['err_m_timer'], 3)}",
                 fmt_num(r["err_gain_m"], 3), fmt_num(r["err_gain_m_se"], 3),
                 f"{fmt_num(100 * r['acc'], 1)} / {fmt_num(100 * r['acc_timer'], 1)} %",
                 fmt_num(100 * r["acc_gain"], 2), fmt_num(100 * r["acc_gain_se"], 2),
                 verdicts[str(r["verdict"])]] for r in sub.to_dict("records")]
        sentences = [
            f"- {paper.policy_name(str(r['policy']))}: at the same dependence "
            f"({fmt_num(r['dependence'])}) the timer's error is "
            f"{fmt_num(abs(r['err_gain_m']), 3)} m "
            f"{'above' if r['err_gain_m'] >= 0 else 'below'} the controller's (s.e. "
            f"{fmt_num(r['err_gain_m_se'], 3)} m, n = {r['n_runs']} runs): "
            f"{verdicts[str(r['verdict'])]}." for r in sub.to_dict("records")]
        blocks.append(f"#### Scenario {scenario}\n\n" + markdown_table(
            header, rows, ["l", *["r"] * 9, "l"]) + "\n" + "\n".join(sentences) + "\n")
    return "\n".join(blocks)


ROOM_KIND_LABELS = {"all": "all", "camera": "camera", "weak": "weak sensor only",
                    "uncovered": "uncovered"}
"""Display names of the room kinds of
:func:`~greenloc.reports.positions.accuracy_by_position`."""


def ordinal(n: int) -> str:
    """``1st``, ``2nd``, ``3rd``, ``4th``, ..., ``11th``, ``21st``."""
    tail = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{tail}"


def fmt_percent(share: object, digits: int = 1) -> str:
    """A share as a percentage, ``83.1 %``; ``—`` when missing."""
    try:
        number = 100 * float(share)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "—"
    return f"{fmt_num(number, digits)} %" if np.isfinite(number) else "—"


def position_cell(rec: Mapping[str, Any]) -> str:
    """A policy's cell of the position table: Reinforced (RSS only)'s accuracy, its
    paired difference to Control in points ± its standard error, and ``↓`` when the
    difference is below minus twice the standard error."""
    diff = fmt_num(100 * float(rec["diff_mean"]), 1)
    sign = "+" if diff != "n/a" and not diff.startswith("-") else ""
    cell = (f"{fmt_percent(rec['acc_reinforced_rss_mean'])} ({sign}{diff} ± "
            f"{fmt_num(100 * float(rec['diff_se']), 1)})")
    return cell + " ↓" if rec["below_2se"] else cell


def position_accuracy_markdown(table: pd.DataFrame) -> str:
    """Room accuracy by position in the stream and room kind
    (:func:`~greenloc.reports.positions.accuracy_by_position`): one table per scenario,
    rows position x room kind, Control, then one column per policy."""
    blocks = []
    for scenario, sub in table.groupby("scenario", sort=True):
        policies = list(dict.fromkeys(sub["policy"]))
        cells = {(r["policy"], r["position"], r["room_kind"]): r
                 for r in sub.to_dict("records")}
        header = ["Recording", "True room", "windows per run", "runs", "Control",
                  *(paper.policy_name(str(p)) for p in policies)]
        rows = []
        for rec in sub.drop_duplicates(["position", "room_kind"]).to_dict("records"):
            pos, kind = rec["position"], rec["room_kind"]
            row: list[object] = [ordinal(int(pos) + 1), ROOM_KIND_LABELS.get(kind, kind),
                                 fmt_num(rec["scenario_n_labelled_mean"], 0),
                                 int(rec["scenario_n_runs"]),
                                 fmt_percent(rec["scenario_control_mean"])]
            row += [position_cell(cells[(p, pos, kind)]) if (p, pos, kind) in cells else "—"
                    for p in policies]
            rows.append(row)
        blocks.append(f"#### Scenario {scenario}: room accuracy of Reinforced (RSS only), "
                      "mean over runs (its difference to Control in points ± s.e.)\n\n"
                      + markdown_table(header, rows, ["l", "l", *["r"] * (len(header) - 2)]))
    return "\n".join(blocks)


def position_accuracy_section(table: pd.DataFrame) -> str:
    """The validation report's section on room accuracy by position in the stream and
    room kind: the reading and the tables."""
    if table.empty:
        return "The records hold no labelled window with a room accuracy.\n"
    return "\n".join([
        "Per run, each model's room accuracy over the labelled windows of the recording "
        "streamed in that place (1st: the first recording of the run's stream) whose true "
        "room a camera covers, only a weak sensor (a PIR) covers, or no oracle covers "
        "(all: every labelled window); plays weighted by their windows, runs without "
        "such a window left out. Control: mean over every run of the scenario (it does "
        "not depend on the policy). Each policy: Reinforced (RSS only), mean over its "
        "runs, and in brackets Reinforced (RSS only) - Control in percentage points, "
        "paired by run, ± its standard error (std / sqrt(n), ddof = 1); ↓ marks a "
        "difference below minus twice its standard error. The system output's accuracy "
        "is in [accuracy_by_position.csv](accuracy_by_position.csv) too.\n",
        position_accuracy_markdown(table),
    ])


def skipped_positions(problem: str) -> str:
    """Why a validation report has no room accuracy by position."""
    return (f"Room accuracy by position is not reported: {problem}. Records with "
            "`position` and the room accuracy by room kind (`n_labelled_<kind>`, "
            "`acc_<model>_<kind>`) get this section.\n")


def validation_report(*, n_plays: int, counts: pd.DataFrame, points: Sequence[float],
                      window: float, x: str, bins: int, band: str,
                      config: Mapping[str, Any] | None, notes: str, table1_md: str,
                      table2_md: str, tests: Mapping[str, pd.DataFrame], oracle_md: str,
                      energy: str, headroom: str, figures: list[str],
                      accuracy_md: str = "", duty_cycle_md: str = "",
                      positions_md: str = "", by_position: bool = False) -> str:
    """The validation ``report.md``: the reading, configuration, notes, Tables 1-2, the
    room accuracy sections, the paired test, oracle use, energy and headroom sections
    (already laid out) and the ``figures`` (Markdown lines). With ``by_position`` (the
    report has the table of ``positions_md``), Table 1 points to it."""
    lines = [
        "# greenloc SPHERE validation: report\n",
        "Reproduction of section 5 of Kozlowski et al. (2018) on the public SPHERE "
        "Challenge data.\n",
        f"- records: {n_plays} plays; runs per scenario/policy: {runs_text(counts)}",
        f"- points of the test stream: {', '.join(point_label(p) + ' %' for p in points)}; "
        "the point play of a run is its first play whose fraction of the stream reaches "
        "the point",
        f"- Table 1 errors: mean over the plays in the last {fmt_num(window * 100, 0)} % of "
        "the stream up to the point play (a window of 0 means the point play alone); "
        "Table 2 dependence: the 0/1 state of the point play; mean and std (ddof = 1) "
        "over runs",
        f"- figures: {x_text(x, bins)[1]}; bands {BAND_TEXT[band]} over runs",
        "- Reinforced is the system output (fused with the cameras in S1); Reinforced "
        "(RSS only) is the re-estimated model on RSS alone\n",
        "## Configuration\n",
        config_markdown(config),
        "## Notes\n",
        (notes.strip() + "\n") if notes.strip() else "No notes were passed.\n",
        "## Table 1: distance error (m)\n",
        "Also in [table1.md](table1.md) and [table1.csv](table1.csv)."
        + (" Room accuracy by the recording's place in the stream and by what covers the "
           "true room: see \"Room accuracy by position in the stream and room kind\" "
           "below." if by_position else "") + "\n",
        table1_md,
        *(["## Room accuracy and error over the whole stream\n", accuracy_md]
          if accuracy_md else []),
        *(["## Room accuracy by position in the stream and room kind\n", positions_md]
          if positions_md else []),
        "## Table 2: dependence on the oracles\n",
        "Also in [table2.md](table2.md) and [table2.csv](table2.csv).\n",
        table2_md,
        "## Reinforced (RSS only) against Control at 100 % of the stream\n",
        "Per run, d = Control - Reinforced (RSS only), both read as in Table 1; the mean of "
        "d over runs is compared with twice its standard error. Also in "
        "[paired_test.csv](paired_test.csv).\n",
        *(paired_test_markdown(t, s, 1.0) for s, t in tests.items()),
        oracle_md,
        "## Energy\n",
        energy,
        *(["## The learned controller against a timer at the same energy\n", duty_cycle_md]
          if duty_cycle_md else []),
        "## Headroom closed (against the in-sample Underlying fit)\n",
        headroom,
        "## Figures\n",
        "greenloc numbers the paper's SPHERE figures 14-19, after the simulation's 2-10 "
        "(in the paper's LaTeX source they are the 11th-16th figure captions, labels "
        "fig:sc_g_dep .. fig:sc_sm_per).\n",
        *figures,
    ]
    return "\n".join(lines)


def skipped_headroom(problem: str) -> str:
    """Why a validation report has no headroom section."""
    return (f"The headroom is not reported: {problem}. Records whose `err_underlying_m` "
            "holds the in-sample Underlying error get an Underlying row in Table 1, a "
            "reference line in Figs 15, 17 and 19 and this section.\n")
