"""The simulation study (paper section 4): its comparison with the paper and its report.

This module composes :mod:`~greenloc.reports.stats` (the numbers),
:mod:`~greenloc.reports.figures` (the figures) and :mod:`~greenloc.reports.text` (the
Markdown) and writes the files; see ``docs/reports.md`` for what each file holds.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from greenloc.atomic import write_csv, write_text
from greenloc.reports import checks, figures, paper, simulation_stats, stats, text
from greenloc.reports.checks import Where
from greenloc.reports.files import figure_stem, save_figure
from greenloc.reports.stats import Band


def paper_comparison_simulation(records: pd.DataFrame, *, last_plays: int = 10,
                                early: tuple[int, int] = (1, 25),
                                late: tuple[int, int] = (51, 100)) -> pd.DataFrame:
    """Per policy, our simulation numbers beside the paper's claims, with a verdict.

    The columns of :func:`greenloc.reports.simulation_stats.simulation_claims` and a one-sentence
    ``verdict`` generated from them (:func:`greenloc.reports.text.verdict`).
    """
    claims = simulation_stats.simulation_claims(records, last_plays=last_plays, early=early,
                                                late=late)
    return claims.assign(verdict=[text.verdict(rec) for rec in claims.to_dict("records")])


def _policy_figures(frame: pd.DataFrame, policy: str, fig_dir: Path, *, last_plays: int,
                    band: Band, play_where: Where, formats: tuple[str, ...]) -> list[str]:
    """Save Figs 2-10 of one policy and return their Markdown."""
    name = paper.policy_name(policy)
    items = [
        ("error_vs_coverage",
         lambda: figures.figure_error_vs_coverage(frame, policy, last_plays=last_plays,
                                                  band=band),
         f"Distance error vs oracle coverage, {name}"),
        ("dependence",
         lambda: figures.figure_dependence_vs_play(frame, policy, play_where, band=band),
         f"Oracle sensors dependence vs play, {name}"),
        ("error_vs_play",
         lambda: figures.figure_error_vs_play(frame, policy, play_where, band=band),
         f"Distance error vs play, {name}"),
    ]
    lines = [f"### {name}\n"]
    for kind, make, title in items:
        paths = save_figure(make(), fig_dir / figure_stem(kind, policy), formats)
        lines += text.figure_entry(title, paths, paper.figure_number(kind, policy))
    return lines


def _energy_section(frame: pd.DataFrame, out: Path, summaries: tuple[pd.DataFrame, ...], *,
                    last_plays: int, band: Band, play_where: Where,
                    formats: tuple[str, ...]) -> str:
    """Write the energy trade-off (CSV and figure) and return the energy section, or
    say why there is none."""
    problem = checks.energy_problem(frame)
    if problem is not None:
        return text.skipped_energy(problem)
    by_policy, by_coverage = summaries
    pooled = checks.select_simulation(frame, None, play_where)
    write_csv(out / "energy_tradeoff.csv",
              simulation_stats.simulation_tradeoff(pooled, last_plays=last_plays))
    fig = figures.figure_simulation_tradeoff(pooled, play_where, last_plays=last_plays,
                                             band=band)
    paths = save_figure(fig, out / "figures" / "energy_tradeoff", formats)
    entry = text.figure_entry("Distance error against energy, per policy", paths)
    return text.simulation_energy_section(by_policy, by_coverage, entry)


def write_simulation_report(records: pd.DataFrame, out_dir: str | Path,
                            config: Mapping[str, Any] | None = None, *,
                            last_plays: int = 10, band: Band = "std",
                            play_where: Where = None,
                            formats: tuple[str, ...] = ("png", "pdf")) -> Path:
    """Write the simulation report into ``out_dir`` and return the path of report.md.

    Files: ``summary.csv`` (per configuration), ``summary_by_coverage.csv`` (pooled
    over AP/cell configurations), ``paper_comparison.csv``, ``figures/figNN_*.png``
    and ``.pdf`` (Figs 2-4 error vs coverage, Figs 5-10 dependence and error vs play,
    per policy; the per-play figures use ``play_where``, default every record), and,
    when every play has energy, ``energy_tradeoff.csv`` and
    ``figures/energy_tradeoff.png|pdf`` (over ``play_where`` too); then
    ``report.md``. Every file is written atomically; the records are checked before
    anything is written.
    """
    checks.check_band(band)
    frame = checks.prepare_simulation(records)
    out = Path(out_dir)
    summary = simulation_stats.summarise_simulation(frame, last_plays)
    by_cov = simulation_stats.summarise_simulation(frame, last_plays, by=("policy", "coverage"))
    by_policy = simulation_stats.summarise_simulation(frame, last_plays, by=("policy",))
    comparison = paper_comparison_simulation(frame, last_plays=last_plays)
    policies = stats.order_policies(list(frame["policy"].unique()))

    write_csv(out / "summary.csv", summary)
    write_csv(out / "summary_by_coverage.csv", by_cov)
    write_csv(out / "paper_comparison.csv", comparison)
    figure_md: list[str] = []
    for policy in policies:
        figure_md += _policy_figures(frame, policy, out / "figures", last_plays=last_plays,
                                     band=band, play_where=play_where, formats=formats)
    energy = _energy_section(frame, out, (by_policy, by_cov), last_plays=last_plays,
                             band=band, play_where=play_where, formats=formats)
    report = text.simulation_report(
        n_plays=len(frame), summary=summary, by_coverage=by_cov, comparison=comparison,
        gap=simulation_stats.end_of_run_gap(frame, last_plays), policies=policies, config=config,
        last_plays=last_plays, band=band, play_where=play_where, figures=figure_md,
        energy=energy)
    return write_text(out / "report.md", report)
