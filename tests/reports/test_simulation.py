"""Simulation tables, figures and report on synthetic records with known values.

The records: one configuration (5 APs, 10 cells), coverages 0.5 and 1.0, policies
greedy and softmax, layouts 0..2, plays 0..29, and

- Control = 3 + layout (constant over plays);
- Reinforced RSS only = 2 + 0.1 layout + 0.01 play + (1 - coverage), minus 1 for
  softmax;
- Underlying = 1;
- layout L is in S1 for plays < 3 (L + 1), so its dependence is 0.1 (L + 1);
- the system output is the RSS-only error minus 0.5 in S1.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from greenloc.atomic import TEMP_SUFFIX
from greenloc.errors import GreenlocError
from greenloc.reports import (
    figure_dependence_vs_play,
    figure_error_vs_coverage,
    figure_error_vs_play,
    paper_comparison_simulation,
    summarise_simulation,
    write_simulation_report,
)

N_PLAYS = 30


def make_records(policies: tuple[str, ...] = ("greedy", "softmax")) -> pd.DataFrame:
    rows = []
    for policy in policies:
        for coverage in (0.5, 1.0):
            for layout in range(3):
                for play in range(N_PLAYS):
                    s1 = play < 3 * (layout + 1)
                    rss = 2 + 0.1 * layout + 0.01 * play + (1 - coverage)
                    if policy == "softmax":
                        rss -= 1.0
                    rows.append({
                        "n_aps": 5, "n_cells": 10, "coverage": coverage, "policy": policy,
                        "layout": layout, "play": play, "mode": "S1" if s1 else "S2",
                        "error_t": 0.0, "reward": 0.0, "oracles_on": s1,
                        "err_underlying_m": 1.0, "err_control_m": 3.0 + layout,
                        "err_reinforced_m": rss - 0.5 if s1 else rss,
                        "err_reinforced_rss_m": rss,
                    })
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def records() -> pd.DataFrame:
    return make_records()


def _row(summary: pd.DataFrame, **keys: object) -> pd.Series:
    mask = np.ones(len(summary), dtype=bool)
    for k, v in keys.items():
        mask &= (summary[k] == v).to_numpy()
    assert mask.sum() == 1
    return summary[mask].iloc[0]


def test_summary_known_values(records: pd.DataFrame) -> None:
    summary = summarise_simulation(records, last_plays=10)
    assert len(summary) == 4
    assert list(summary["policy"]) == ["greedy", "greedy", "softmax", "softmax"]
    row = _row(summary, policy="greedy", coverage=1.0)
    assert row["n_layouts"] == 3
    # Control: 3, 4, 5 over layouts
    assert row["err_control_m_mean"] == pytest.approx(4.0)
    assert row["err_control_m_std"] == pytest.approx(1.0)
    # RSS only over plays 20..29: 2 + 0.1 L + 0.245
    assert row["err_reinforced_rss_m_mean"] == pytest.approx(2.345)
    assert row["err_reinforced_rss_m_std"] == pytest.approx(0.1)
    # the last 10 plays are all in S2, so the system output equals RSS only
    assert row["err_reinforced_m_mean"] == pytest.approx(2.345)
    assert row["err_underlying_m_mean"] == pytest.approx(1.0)
    assert row["err_underlying_m_std"] == pytest.approx(0.0)
    assert row["dependence_mean"] == pytest.approx(0.2)
    assert row["dependence_std"] == pytest.approx(0.1)
    assert row["improvement_m_mean"] == pytest.approx(4.0 - 2.345)
    soft = _row(summary, policy="softmax", coverage=0.5)
    assert soft["err_reinforced_rss_m_mean"] == pytest.approx(2.345 + 0.5 - 1.0)


def test_summary_last_plays_and_pooling(records: pd.DataFrame) -> None:
    whole = summarise_simulation(records, last_plays=N_PLAYS)
    row = _row(whole, policy="greedy", coverage=1.0)
    assert row["err_reinforced_rss_m_mean"] == pytest.approx(2.1 + 0.145)
    # system output over all plays: minus 0.5 on 3 (L + 1) of 30 plays
    assert row["err_reinforced_m_mean"] == pytest.approx(2.245 - 0.5 * 0.2)
    more = summarise_simulation(records, last_plays=1000)
    pd.testing.assert_frame_equal(more, whole)
    pooled = summarise_simulation(records, by=("policy",))
    g = _row(pooled, policy="greedy")
    assert g["n_layouts"] == 6
    assert g["err_reinforced_rss_m_mean"] == pytest.approx(2.345 + 0.25)
    with pytest.raises(GreenlocError, match="layout"):
        summarise_simulation(records, by=("layout",))
    with pytest.raises(GreenlocError, match="last_plays"):
        summarise_simulation(records, last_plays=0)


def test_single_layout_std_is_nan(records: pd.DataFrame) -> None:
    one = summarise_simulation(records[records["layout"] == 0])
    assert one["n_layouts"].eq(1).all()
    assert one["err_control_m_std"].isna().all()


def figure_line(fig: Figure, label: str) -> np.ndarray:
    """The y values of the line ``label`` of a report figure (the validation's too)."""
    for line in fig.axes[0].get_lines():
        if line.get_label() == label:
            return np.asarray(line.get_ydata(), dtype=float)
    raise AssertionError(f"no line {label!r}")


def assert_each_refuses_naming(calls: list[Callable[[], object]], columns: list[str]) -> None:
    """Each call refuses records without ``columns``, naming every one of them."""
    for call in calls:
        with pytest.raises(GreenlocError) as info:
            call()
        for col in columns:
            assert col in str(info.value)


def assert_links_resolve(text: str, out: Path, at_least: int) -> None:
    """The report's Markdown links (``at_least`` of them) are files under ``out``."""
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert len(links) >= at_least
    for link in links:
        assert (out / link).is_file(), link


def test_figure_error_vs_coverage_values(records: pd.DataFrame) -> None:
    fig = figure_error_vs_coverage(records, "greedy")
    assert isinstance(fig, Figure)
    np.testing.assert_allclose(figure_line(fig, "Control"), [4.0, 4.0])
    np.testing.assert_allclose(figure_line(fig, "Reinforced (RSS only)"), [2.845, 2.345])
    np.testing.assert_allclose(figure_line(fig, "Underlying"), [1.0, 1.0])
    assert len(fig.axes[0].collections) == 3  # bands of Control, RSS only, Underlying
    fig = figure_error_vs_coverage(records, "greedy", show_system=False, band="ci95")
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert "Reinforced (system output)" not in labels
    band = fig.axes[0].collections[0].get_paths()[0].vertices[:, 1]
    half = 1.96 * 1.0 / math.sqrt(3)
    assert band.max() == pytest.approx(4.0 + half)
    assert band.min() == pytest.approx(4.0 - half)


def test_figure_dependence_values(records: pd.DataFrame) -> None:
    fig = figure_dependence_vs_play(records, "greedy")
    share = figure_line(fig, "Share of runs in S1 at this play")
    expected = np.repeat([1.0, 2 / 3, 1 / 3, 0.0], [3, 3, 3, N_PLAYS - 9])
    np.testing.assert_allclose(share, expected)
    cumulative = figure_line(fig, "Cumulative dependence (plays 1..t)")
    assert cumulative[0] == pytest.approx(1.0)
    assert cumulative[-1] == pytest.approx(0.2)
    np.testing.assert_allclose(fig.axes[0].get_lines()[0].get_xdata(), np.arange(1, 31))


def test_figure_error_vs_play_values_and_filter(records: pd.DataFrame) -> None:
    fig = figure_error_vs_play(records, "softmax", {"coverage": 1.0})
    rss = figure_line(fig, "Reinforced (RSS only)")
    np.testing.assert_allclose(rss, 2.1 + 0.01 * np.arange(N_PLAYS) - 1.0)
    np.testing.assert_allclose(figure_line(fig, "Control"), 4.0)
    system = figure_line(fig, "Reinforced (system output)")
    assert system[0] == pytest.approx(rss[0] - 0.5)
    assert system[-1] == pytest.approx(rss[-1])
    caption = fig._supxlabel.get_text()  # type: ignore[attr-defined]
    assert "coverage = 1.0" in caption and "3 layout runs" in caption
    fig = figure_error_vs_play(records, "greedy", "coverage < 0.9 and layout == 0")
    np.testing.assert_allclose(figure_line(fig, "Control"), 3.0)


def test_filter_errors(records: pd.DataFrame) -> None:
    with pytest.raises(GreenlocError, match="no records match"):
        figure_error_vs_play(records, "greedy", {"coverage": 0.3})
    with pytest.raises(GreenlocError, match="colour"):
        figure_error_vs_play(records, "greedy", {"colour": 1})
    with pytest.raises(GreenlocError, match="bad filter"):
        figure_error_vs_play(records, "greedy", "no_such_column > 1")
    with pytest.raises(GreenlocError, match="epsilon-greedy"):
        figure_dependence_vs_play(records, "epsilon-greedy")
    with pytest.raises(GreenlocError, match="band"):
        figure_error_vs_play(records, "greedy", band="iqr")  # type: ignore[arg-type]


def test_paper_comparison(records: pd.DataFrame) -> None:
    cmp = paper_comparison_simulation(records, early=(1, 25), late=(21, 30))
    assert list(cmp["policy"]) == ["greedy", "softmax"]
    g = cmp.set_index("policy").loc["greedy"]
    assert g["dependence_plays_1_25"] == pytest.approx((3 + 6 + 9) / 3 / 25)
    assert g["dependence_plays_21_30"] == pytest.approx(0.0)
    assert g["max_coverage"] == 1.0
    assert g["improvement_max_coverage_m"] == pytest.approx(4.0 - 2.345)
    assert g["improvement_mean_over_coverages_m"] == pytest.approx(4.0 - 2.595)
    assert g["dependence_agrees"]
    assert not g["improvement_agrees"]
    assert "agrees" in g["verdict"] and "differs" in g["verdict"]
    assert "0.91 m above" in g["verdict"]  # 1.655 - 0.75
    s = cmp.set_index("policy").loc["softmax"]
    assert s["improvement_max_coverage_m"] == pytest.approx(2.655)
    assert not s["dependence_agrees"]
    assert "0.15 below" in s["verdict"]


def test_paper_comparison_without_late_plays(records: pd.DataFrame) -> None:
    cmp = paper_comparison_simulation(records)  # plays 51-100 do not exist
    assert cmp["dependence_plays_51_100"].isna().all()
    assert cmp["dependence_agrees"].isna().all()
    assert all("cannot be judged" in v for v in cmp["verdict"])


def test_unknown_policy_has_no_claim() -> None:
    cmp = paper_comparison_simulation(make_records(("random",)))
    assert "no claim" in cmp["verdict"].iloc[0]


@pytest.mark.parametrize("drop", [["err_control_m"], ["mode", "play"]])
def test_missing_columns(records: pd.DataFrame, drop: list[str]) -> None:
    bad = records.drop(columns=drop)
    assert_each_refuses_naming([lambda: summarise_simulation(bad),
                                lambda: figure_error_vs_play(bad, "greedy"),
                                lambda: paper_comparison_simulation(bad)], drop)


def test_bad_records(records: pd.DataFrame) -> None:
    with pytest.raises(GreenlocError, match="empty"):
        summarise_simulation(records.iloc[:0])
    with pytest.raises(GreenlocError, match="DataFrame"):
        summarise_simulation([1, 2, 3])  # type: ignore[arg-type]
    with pytest.raises(GreenlocError, match="S3"):
        summarise_simulation(records.assign(mode="S3"))
    with pytest.raises(GreenlocError, match="duplicated"):
        summarise_simulation(pd.concat([records, records.iloc[:1]]))
    with pytest.raises(GreenlocError, match="coverage"):
        summarise_simulation(records.assign(coverage=0.0))


def test_write_simulation_report(records: pd.DataFrame, tmp_path: Path) -> None:
    out = tmp_path / "sim"
    report = write_simulation_report(records, out, config={"seed": 7, "layouts": 3})
    assert report == out / "report.md"
    text = report.read_text(encoding="utf-8")
    assert text.startswith("# ")
    assert '"seed": 7' in text
    assert "| Greedy |" in text and "| Softmax |" in text
    assert "4.00 (1.00)" in text  # Control mean (std)
    assert "agrees" in text or "differs" in text
    end = records[records["play"] >= records["play"].max() - 9]
    gap = end["err_control_m"].mean() - end["err_underlying_m"].mean()
    assert f"= {gap:.2f} m on average" in text  # the room for improvement, from the data
    figs = out / "figures"
    for stem in ("fig02_error_vs_coverage_greedy", "fig04_error_vs_coverage_softmax",
                 "fig05_dependence_greedy", "fig06_error_vs_play_greedy",
                 "fig09_dependence_softmax", "fig10_error_vs_play_softmax"):
        for ext in (".png", ".pdf"):
            path = figs / (stem + ext)
            assert path.is_file() and path.stat().st_size > 1000, path
    assert not (figs / "fig03_error_vs_coverage_epsilon-greedy.png").exists()
    assert_links_resolve(text, out, 18)
    summary = pd.read_csv(out / "summary.csv")
    pd.testing.assert_frame_equal(summary, summarise_simulation(records), check_dtype=False)
    assert (out / "paper_comparison.csv").stat().st_size > 0
    assert not [p for p in out.rglob("*") if p.name.endswith(TEMP_SUFFIX)]


def test_report_checks_records_before_writing(records: pd.DataFrame, tmp_path: Path) -> None:
    with pytest.raises(GreenlocError, match="err_control_m"):
        write_simulation_report(records.drop(columns="err_control_m"), tmp_path / "x")
    assert not (tmp_path / "x").exists()
