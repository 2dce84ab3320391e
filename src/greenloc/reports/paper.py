"""The paper's published numbers and claims, as data.

Kozlowski, McConville, Santos-Rodriguez, Piechocki, "Energy Efficiency in
Reinforcement Learning for Wireless Sensor Networks", ECML-PKDD Green Data
Mining workshop, 2018. Everything here is transcribed from its LaTeX source
(Tables 1-2, the text of sections 4-5); nothing is computed.

The simulation claims are qualitative in the paper ("near 0", "the mean of
0.1", "converges to 0.2", "between 0.5 m for Greedy to 1.5 m for Softmax"). To
turn them into a verdict, each claim carries an *accepted interval*, a choice
of greenloc (not of the paper) documented in ``docs/reports.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from greenloc.records import matched_policy

POLICIES: Final = ("greedy", "epsilon-greedy", "softmax")
"""The three action-selection policies, in the paper's order."""

POLICY_NAMES: Final = MappingProxyType(
    {"greedy": "Greedy", "epsilon-greedy": "ε-Greedy", "softmax": "Softmax"}
)
"""How the paper names each policy."""

POINTS: Final = (0.25, 0.5, 1.0)
"""The points of the test stream of Tables 1 and 2 ("25 %, 50 %, 100 % of Exp.")."""


@dataclass(frozen=True)
class MeanStd:
    """A published "mean (+- std)" cell."""

    mean: float
    std: float

    def __str__(self) -> str:
        return f"{self.mean:.2f} ({self.std:.2f})"


def _row(*cells: tuple[float, float]) -> tuple[MeanStd, ...]:
    return tuple(MeanStd(m, s) for m, s in cells)


TABLE1: Final = MappingProxyType(
    {
        "greedy": MappingProxyType(
            {
                "Control": _row((4.79, 0.41), (4.87, 0.43), (4.89, 0.43)),
                "Reinforced": _row((2.34, 0.90), (2.67, 1.05), (2.54, 1.00)),
            }
        ),
        "epsilon-greedy": MappingProxyType(
            {
                "Control": _row((4.82, 0.45), (4.89, 0.42), (4.85, 0.41)),
                "Reinforced": _row((1.77, 0.45), (2.09, 0.84), (2.11, 0.77)),
            }
        ),
        "softmax": MappingProxyType(
            {
                "Control": _row((4.83, 0.40), (4.80, 0.39), (4.84, 0.46)),
                "Reinforced": _row((2.24, 0.98), (2.03, 0.85), (1.80, 0.55)),
            }
        ),
    }
)
"""Paper Table 1, "SPHERE Challenge performance results": distance error in metres,
mean (+- std) over the n = 100 runs, at :data:`POINTS`, per policy and model."""

TABLE2: Final = MappingProxyType(
    {
        "greedy": _row((0.19, 0.39), (0.03, 0.17), (0.0, 0.0)),
        "epsilon-greedy": _row((0.88, 0.33), (0.13, 0.34), (0.16, 0.37)),
        "softmax": _row((0.53, 0.5), (0.36, 0.48), (0.35, 0.48)),
    }
)
"""Paper Table 2, "SPHERE Challenge dependence results": share of runs in S1,
mean (+- std) at :data:`POINTS` ("25 %, 50 %, 100 % Iterated"). The stds equal
those of a Bernoulli indicator, sqrt(p (1 - p)), so each run contributes its
state at that point."""

PAPER_RUNS: Final = 100
"""Runs of the SPHERE protocol in the paper (n = 100)."""

PAPER_SEQUENCES: Final = 19
"""Labelled SPHERE sequences the paper used (3 for training, 16 for testing)."""


@dataclass(frozen=True)
class Claim:
    """A qualitative claim of the paper with the interval greenloc accepts for it."""

    value: float
    text: str
    low: float
    high: float

    def accepts(self, measured: float) -> bool:
        return self.low <= measured <= self.high


