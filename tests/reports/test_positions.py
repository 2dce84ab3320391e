"""Room accuracy by the recording's place in the stream and by room kind: the table,
its Markdown and the report section.

Records: scenario S streams two recordings per run (runs 0-2), greedy and
always-off. Position 0: a play of 10 labelled windows (Control 1.0, Reinforced RSS
only 0.8, system 0.9) and one of 30 (0.5, 0.6, 0.7; the system's is NaN in run 0),
every window in a camera room. Position 1: a play of 20 windows, Control 0.8,
Reinforced (RSS only) 0.8 - d with d = 0.10, 0.12, 0.14 in runs 0-2 for greedy and
d = 0 for always-off; its camera rooms hold 15 windows in run 0 (5 more in an
uncovered room) and 20 in runs 1-2; then a play without a labelled window and one
whose Control has no accuracy (both left out). No window in a weak-sensor room.
Scenario A streams one recording per run (runs 0-1): one play of 10 windows.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.reports import accuracy_by_position, write_validation_report
from greenloc.reports.positions import position_problem
from greenloc.reports.text import ordinal, position_accuracy_markdown
from tests.reports.synthetic import val_frame, val_play

NAN = math.nan
D = (0.10, 0.12, 0.14)


def _play(scenario: str, policy: str, run: int, play: int, n_plays: int, position: int,
          n: int, acc: tuple[float, float, float], **kinds: Any) -> dict[str, Any]:
    control, rss, system = acc
    return val_play("S2", scenario=scenario, policy=policy, run=run, play=play,
                    fraction=(play + 1) / n_plays, position=position, err_control_m=2.0,
                    err_reinforced_m=1.5, err_reinforced_rss_m=1.5, n_labelled=n,
                    acc_control=control, acc_reinforced_rss=rss, acc_reinforced=system,
                    **kinds)


def _camera(n: int, acc: tuple[float, float, float]) -> dict[str, Any]:
    return {"n_labelled_camera": n, "acc_control_camera": acc[0],
            "acc_reinforced_rss_camera": acc[1], "acc_reinforced_camera": acc[2]}


def make_records() -> pd.DataFrame:
    rows = []
    for policy in ("greedy", "always-off"):
        for run in range(3):
            first = (1.0, 0.8, 0.9)
            second = (0.5, 0.6, NAN if run == 0 else 0.7)
            d = D[run] if policy == "greedy" else 0.0
            later = (0.8, 0.8 - d, 0.8)
            extra = ({"n_labelled_uncovered": 5, "acc_control_uncovered": 0.2,
                      "acc_reinforced_rss_uncovered": 0.4,
                      "acc_reinforced_uncovered": 0.4} if run == 0 else {})
            rows += [
                _play("S", policy, run, 0, 5, 0, 10, first, **_camera(10, first)),
                _play("S", policy, run, 1, 5, 0, 30, second, **_camera(30, second)),
                _play("S", policy, run, 2, 5, 1, 20, later,
                      **_camera(15 if run == 0 else 20, later), **extra),
                _play("S", policy, run, 3, 5, 1, 0, (NAN, NAN, NAN)),
                _play("S", policy, run, 4, 5, 1, 40, (NAN, 0.0, 0.0)),
            ]
        for run in range(2):
            rows.append(_play("A", policy, run, 0, 1, 0, 10, (0.6, 0.7, 0.7)))
    return val_frame(rows)


@pytest.fixture(scope="module")
def records() -> pd.DataFrame:
    return make_records()


@pytest.fixture(scope="module")
def table(records: pd.DataFrame) -> pd.DataFrame:
    return accuracy_by_position(records)


def _cell(table: pd.DataFrame, scenario: str, policy: str, position: int,
          kind: str) -> pd.Series:
    hit = table[(table["scenario"] == scenario) & (table["policy"] == policy)
                & (table["position"] == position) & (table["room_kind"] == kind)]
    assert len(hit) == 1, (scenario, policy, position, kind)
    return hit.iloc[0]


def test_runs_weigh_their_plays_by_labelled_windows(table: pd.DataFrame) -> None:
    r = _cell(table, "S", "greedy", 0, "all")
    assert r["n_runs"] == 3 and r["n_labelled_mean"] == pytest.approx(40.0)
    assert r["acc_control_mean"] == pytest.approx((10 * 1.0 + 30 * 0.5) / 40)  # 0.625
    assert r["acc_reinforced_rss_mean"] == pytest.approx((10 * 0.8 + 30 * 0.6) / 40)
    # run 0's system output has no accuracy in its second play: its first alone counts
    assert r["acc_reinforced_mean"] == pytest.approx((0.9 + 0.75 + 0.75) / 3)
    assert r["diff_mean"] == pytest.approx(0.025) and r["diff_se"] == pytest.approx(0.0)
    camera = _cell(table, "S", "greedy", 0, "camera")
    assert camera["acc_control_mean"] == pytest.approx(0.625)
    # the play without windows and the one without Control's accuracy are left out
    later = _cell(table, "S", "greedy", 1, "all")
    assert later["n_labelled_mean"] == pytest.approx(20.0)
    assert later["acc_control_mean"] == pytest.approx(0.8)


def test_paired_difference_its_standard_error_and_the_flag(table: pd.DataFrame) -> None:
    r = _cell(table, "S", "greedy", 1, "all")
    assert r["diff_mean"] == pytest.approx(-np.mean(D))
    assert r["diff_std"] == pytest.approx(np.std(D, ddof=1))
    assert r["diff_se"] == pytest.approx(np.std(D, ddof=1) / np.sqrt(3))
    assert bool(r["below_2se"])  # -0.12 < -2 x 0.0115
    assert not bool(_cell(table, "S", "always-off", 1, "all")["below_2se"])  # d = 0
    assert not bool(_cell(table, "S", "greedy", 0, "all")["below_2se"])      # d > 0
    assert table["below_2se"].sum() == 2  # greedy at position 1: all and camera


def test_missing_windows_leave_runs_and_kinds_out(table: pd.DataFrame) -> None:
    assert "weak" not in set(table["room_kind"])  # no window in a weak-sensor room
    uncovered = _cell(table, "S", "greedy", 1, "uncovered")
    assert uncovered["n_runs"] == 1 and uncovered["scenario_n_runs"] == 1
    assert uncovered["diff_mean"] == pytest.approx(0.2)
    assert math.isnan(uncovered["diff_std"]) and math.isnan(uncovered["diff_se"])
    assert not bool(uncovered["below_2se"])  # one run: no standard error, no flag
    assert not ((table["position"] == 0) & (table["room_kind"] == "uncovered")).any()


def test_a_one_recording_scenario_has_position_0_only(table: pd.DataFrame) -> None:
    a = table[table["scenario"] == "A"]
    assert set(a["position"]) == {0}
    assert set(a["room_kind"]) == {"all"}  # its plays count no window by kind
    r = _cell(table, "A", "greedy", 0, "all")
    assert r["n_runs"] == 2 and r["diff_mean"] == pytest.approx(0.1)
    s = table[table["scenario"] == "S"]
    assert sorted(set(s["position"])) == [0, 1]


def test_control_over_every_run_of_the_scenario(table: pd.DataFrame) -> None:
    for _, r in table.iterrows():
        assert r["scenario_control_mean"] == pytest.approx(r["acc_control_mean"])
        assert r["scenario_n_runs"] == r["n_runs"]
    s = table[table["scenario"] == "S"]
    assert list(dict.fromkeys(s["policy"])) == ["greedy", "always-off"]
    order = s[s["policy"] == "greedy"][["position", "room_kind"]].to_records(index=False)
    assert [tuple(o) for o in order] == [(0, "all"), (0, "camera"), (1, "all"),
                                         (1, "camera"), (1, "uncovered")]


def test_records_without_position_are_refused(records: pd.DataFrame) -> None:
    old = records.drop(columns="position")
    assert "position" in str(position_problem(old))
    with pytest.raises(GreenlocError, match="position"):
        accuracy_by_position(old)
    with pytest.raises(GreenlocError, match="integers >= 0"):
        accuracy_by_position(records.assign(position=-1))
    no_acc = records.assign(acc_control=NAN)
    with pytest.raises(GreenlocError, match="acc_control"):
        accuracy_by_position(no_acc)


def test_markdown_marks_differences_below_twice_the_standard_error(
        table: pd.DataFrame) -> None:
    assert [ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 101)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "101st"]
    md = position_accuracy_markdown(table)
    assert md.count("#### Scenario") == 2
    assert "| Recording | True room | windows per run | runs | Control | Greedy | " \
           "always-off |" in md
    assert "| 2nd | all | 20 | 3 | 80.0 % | 68.0 % (-12.0 ± 1.2) ↓ | 80.0 % (+0.0 ± 0.0) |" \
           in md
    assert "| 2nd | uncovered | 5 | 1 | 20.0 % | 40.0 % (+20.0 ± n/a) | " \
           "40.0 % (+20.0 ± n/a) |" in md
    assert "| 1st | all | 40 | 3 | 62.5 % | 65.0 % (+2.5 ± 0.0) | 65.0 % (+2.5 ± 0.0) |" in md


def test_report_has_the_section_and_the_csv(records: pd.DataFrame, tmp_path: Path) -> None:
    report = write_validation_report(records, tmp_path, formats=("png",))
    text = report.read_text(encoding="utf-8")
    assert "## Room accuracy by position in the stream and room kind" in text
    assert "see \"Room accuracy by position in the stream and room kind\" below" in text
    assert "68.0 % (-12.0 ± 1.2) ↓" in text
    assert text.index("## Table 1") < text.index("## Room accuracy by position") \
        < text.index("## Table 2")
    written = pd.read_csv(tmp_path / "accuracy_by_position.csv")
    pd.testing.assert_frame_equal(written, accuracy_by_position(records), check_dtype=False)

    old = tmp_path / "old"
    text = write_validation_report(records.drop(columns="position"), old,
                                   formats=("png",)).read_text(encoding="utf-8")
    assert "Room accuracy by position is not reported: the records have no column(s) " \
           "position" in text
    assert "see \"Room accuracy by position" not in text
    assert not (old / "accuracy_by_position.csv").exists()
