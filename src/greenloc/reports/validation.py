"""The SPHERE validation (paper section 5): its report.

This module composes :mod:`~greenloc.reports.stats` (the numbers),
:mod:`~greenloc.reports.figures` (the figures) and :mod:`~greenloc.reports.text` (the
Markdown) and writes the files; see ``docs/reports.md`` for what each file holds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from greenloc.atomic import write_csv, write_text
from greenloc.records import matched_policy
from greenloc.reports import checks, figures, paper, positions, stats, text, validation_stats
from greenloc.reports.files import FigureDrawing, FigureJob, figure_stem, slug
from greenloc.reports.stats import Band, XAxis

Entry = tuple[FigureJob, str, int | None]
"""A figure of the report: its job, its title and the paper's figure number (or None)."""


def _scenario_figures(frame: pd.DataFrame, scenario: str, fig_dir: Path, *, x: XAxis,
                      bins: int, band: Band, formats: tuple[str, ...]) -> list[Entry]:
    """Figs 14-19 of one scenario: each policy's records and what to draw of them."""
    entries: list[Entry] = []
    sub = frame[frame["scenario"] == scenario]
    for policy in stats.order_policies(list(sub["policy"].unique())):
        if matched_policy(policy) is not None:
            continue  # a timer's dependence is its schedule; it is on the trade-off figure
        name = paper.policy_name(policy)
        mine = sub[sub["policy"] == policy]
        for kind, make, title in (
                ("validation_dependence", figures.figure_validation_dependence,
                 f"Oracle sensors dependence, {name}"),
                ("validation_error", figures.figure_validation_error,
                 f"Distance error, {name}")):
            job = FigureJob(make, (mine, policy, scenario),
                            fig_dir / figure_stem(kind, policy, slug(scenario)), formats,
                            {"x": x, "bins": bins, "band": band})
            entries.append((job, f"{title}, scenario {scenario}",
                            paper.figure_number(kind, policy)))
    return entries


def _figure_lines(entries: Sequence[Entry], paths: Iterator[list[Path]]) -> list[str]:
    """The Markdown of saved figures: each entry's paths, the next of ``paths``."""
    lines: list[str] = []
    for _, title, number in entries:
        lines += text.figure_entry(title, next(paths), number)
    return lines


def _energy_tables(frame: pd.DataFrame, out: Path, scenarios: Sequence[str], *,
                   points: tuple[float, ...], window: float, band: Band,
                   formats: tuple[str, ...]) -> tuple[pd.DataFrame, list[Entry]]:
    """Write the energy tables of records with energy; return the energy at the points
    and the trade-off figures to draw."""
    at_points = validation_stats.energy_at_points(frame, points)
    write_csv(out / "energy.csv", at_points)
    by_scenario = {s: validation_stats.validation_tradeoff(frame, s, window=window)
                   for s in scenarios}
    tradeoffs = pd.concat([t.assign(scenario=s) for s, t in by_scenario.items()],
                          ignore_index=True)
    write_csv(out / "energy_tradeoff.csv",
              tradeoffs[["scenario", *[c for c in tradeoffs.columns if c != "scenario"]]])
    entries: list[Entry] = [
        (FigureJob(figures.figure_tradeoff_table, (table, scenario),
                   out / "figures" / f"energy_tradeoff_{slug(scenario)}", formats,
                   {"window": window, "band": band}),
         f"Distance error against energy, per policy, scenario {scenario}", None)
        for scenario, table in by_scenario.items()]
    return at_points, entries


def _headroom_section(frame: pd.DataFrame, out: Path) -> str:
    """Write ``headroom.csv`` and return the headroom section, or say why there is none."""
    problem = checks.underlying_problem(frame)
    if problem is not None:
        return text.skipped_headroom(problem)
    share = validation_stats.headroom_share(frame)
    write_csv(out / "headroom.csv", share)
    return text.headroom_section(share)


def _positions_section(frame: pd.DataFrame) -> tuple[pd.DataFrame | None, str]:
    """The table of room accuracy by position and room kind (None without one) and its
    report section: a sentence why when the records hold room accuracy but not by
    position, nothing when they hold no room accuracy."""
    if not validation_stats.validation_accuracies(frame):
        return None, ""
    problem = positions.position_problem(frame)
    if problem is not None:
        return None, text.skipped_positions(problem)
    table = positions.accuracy_by_position(frame)
    return table, text.position_accuracy_section(table)


