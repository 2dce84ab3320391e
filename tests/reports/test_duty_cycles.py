"""The learned controller against the duty cycle at its energy: table, figure, report.

Records: scenario A, runs 0 and 1, eight plays of 60 s. Greedy is in S1 in plays
0-1 (run 0) and 0-3 (run 1); its duty cycle in as many plays, spread; always-on
and always-off beside them. 120 J a play with the oracles on, 30 J off. The system
output errs 1.0 m in greedy's runs and 1.2 m (run 0), 1.4 m (run 1) in the timer's;
room accuracy 0.9 and 0.8 (every play 60 labelled windows).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from greenloc.reports import figure_validation_tradeoff, write_validation_report
from greenloc.reports.paper import policy_name
from greenloc.reports.validation_stats import duty_cycle_comparison, validation_tradeoff
from tests.reports.synthetic import val_frame, val_play

TIMER = "duty-cycle@greedy"


def make_records() -> pd.DataFrame:
    rows = []
    on = {"greedy": ({0, 1}, {0, 1, 2, 3}), TIMER: ({0, 4}, {0, 2, 4, 6}),
          "always-on": (set(range(8)),) * 2, "always-off": ({0}, {0})}
    err = {"greedy": (1.0, 1.0), TIMER: (1.2, 1.4), "always-on": (0.5, 0.5),
           "always-off": (2.0, 2.0)}
    acc = {"greedy": 0.9, TIMER: 0.8, "always-on": 0.95, "always-off": 0.7}
    for policy, plays in on.items():
        for run in (0, 1):
            for play in range(8):
                s1 = play in plays[run]
                rows.append(val_play(
                    "S1" if s1 else "S2", policy=policy, run=run, play=play,
                    fraction=(play + 1) / 8, err_control_m=2.0, err_reinforced_rss_m=1.5,
                    err_reinforced_m=err[policy][run], acc_reinforced=acc[policy],
                    acc_control=0.7, play_seconds=60.0, energy_j=120.0 if s1 else 30.0,
                    energy_always_on_j=120.0, energy_rss_only_j=30.0))
    return val_frame(rows)


@pytest.fixture(scope="module")
def records() -> pd.DataFrame:
    return make_records()


def test_comparison_pairs_each_run_with_its_timer(records: pd.DataFrame) -> None:
    table = duty_cycle_comparison(records)
    assert list(table["policy"]) == ["greedy"]
    r = table.iloc[0]
    assert r["n_runs"] == 2
    assert r["dependence"] == pytest.approx((2 / 8 + 4 / 8) / 2)
    assert r["dependence_timer"] == pytest.approx(r["dependence"])
    assert r["power_w"] == pytest.approx(r["power_w_timer"])
    assert r["err_gain_m"] == pytest.approx(0.3)           # (0.2 + 0.4) / 2
    assert r["err_gain_m_se"] == pytest.approx(np.std([0.2, 0.4], ddof=1) / np.sqrt(2))
    assert r["acc_gain"] == pytest.approx(0.1) and r["acc_gain_se"] == pytest.approx(0.0)
    assert r["verdict"] == "policy"  # 0.3 > 2 x 0.1
    worse = records.assign(err_reinforced_m=np.where(
        records["policy"] == TIMER, 0.2, records["err_reinforced_m"]))
    assert duty_cycle_comparison(worse).iloc[0]["verdict"] == "timer"
    alone = records[records["policy"] != TIMER]
    assert duty_cycle_comparison(alone).empty


def test_tradeoff_figure_shows_timer_fixed_ends_and_accuracy(records: pd.DataFrame) -> None:
    table = validation_tradeoff(records, "A")
    timer = table[table["policy"] == TIMER].iloc[0]
    assert timer["accuracy_mean"] == pytest.approx(0.8)
    assert timer["control_accuracy_mean"] == pytest.approx(0.7)
    fig = figure_validation_tradeoff(records, "A")
    assert len(fig.axes) == 2
    for ax, y in zip(fig.axes, (1.3, 80.0), strict=True):
        markers = {c.get_label(): c for c in ax.containers}
        assert {"Greedy", "Duty cycle at Greedy's energy", "Oracles always on",
                "Oracles always off"} <= set(markers)
        line = markers["Duty cycle at Greedy's energy"].lines[0]
        assert line.get_marker() == "D"
        assert line.get_xydata()[0][1] == pytest.approx(y)
    assert policy_name(TIMER) == "Duty cycle at Greedy's energy"


def test_report_answers_whether_the_controller_beats_the_timer(records: pd.DataFrame,
                                                              tmp_path: Path) -> None:
    report = write_validation_report(records, tmp_path, formats=("png",))
    text = report.read_text(encoding="utf-8")
    assert "## The learned controller against a timer at the same energy" in text
    assert "| Greedy | 2 | 0.38 |" in text and "the controller is more accurate" in text
    assert pd.read_csv(tmp_path / "duty_cycles.csv")["verdict"].tolist() == ["policy"]
    figures = {p.name for p in (tmp_path / "figures").iterdir()}
    assert "energy_tradeoff_A.png" in figures
    assert not any("duty-cycle" in name for name in figures)  # no stream figures for timers
    assert "Duty cycle at Greedy's energy" in (tmp_path / "table1.md").read_text()


def test_timers_follow_their_policies_in_the_tables() -> None:
    from greenloc.reports.stats import order_policies

    assert order_policies(["duty-cycle@softmax", "always-on", "softmax", "greedy",
                           "duty-cycle@greedy", "always-off", "duty-cycle@mine"]) == [
        "greedy", "softmax", "always-off", "always-on", "duty-cycle@greedy",
        "duty-cycle@softmax", "duty-cycle@mine"]
