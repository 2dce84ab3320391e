"""The paper's numbers, as transcribed in greenloc.reports.paper."""

from __future__ import annotations

import math

import pytest

from greenloc.reports import paper


def test_table1_transcription() -> None:
    assert paper.TABLE1["greedy"]["Control"][0] == paper.MeanStd(4.79, 0.41)
    assert paper.TABLE1["epsilon-greedy"]["Reinforced"][2] == paper.MeanStd(2.11, 0.77)
    assert str(paper.TABLE1["softmax"]["Reinforced"][2]) == "1.80 (0.55)"
    for models in paper.TABLE1.values():
        assert set(models) == {"Control", "Reinforced"}
        for cells in models.values():
            assert len(cells) == len(paper.POINTS)


@pytest.mark.parametrize("policy", paper.POLICIES)
def test_table2_stds_are_bernoulli(policy: str) -> None:
    # the paper's dependence stds are those of a 0/1 indicator over 100 runs
    for cell in paper.TABLE2[policy]:
        p = cell.mean
        bernoulli = math.sqrt(p * (1 - p) * paper.PAPER_RUNS / (paper.PAPER_RUNS - 1))
        assert cell.std == pytest.approx(bernoulli, abs=0.011)


def test_claims_and_figures() -> None:
    assert paper.SIM_DEPENDENCE_CLAIMS["epsilon-greedy"].accepts(0.1)
    assert not paper.SIM_DEPENDENCE_CLAIMS["greedy"].accepts(0.2)
    assert paper.SIM_IMPROVEMENT_CLAIMS["softmax"].value == 1.5
    numbers = [f.number for f in paper.FIGURES]
    assert numbers == [*range(2, 11), *range(14, 20)]
    assert paper.figure_number("error_vs_coverage", "epsilon-greedy") == 3
    assert paper.figure_number("dependence", "softmax") == 9
    assert paper.figure_number("validation_error", "softmax") == 19
    assert paper.figure_number("dependence", "random") is None
    assert paper.policy_name("epsilon-greedy") == "ε-Greedy"
