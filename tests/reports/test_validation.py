"""SPHERE tables, figures and report on synthetic records with known values.

The records: scenarios A and B, policies greedy and epsilon-greedy, runs 0..3,
20 plays per run (fraction (k + 1) / 20, so 25 %, 50 %, 100 % are reached exactly
at plays 4, 9, 19), and

- Control = 5 + run;
- greedy: Reinforced RSS only = 4 - 0.1 play - 0.2 run;
- epsilon-greedy: Reinforced RSS only = Control - 0.1 - (+1 for even runs, -1 for
  odd), so that Control - RSS only = 1.1, -0.9, 1.1, -0.9 (mean 0.1);
- run r is in S1 for plays < 5 r; the system output is RSS only minus 1 in S1.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from greenloc.atomic import TEMP_SUFFIX
from greenloc.errors import GreenlocError
from greenloc.reports import (
    at_points,
    figure_validation_dependence,
    figure_validation_error,
    oracle_use,
    reinforced_vs_control_test,
    table1,
    table1_markdown,
    table2,
    table2_markdown,
    write_validation_report,
)
from tests.reports.test_simulation import (
    assert_each_refuses_naming,
    assert_links_resolve,
    figure_line,
)

N_PLAYS = 20
RUNS = 4


def make_records() -> pd.DataFrame:
    rows = []
    for scenario in ("A", "B"):
        for policy in ("greedy", "epsilon-greedy"):
            for run in range(RUNS):
                for play in range(N_PLAYS):
                    control = 5.0 + run
                    if policy == "greedy":
                        rss = 4.0 - 0.1 * play - 0.2 * run
                    else:
                        rss = control - 0.1 - (1.0 if run % 2 == 0 else -1.0)
                    s1 = play < 5 * run
                    rows.append({
                        "scenario": scenario, "run": run, "policy": policy, "play": play,
                        "fraction": (play + 1) / N_PLAYS, "mode": "S1" if s1 else "S2",
                        "err_control_m": control, "err_reinforced_m": rss - 1.0 if s1 else rss,
                        "err_reinforced_rss_m": rss, "oracle_seconds": 60.0 if s1 else 0.0,
                    })
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def records() -> pd.DataFrame:
    return make_records()


STD_0123 = float(np.std([0, 1, 2, 3], ddof=1))


def _t1(t1: pd.DataFrame, scenario: str, policy: str, model: str) -> pd.Series:
    sel = t1[(t1["scenario"] == scenario) & (t1["policy"] == policy) & (t1["model"] == model)]
    assert len(sel) == 1
    return sel.iloc[0]


def test_table1_window(records: pd.DataFrame) -> None:
    t1 = table1(records)  # window 0.1: fractions (p - 0.1, p] = 2 plays
    assert set(t1["model"]) == {"Control", "Reinforced", "Reinforced (RSS only)"}
    assert len(t1) == 2 * 2 * 3
    c = _t1(t1, "A", "greedy", "Control")
    for lab in ("25", "50", "100"):
        assert c[f"p{lab}_mean"] == pytest.approx(6.5)
        assert c[f"p{lab}_std"] == pytest.approx(STD_0123)
        assert c[f"p{lab}_n"] == RUNS
    r = _t1(t1, "A", "greedy", "Reinforced (RSS only)")
    # plays 3, 4 at 25 %; 8, 9 at 50 %; 18, 19 at 100 %; minus 0.2 run (mean 0.3)
    assert r["p25_mean"] == pytest.approx(4 - 0.35 - 0.3)
    assert r["p50_mean"] == pytest.approx(4 - 0.85 - 0.3)
    assert r["p100_mean"] == pytest.approx(4 - 1.85 - 0.3)
    assert r["p100_std"] == pytest.approx(0.2 * STD_0123)
    s = _t1(t1, "A", "greedy", "Reinforced")
    # at 25 %: runs 1-3 are in S1 on plays 3 and 4 (minus 1); run 0 is not
    assert s["p25_mean"] == pytest.approx(r["p25_mean"] - 0.75)
    # at 50 %: plays 8 and 9 in S1 for runs 2 and 3 only
    assert s["p50_mean"] == pytest.approx(r["p50_mean"] - 0.5)
    assert s["p100_mean"] == pytest.approx(r["p100_mean"])
    # row order: scenario, then the paper's policy order, then model
    assert list(t1["policy"][:3]) == ["greedy"] * 3
    assert list(t1["model"][:3]) == ["Control", "Reinforced", "Reinforced (RSS only)"]


def test_table1_point_play_only(records: pd.DataFrame) -> None:
    t1 = table1(records, window=0.0)
    r = _t1(t1, "B", "greedy", "Reinforced (RSS only)")
    assert r["p25_mean"] == pytest.approx(4 - 0.4 - 0.3)
    assert r["p100_mean"] == pytest.approx(4 - 1.9 - 0.3)
    whole = table1(records, points=(1.0,), window=1.0)
    r = _t1(whole, "B", "greedy", "Reinforced (RSS only)")
    assert r["p100_mean"] == pytest.approx(4 - 0.95 - 0.3)
    assert [c for c in whole.columns if re.match(r"p\d", c)] == ["p100_mean", "p100_std",
                                                                   "p100_n"]


def test_point_play_is_first_to_reach(records: pd.DataFrame) -> None:
    # 7 plays: fractions 1/7 .. 7/7; 25 % is first reached at play 1 (2/7)
    seven = records[(records["play"] < 7) & (records["scenario"] == "A")].copy()
    seven["fraction"] = (seven["play"] + 1) / 7
    pts = at_points(seven, (0.25, 0.5, 1.0), window=0.1)
    g = pts[(pts["policy"] == "greedy") & (pts["run"] == 0)].set_index("point")
    assert list(g["play"]) == [1, 3, 6]
    # (0.15, 0.25] holds no play before 2/7; (0.4, 0.5] holds 3/7; (0.9, 1] none before 7/7
    assert list(g["n_window"]) == [1, 2, 1]
    # a run that stops early is left out at the later points
    short = records[~((records["run"] == 0) & (records["play"] > 10))]
    t2 = table2(short)
    row = t2[(t2["scenario"] == "A") & (t2["policy"] == "greedy")].iloc[0]
    assert row["p50_n"] == RUNS and row["p100_n"] == RUNS - 1


def test_table2_bernoulli(records: pd.DataFrame) -> None:
    t2 = table2(records)
    row = t2[(t2["scenario"] == "A") & (t2["policy"] == "greedy")].iloc[0]
    # S1 at play 4: runs 1, 2, 3; at play 9: runs 2, 3; at play 19: none
    assert row["p25_mean"] == pytest.approx(0.75)
    assert row["p25_std"] == pytest.approx(np.std([0, 1, 1, 1], ddof=1))
    assert row["p50_mean"] == pytest.approx(0.5)
    assert row["p50_std"] == pytest.approx(np.std([0, 0, 1, 1], ddof=1))
    assert row["p100_mean"] == 0.0 and row["p100_std"] == 0.0
    assert list(t2["policy"][:2]) == ["greedy", "epsilon-greedy"]


def test_paired_test(records: pd.DataFrame) -> None:
    test = reinforced_vs_control_test(records, "B").set_index("policy")
    g = test.loc["greedy"]
    # d = 5 + r - (4 - 1.85 - 0.2 r) = 2.85 + 1.2 r
    assert g["n_runs"] == RUNS
    assert g["mean_diff_m"] == pytest.approx(2.85 + 1.8)
    assert g["se_m"] == pytest.approx(1.2 * STD_0123 / 2)
    assert g["t"] == pytest.approx(g["mean_diff_m"] / g["se_m"])
    assert bool(g["exceeds_2se"])
    e = test.loc["epsilon-greedy"]
    assert e["mean_diff_m"] == pytest.approx(0.1)
    assert e["se_m"] == pytest.approx(math.sqrt(4 / 3) / 2)
    assert not bool(e["exceeds_2se"])
    with pytest.raises(GreenlocError, match="scenario 'C'"):
        reinforced_vs_control_test(records, "C")


def test_oracle_use(records: pd.DataFrame) -> None:
    use = oracle_use(records)
    row = use[(use["scenario"] == "A") & (use["policy"] == "greedy")].iloc[0]
    assert row["oracle_seconds_mean"] == pytest.approx(60 * 5 * 1.5)
    assert row["dependence_mean"] == pytest.approx(7.5 / 20)
    with pytest.raises(GreenlocError, match="oracle_seconds"):
        oracle_use(records.drop(columns="oracle_seconds"))


def test_markdown_beside_paper(records: pd.DataFrame) -> None:
    md1 = table1_markdown(table1(records))
    assert "#### Scenario A" in md1 and "#### Scenario B" in md1
    assert "| Greedy | Control | 6.50 (1.29) | 4.79 (0.41) |" in md1
    assert "| ε-Greedy | Reinforced | " in md1 and "1.77 (0.45)" in md1
    md2 = table2_markdown(table2(records))
    assert "| Greedy | 0.75 (0.50) | 0.19 (0.39) | 0.50 (0.58) | 0.03 (0.17) |" in md2
    md_other = table2_markdown(table2(records, points=(0.3,)))
    assert "| 30 % ours | 30 % paper |" in md_other and "—" in md_other


def test_figures(records: pd.DataFrame) -> None:
    fig = figure_validation_dependence(records, "greedy", "A", bins=4)
    np.testing.assert_allclose(figure_line(fig, "Share of runs in S1"), [0.75, 0.5, 0.25, 0.0])
    np.testing.assert_allclose(fig.axes[0].get_lines()[0].get_xdata(), [25, 50, 75, 100])
    fig = figure_validation_dependence(records, "greedy", "A", x="play")
    assert figure_line(fig, "Share of runs in S1")[0] == pytest.approx(0.75)
    assert figure_line(fig, "Cumulative dependence")[-1] == pytest.approx(7.5 / 20)
    fig = figure_validation_error(records, "greedy", "A", bins=2)
    np.testing.assert_allclose(figure_line(fig, "Control"), [6.5, 6.5])
    np.testing.assert_allclose(figure_line(fig, "Reinforced (RSS only)"),
                               [4 - 0.45 - 0.3, 4 - 1.45 - 0.3])
    fig = figure_validation_error(records, "greedy", "A", show_rss=False, band="ci95")
    assert len(fig.axes[0].get_lines()) == 2 + 2  # two curves, two point markers
    with pytest.raises(GreenlocError, match="softmax"):
        figure_validation_error(records, "softmax", "A")
    with pytest.raises(GreenlocError, match="x must be"):
        figure_validation_error(records, "greedy", "A", x="time")  # type: ignore[arg-type]


@pytest.mark.parametrize("drop", [["fraction"], ["scenario", "err_reinforced_rss_m"]])
def test_missing_columns(records: pd.DataFrame, drop: list[str]) -> None:
    bad = records.drop(columns=drop)
    assert_each_refuses_naming([lambda: table1(bad), lambda: table2(bad),
                                lambda: figure_validation_dependence(bad, "greedy", "A")],
                               drop)


def test_bad_records(records: pd.DataFrame) -> None:
    with pytest.raises(GreenlocError, match="empty"):
        table1(records.iloc[:0])
    with pytest.raises(GreenlocError, match="fraction"):
        table1(records.assign(fraction=1.5))
    with pytest.raises(GreenlocError, match="points"):
        table1(records, points=(0.0, 1.0))
    with pytest.raises(GreenlocError, match="window"):
        table1(records, window=-0.1)
    with pytest.raises(GreenlocError, match="mode"):
        table2(records.assign(mode="on"))


def test_write_validation_report(records: pd.DataFrame, tmp_path: Path) -> None:
    out = tmp_path / "val"
    notes = "Public release: 10 labelled sequences instead of 19. Camera audit: ok."
    report = write_validation_report(records, out, config={"runs": RUNS}, notes=notes)
    text = report.read_text(encoding="utf-8")
    assert notes in text and '"runs": 4' in text
    assert "| Greedy | Control | 6.50 (1.29) | 4.79 (0.41) |" in text
    assert "0.19 (0.39)" in text  # the paper's Table 2
    assert "exceeds twice its standard error" in text
    assert "does not exceed twice its standard error" in text
    for name in ("table1.csv", "table2.csv", "table1.md", "table2.md", "paired_test.csv",
                 "oracle_use.csv"):
        assert (out / name).stat().st_size > 0, name
    assert "Scenario A" in (out / "table1.md").read_text(encoding="utf-8")
    figs = out / "figures"
    for scenario in ("A", "B"):
        for stem in (f"fig14_dependence_greedy_{scenario}", f"fig15_error_greedy_{scenario}",
                     f"fig16_dependence_epsilon-greedy_{scenario}",
                     f"fig17_error_epsilon-greedy_{scenario}"):
            for ext in (".png", ".pdf"):
                assert (figs / (stem + ext)).stat().st_size > 1000, stem + ext
    assert_links_resolve(text, out, 24)
    paired = pd.read_csv(out / "paired_test.csv")
    assert set(paired["scenario"]) == {"A", "B"}
    assert not [p for p in out.rglob("*") if p.name.endswith(TEMP_SUFFIX)]


def test_report_drawn_by_workers_is_the_report_drawn_here(records: pd.DataFrame,
                                                          tmp_path: Path) -> None:
    """Two workers draw the figures while this process writes the tables and the notes
    (a function, called meanwhile): the same files, byte for byte (PNG, tables, text)."""
    def notes() -> str:
        return "Notes written while the figures are drawn."

    here = write_validation_report(records, tmp_path / "here", notes=notes(),
                                   formats=("png",))
    there = write_validation_report(records, tmp_path / "there", notes=notes,
                                    formats=("png",), workers=2)
    assert notes() in there.read_text(encoding="utf-8")
    files = sorted(p.relative_to(here.parent) for p in here.parent.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(there.parent) for p in there.parent.rglob("*")
                           if p.is_file())
    assert any(p.suffix == ".png" for p in files)
    for name in files:
        assert (here.parent / name).read_bytes() == (there.parent / name).read_bytes(), name


def test_report_without_oracle_seconds(records: pd.DataFrame, tmp_path: Path) -> None:
    small = records[(records["scenario"] == "A") & (records["policy"] == "greedy")]
    report = write_validation_report(small.drop(columns="oracle_seconds"), tmp_path,
                                     formats=("png",))
    assert "No notes were passed." in report.read_text(encoding="utf-8")
    assert not (tmp_path / "oracle_use.csv").exists()
    assert not list((tmp_path / "figures").glob("*.pdf"))


def _with_accuracy(records: pd.DataFrame) -> pd.DataFrame:
    out = records.copy()
    out["n_labelled"] = 60
    for err, acc in (("err_control_m", "acc_control"), ("err_reinforced_m", "acc_reinforced"),
                     ("err_reinforced_rss_m", "acc_reinforced_rss")):
        out[acc] = 1.0 / (1.0 + out[err].abs())
    out["err_forest_m"] = 3.0
    out["acc_forest"] = 0.5
    return out


def test_table1_and_report_show_room_accuracy_beside_metres(records: pd.DataFrame,
                                                            tmp_path: Path) -> None:
    from greenloc.reports.validation_stats import stream_accuracy

    rec = _with_accuracy(records)
    t1 = table1(rec)
    forest = _t1(t1, "A", "greedy", "Peer: random forest")
    assert forest["p100_mean"] == pytest.approx(3.0) and forest["p100_acc_mean"] == 0.5
    control = _t1(t1, "A", "greedy", "Control")
    assert control["p100_acc_mean"] == pytest.approx(np.mean([1 / (6 + r) for r in range(4)]))
    md = table1_markdown(t1)
    assert "room accuracy" in md and "50.0 % (0.0)" in md and "Peer: random forest" in md
    # the whole stream, each play weighted by its labelled windows
    rec.loc[rec["play"] == 0, "n_labelled"] = 0
    whole = stream_accuracy(rec)
    row = whole[(whole["scenario"] == "A") & (whole["policy"] == "greedy")
                & (whole["model"] == "Control")].iloc[0]
    assert row["acc_mean"] == pytest.approx(np.mean([1 / (6 + r) for r in range(4)]))
    assert row["runs"] == RUNS
    report = write_validation_report(rec, tmp_path, formats=("png",))
    text = report.read_text()
    assert "Room accuracy and error over the whole stream" in text
    assert (tmp_path / "accuracy.csv").exists()


def test_old_records_without_accuracy_keep_the_old_table1(records: pd.DataFrame) -> None:
    t1 = table1(records)
    assert not any("acc" in c for c in t1.columns)
    assert "room accuracy" not in table1_markdown(t1)


def test_report_drawn_by_workers_is_the_same(records: pd.DataFrame, tmp_path: Path) -> None:
    one = write_validation_report(records, tmp_path / "one", formats=("png",))
    two = write_validation_report(records, tmp_path / "two", formats=("png",), workers=2)
    assert two.read_text() == one.read_text()
    ours = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*.*"))
    assert ours == sorted(p.relative_to(tmp_path / "two") for p in (tmp_path / "two").rglob("*.*"))
    assert any(p.suffix == ".png" for p in ours)
    for path in ours:
        assert (tmp_path / "one" / path).read_bytes() == (tmp_path / "two" / path).read_bytes()
