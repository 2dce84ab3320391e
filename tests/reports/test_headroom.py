"""The in-sample Underlying reference: Table 1 row, figure line, share of the headroom closed.

Validation records: scenario A, greedy, runs 0 and 1, eight plays (fraction
(k + 1) / 8, so quarter q holds plays 2q - 2 and 2q - 1), Control = 5.

- run 0: Underlying 1, 3, 6, 4, 3, 3, NaN, NaN and Reinforced (RSS only) 3, 5, 2,
  4.5, NaN, 6, 4, 4. Counted plays (Control - Underlying > 0, all three errors
  present): 0, 1 (quarter 1: closed 2 + 0 over headroom 4 + 2 = 1/3), 3 (quarter
  2: 0.5 / 1), 5 (quarter 3: -1 / 2); play 2 has a negative headroom, play 4 no
  Reinforced error, quarter 4 no Underlying error. Whole stream: 1.5 / 9 = 1/6.
- run 1: Underlying 3, Reinforced 4 on every play: a share of 1/2 everywhere.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.reports import (
    figure_validation_error,
    headroom_share,
    table1,
    table1_markdown,
    write_validation_report,
)
from tests.reports.synthetic import val_frame, val_play

NAN = math.nan
UNDERLYING = {0: [1, 3, 6, 4, 3, 3, NAN, NAN], 1: [3] * 8}
RSS = {0: [3, 5, 2, 4.5, NAN, 6, 4, 4], 1: [4] * 8}


def make_records() -> pd.DataFrame:
    rows = [val_play(run=run, play=play, fraction=(play + 1) / 8, err_control_m=5.0,
                     err_underlying_m=float(UNDERLYING[run][play]),
                     err_reinforced_rss_m=float(RSS[run][play]),
                     err_reinforced_m=float(RSS[run][play]))
            for run in (0, 1) for play in range(8)]
    return val_frame(rows)


@pytest.fixture(scope="module")
def records() -> pd.DataFrame:
    return make_records()


def test_headroom_share_by_hand(records: pd.DataFrame) -> None:
    share = headroom_share(records)
    assert list(zip(share["stream_from"], share["stream_to"], strict=True)) == [
        (0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0), (0.0, 1.0)]
    q1, q2, q3, q4, whole = (share.iloc[i] for i in range(5))
    assert q1["n_runs"] == 2
    assert q1["share_mean"] == pytest.approx((1 / 3 + 1 / 2) / 2)
    assert q1["share_std"] == pytest.approx((1 / 2 - 1 / 3) / math.sqrt(2))
    assert q1["share_se"] == pytest.approx(1 / 12)
    assert q1["headroom_m_mean"] == pytest.approx((3 + 2) / 2)
    assert q1["closed_m_mean"] == pytest.approx((1 + 1) / 2)
    assert q1["n_plays_mean"] == pytest.approx(2.0)
    assert q2["share_mean"] == pytest.approx(0.5)
    assert q2["share_se"] == pytest.approx(0.0)
    assert q2["n_plays_mean"] == pytest.approx((1 + 2) / 2)
    assert q3["share_mean"] == pytest.approx((-0.5 + 0.5) / 2)
    assert (q4["n_runs"], q4["share_mean"]) == (1, 0.5)
    assert math.isnan(q4["share_se"])
    assert whole["share_mean"] == pytest.approx((1 / 6 + 1 / 2) / 2)
    assert whole["share_se"] == pytest.approx((1 / 2 - 1 / 6) / 2)
    halves = headroom_share(records, parts=2)
    assert halves["share_mean"].iloc[0] == pytest.approx((2.5 / 7 + 0.5) / 2)  # plays 0, 1, 3


def test_table1_underlying_row(records: pd.DataFrame) -> None:
    t1 = table1(records, window=0.0)
    assert list(t1["model"]) == ["Control", "Reinforced", "Reinforced (RSS only)",
                                 "Underlying (in-sample)"]
    under = t1.iloc[3]
    assert under["p25_mean"] == pytest.approx(3.0)  # play 1: 3 and 3
    assert (under["p100_mean"], under["p100_n"]) == (3.0, 1)  # play 7: NaN and 3
    md = table1_markdown(t1)
    assert "| Greedy | Underlying (in-sample) | 3.00 (0.00) | — |" in md
    assert "upper reference" in md
    blank = table1(records.assign(err_underlying_m=NAN))
    assert "Underlying (in-sample)" not in set(blank["model"])
    assert len(table1(records.drop(columns="err_underlying_m"))) == 3


def test_figure_underlying_line(records: pd.DataFrame) -> None:
    fig = figure_validation_error(records, "greedy", "A", bins=4)
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    np.testing.assert_allclose(lines["Underlying (in-sample)"].get_ydata(),
                               [(2 + 3) / 2, (5 + 3) / 2, (3 + 3) / 2, 3.0])
    assert lines["Underlying (in-sample)"].get_linestyle() == ":"
    fig = figure_validation_error(records.assign(err_underlying_m=NAN), "greedy", "A")
    assert "Underlying (in-sample)" not in [ln.get_label() for ln in fig.axes[0].get_lines()]


def test_report_headroom(records: pd.DataFrame, tmp_path: Path) -> None:
    text = write_validation_report(records, tmp_path, formats=("png",)) \
        .read_text(encoding="utf-8")
    assert "| Selection | headroom, whole stream (m) | 0-25 % | 25-50 % | 50-75 % | " \
           "75-100 % | whole stream | runs |" in text
    # headroom over the whole stream: run 0 9 / 4 plays, run 1 2, so 2.125
    assert "| Greedy | 2.12 | 0.42 (0.08) | 0.50 (0.00) | 0.00 (0.50) | 0.50 (n/a) | " \
           "0.33 (0.17) | 2 |" in text
    assert "Underlying (in-sample)" in text
    saved = pd.read_csv(tmp_path / "headroom.csv")
    assert list(saved.columns[:4]) == ["scenario", "policy", "stream_from", "stream_to"]


@pytest.mark.parametrize("how", ["absent", "nan"])
def test_report_skips_headroom(records: pd.DataFrame, tmp_path: Path, how: str) -> None:
    spoilt = (records.drop(columns="err_underlying_m") if how == "absent"
              else records.assign(err_underlying_m=NAN))
    text = write_validation_report(spoilt, tmp_path, formats=()).read_text(encoding="utf-8")
    assert "The headroom is not reported: " in text
    assert not (tmp_path / "headroom.csv").exists()
    assert "Underlying (in-sample)" not in (tmp_path / "table1.md").read_text(encoding="utf-8")
    with pytest.raises(GreenlocError, match="in-sample Underlying"):
        headroom_share(spoilt)