def write_validation_report(records: pd.DataFrame, out_dir: str | Path,
                            config: Mapping[str, Any] | None = None,
                            notes: str | Callable[[], str] = "", *,
                            points: Sequence[float] = paper.POINTS,
                            window: float = validation_stats.DEFAULT_WINDOW, x: XAxis = "fraction",
                            bins: int = 20, band: Band = "std",
                            formats: tuple[str, ...] = ("png", "pdf"), workers: int = 1) -> Path:
    """Write the validation report into ``out_dir`` and return the path of report.md.

    Files: ``table1.csv``, ``table2.csv``, ``table1.md``, ``table2.md`` (ours beside
    the paper's), ``paired_test.csv``
    (:func:`~greenloc.reports.validation_stats.reinforced_vs_control_test` per scenario),
    ``oracle_use.csv`` (when the records have ``oracle_seconds``),
    ``energy.csv`` and ``energy_tradeoff.csv`` (when every play has energy),
    ``headroom.csv`` (when the records hold the in-sample Underlying error),
    ``duty_cycles.csv`` (when the records hold duty cycles matched to the policies,
    :func:`~greenloc.reports.validation_stats.duty_cycle_comparison`), ``accuracy_by_position.csv``
    (when the records hold room accuracy and ``position``,
    :func:`~greenloc.reports.positions.accuracy_by_position`),
    ``figures/fig14_dependence_<policy>_<scenario>.png|pdf`` .. ``fig19_error_...``,
    ``figures/energy_tradeoff_<scenario>.png|pdf`` (with energy) and ``report.md``
    with the tables, the paired test, energy, headroom, the figures and ``notes``.
    Every file is written atomically; the records are checked first. ``workers``
    processes draw the figures (:class:`~greenloc.reports.files.FigureDrawing`) while
    this process writes the tables; ``notes`` may be a function returning them, called
    meanwhile too.
    """
    checks.check_band(band)
    checks.check_x(x, bins)
    frame = checks.prepare_validation(records)
    energy_problem = checks.energy_problem(frame)
    if energy_problem is None:
        checks.check_energy(frame, "validation records")
    pts = checks.check_points(points)
    window = checks.check_window(window)
    out = Path(out_dir)
    scenarios = sorted(frame["scenario"].unique())
    by_position, positions_md = _positions_section(frame)  # checks position before writing
    with FigureDrawing(workers) as drawing:  # drawn meanwhile, by the workers
        by_scenario = [_scenario_figures(frame, scenario, out / "figures", x=x, bins=bins,
                                         band=band, formats=formats) for scenario in scenarios]
        scenario_figures = drawing.start([job for part in by_scenario for job, _, _ in part])
        t1 = validation_stats.table1(frame, pts, window=window)
        t2 = validation_stats.table2(frame, pts)
        tests = {s: validation_stats.reinforced_vs_control_test(frame, s, window=window)
                 for s in scenarios}
        paired = pd.concat([t.assign(scenario=s) for s, t in tests.items()], ignore_index=True)
        paired = paired[["scenario", *[c for c in paired.columns if c != "scenario"]]]
        t1_md, t2_md = text.table1_markdown(t1), text.table2_markdown(t2)

        write_csv(out / "table1.csv", t1)
        write_csv(out / "table2.csv", t2)
        write_text(out / "table1.md", "### Table 1: SPHERE distance error\n\n" + t1_md)
        write_text(out / "table2.md", "### Table 2: SPHERE dependence on oracles\n\n" + t2_md)
        write_csv(out / "paired_test.csv", paired)
        accuracy_md = ""
        if "n_labelled" in frame.columns and validation_stats.validation_accuracies(frame):
            accuracy = validation_stats.stream_accuracy(frame)
            write_csv(out / "accuracy.csv", accuracy)
            accuracy_md = text.stream_accuracy_markdown(accuracy)
        if by_position is not None:
            write_csv(out / "accuracy_by_position.csv", by_position)
        oracle_md = ""
        if "oracle_seconds" in frame.columns:
            use = validation_stats.oracle_use(frame)
            write_csv(out / "oracle_use.csv", use)
            oracle_md = "## Oracle use\n\n" + text.oracle_markdown(use)
        energy_at, energy_figures = (None, []) if energy_problem is not None else \
            _energy_tables(frame, out, scenarios, points=pts, window=window, band=band,
                           formats=formats)
        energy_started = drawing.start([job for job, _, _ in energy_figures])
        headroom = _headroom_section(frame, out)
        duty_cycles = validation_stats.duty_cycle_comparison(frame)
        duty_cycle_md = ""
        if not duty_cycles.empty:
            write_csv(out / "duty_cycles.csv", duty_cycles)
            duty_cycle_md = text.duty_cycle_markdown(duty_cycles)
        notes_md = notes() if callable(notes) else notes
        energy_md = _figure_lines(energy_figures, iter(drawing.paths(energy_started)))
        saved = iter(drawing.paths(scenario_figures))  # in their order
    energy = text.skipped_energy(energy_problem) if energy_problem is not None \
        else text.validation_energy_section(validation_stats.validation_energy(frame),
                                            energy_at, energy_md)
    figure_md: list[str] = []
    for scenario, part in zip(scenarios, by_scenario, strict=True):
        figure_md += [f"### Scenario {scenario}\n", *_figure_lines(part, saved)]
    report = text.validation_report(
        n_plays=len(frame), counts=validation_stats.run_counts(frame), points=pts, window=window,
        x=x, bins=bins, band=band, config=config, notes=notes_md, table1_md=t1_md,
        table2_md=t2_md, tests=tests, oracle_md=oracle_md, energy=energy, headroom=headroom,
        figures=figure_md, accuracy_md=accuracy_md, duty_cycle_md=duty_cycle_md,
        positions_md=positions_md, by_position=by_position is not None and not by_position.empty)
    return write_text(out / "report.md", report)
