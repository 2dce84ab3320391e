"""Markdown helpers and the paper-claim sentences of greenloc.reports.text."""

from __future__ import annotations

import math
from pathlib import Path

from greenloc.reports import paper, stats, text


def test_markdown_helpers() -> None:
    assert text.fmt_num(1.005, 1) == "1.0"
    assert text.fmt_num(float("nan")) == "n/a"
    assert text.fmt_num(-0.001) == "0.00"
    assert text.fmt_mean_std(2.3456, 0.1) == "2.35 (0.10)"
    md = text.markdown_table(["a", "b|c"], [[1, "x|y"]], ["l", "r"])
    assert md.splitlines() == ["| a | b\\|c |", "| :--- | ---: |", "| 1 | x\\|y |"]


def test_judgement_as_data_and_text() -> None:
    claim = paper.SIM_IMPROVEMENT_CLAIMS["greedy"]  # 0.5 m, accepted 0.25-0.75
    above = stats.judge(1.0, claim)
    assert (above.side, above.agrees) == ("above", False)
    assert above.off == 0.25 and above.from_claim == 0.5
    assert text.judgement_text(above, " m") == (
        "differs from the paper's \"0.5 m for Greedy\": 0.25 m above the accepted "
        "0.25-0.75 m (+0.50 m from 0.5 m)")
    inside = stats.judge(0.3, claim)
    assert inside.agrees and inside.off == 0.0
    assert text.judgement_text(inside, " m").startswith("agrees with")
    unknown = stats.judge(math.nan, claim)
    assert unknown.agrees is None
    assert text.judgement_text(unknown, "") == "cannot be judged (no data)"


def test_figure_entry() -> None:
    lines = text.figure_entry("A title", [Path("x/f.png"), Path("x/f.pdf")], 7)
    assert lines == ["![A title](figures/f.png)\n",
                     "*A title (paper Fig. 7).* [PNG](figures/f.png), [PDF](figures/f.pdf)\n"]
    assert text.figure_entry("T", [Path("f.pdf")]) == ["*T.* [PDF](figures/f.pdf)\n"]