SIM_DEPENDENCE_CLAIMS: Final = MappingProxyType(
    {
        "greedy": Claim(0.0, "converges to near 0", 0.0, 0.05),
        "epsilon-greedy": Claim(0.1, "quickly reaches the mean of 0.1", 0.05, 0.15),
        "softmax": Claim(0.2, "converges to 0.2", 0.15, 0.25),
    }
)
"""Section 4: the dependence on oracles late in a run, per policy. Judged on the
measured dependence over plays 51-100."""

SIM_IMPROVEMENT_CLAIMS: Final = MappingProxyType(
    {
        "greedy": Claim(0.5, "0.5 m for Greedy", 0.25, 0.75),
        "epsilon-greedy": Claim(1.0, "between 0.5 m and 1.5 m", 0.5, 1.5),
        "softmax": Claim(1.5, "1.5 m for Softmax", 1.25, 1.75),
    }
)
"""Section 4: "Depending upon which action selection method is chosen, the
improvement varies between 0.5m for Greedy to 1.5m for Softmax." The paper gives
no number for epsilon-greedy; its claim is the interval between the two."""

SIM_CLAIM_TEXT: Final = (
    "The improvement in performance is a function of how much state space is covered "
    "by 'oracles'. Depending upon which action selection method is chosen, the "
    "improvement varies between 0.5m for Greedy to 1.5m for Softmax."
)


@dataclass(frozen=True)
class PaperFigure:
    """One figure of the paper: its number (as the project names files), LaTeX label,
    caption, what it plots and for which policy."""

    number: int
    label: str
    caption: str
    kind: str
    policy: str


def _figures() -> tuple[PaperFigure, ...]:
    figs = [
        PaperFigure(2, "fig:sim_g_ora", "Distance error per oracle coverage under Greedy regime.",
                    "error_vs_coverage", "greedy"),
        PaperFigure(3, "fig:sim_eg_ora",
                    "Distance error per oracle coverage under ε-Greedy regime.",
                    "error_vs_coverage", "epsilon-greedy"),
        PaperFigure(4, "fig:sim_sm_ora", "Distance error per oracle coverage under Softmax regime.",
                    "error_vs_coverage", "softmax"),
    ]
    tags = {"greedy": "g", "epsilon-greedy": "eg", "softmax": "sm"}
    for start, prefix, kinds in (
        (5, "sim", ("dependence", "error_vs_play")),
        (14, "sc", ("validation_dependence", "validation_error")),
    ):
        number = start
        for policy in POLICIES:
            for kind in kinds:
                what = "dep" if "dependence" in kind else "per"
                caption = (
                    f"Oracle Sensors Dependence, {POLICY_NAMES[policy]} regime"
                    if what == "dep"
                    else f"Distance error results, {POLICY_NAMES[policy]} regime"
                )
                figs.append(
                    PaperFigure(number, f"fig:{prefix}_{tags[policy]}_{what}", caption, kind,
                                policy)
                )
                number += 1
    return tuple(figs)


FIGURES: Final = _figures()
"""The paper's result figures. Simulation Figs 2-10 are numbered as in the paper.
greenloc numbers the SPHERE figures 14-19; in the LaTeX source they are the 11th-16th
figure captions (labels ``fig:sc_g_dep`` .. ``fig:sc_sm_per``), and the labels identify
them unambiguously."""


def figure_number(kind: str, policy: str) -> int | None:
    """The paper's figure number for a kind of figure and a policy, or None."""
    for fig in FIGURES:
        if fig.kind == kind and fig.policy == policy:
            return fig.number
    return None


def policy_name(policy: str) -> str:
    """Display name of a policy: the paper's spelling when it has one; the duty cycle
    matched to a policy (``duty-cycle@<policy>``) is "Duty cycle at <policy>'s energy"."""
    matched = matched_policy(policy)
    if matched is not None:
        return f"Duty cycle at {policy_name(matched)}'s energy"
    return POLICY_NAMES.get(policy, policy)
