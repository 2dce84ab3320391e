"""The statistics of the simulation study (paper section 4), as DataFrames.

A *layout run* is one layout of one configuration under one policy: the rows
sharing ``(n_aps, n_cells, coverage, policy, layout)``, one per play.

- errors of a layout run "at the end" are the mean over its last ``last_plays``
  plays (default 10, the largest play indices it has);
- the dependence of a layout run is its share of plays in S1;
- means and standard deviations are taken over layout runs (std with ddof = 1,
  as MATLAB's ``std``; NaN when there is a single layout run).

Each public function checks its records once (:func:`~greenloc.reports.checks.prepare_simulation`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from greenloc.errors import GreenlocError
from greenloc.reports import paper
from greenloc.reports.checks import (
    TOL,
    Where,
    check_energy,
    check_positive_int,
    energy_problem,
    prepare_simulation,
    select_simulation,
)
from greenloc.reports.columns import (
    RUN_ENERGY_NAMES,
    SIM_CONFIG_KEYS,
    SIM_ERRORS,
    SIM_RUN_KEYS,
)
from greenloc.reports.energy_stats import run_energy
from greenloc.reports.stats import (
    judge,
    mean_std,
    order_policies,
    sort_by_policy,
    tradeoff,
)

IMPROVEMENT = "improvement_m"
"""Control - Reinforced (RSS only) at the end of a layout run."""


DEPENDENCE = "dependence"
"""A run's share of plays in S1."""


def layout_runs(records: pd.DataFrame, last_plays: int = 10) -> pd.DataFrame:
    """One row per layout run: the errors averaged over its last ``last_plays`` plays,
    ``improvement_m`` (Control - Reinforced RSS only over the same plays), the
    dependence (share of all its plays in S1), ``n_plays`` and, when every play has
    energy, the energy quantities over all its plays."""
    frame = prepare_simulation(records)
    return _layout_runs(frame, check_positive_int(last_plays, "last_plays"))


def _layout_runs(frame: pd.DataFrame, last_plays: int) -> pd.DataFrame:
    """:func:`layout_runs` of checked records (:func:`prepare_simulation`)."""
    ordered = frame.sort_values([*SIM_RUN_KEYS, "play"])
    groups = ordered.groupby(list(SIM_RUN_KEYS), sort=True)
    tail = groups.tail(last_plays).groupby(list(SIM_RUN_KEYS), sort=True)
    units = tail[list(SIM_ERRORS)].mean()
    units[IMPROVEMENT] = units["err_control_m"] - units["err_reinforced_rss_m"]
    units[DEPENDENCE] = groups["in_s1"].mean().astype(float)
    units["n_plays"] = groups["play"].count()
    units = units.reset_index()
    if energy_problem(frame) is None:
        check_energy(frame, "simulation records")
        units = units.merge(run_energy(frame, SIM_RUN_KEYS), on=list(SIM_RUN_KEYS))
    return units


def summarise_simulation(records: pd.DataFrame, last_plays: int = 10,
                         by: Sequence[str] = SIM_CONFIG_KEYS) -> pd.DataFrame:
    """Per configuration, the mean and std over layouts of each distance error at the
    end of the run, of the dependence and (when the records have it) of the energy.

    Each layout run contributes the mean of each error over its last ``last_plays``
    plays, its share of plays in S1 (all plays) and its energy quantities (all
    plays). Columns: the ``by`` keys, ``n_layouts``, then ``<q>_mean`` and
    ``<q>_std`` for q in ``err_underlying_m``, ``err_control_m``,
    ``err_reinforced_rss_m``, ``err_reinforced_m``, ``improvement_m``,
    ``dependence`` and the energy quantities of
    :data:`~greenloc.reports.columns.RUN_ENERGY`. ``by`` may be any subset of the
    configuration keys (the others are pooled, every layout run counting once).
    """
    frame = prepare_simulation(records)
    by = list(by)
    unknown = [k for k in by if k not in SIM_CONFIG_KEYS]
    if unknown:
        raise GreenlocError(
            f"summarise_simulation groups by configuration keys {', '.join(SIM_CONFIG_KEYS)}, "
            f"not {', '.join(unknown)}"
        )
    units = _layout_runs(frame, check_positive_int(last_plays, "last_plays"))
    quantities = [*SIM_ERRORS, IMPROVEMENT, DEPENDENCE,
                  *(q for q in RUN_ENERGY_NAMES if q in units.columns)]
    out = mean_std(units, by, quantities, "n_layouts")
    if "policy" in by:
        out = sort_by_policy(out, then=[k for k in by if k != "policy"])
    return out.reset_index(drop=True)


def play_matrix(frame: pd.DataFrame, col: str) -> pd.DataFrame:
    """Layout runs x plays matrix of ``col`` (NaN where a run lacks a play)."""
    return frame.pivot_table(index=list(SIM_RUN_KEYS), columns="play", values=col,
                             aggfunc="mean", observed=True)


def cumulative_share(matrix: pd.DataFrame) -> pd.DataFrame:
    """Each run's mean of a 0/1 matrix over plays 1..t, for every t."""
    filled = matrix.fillna(0.0).cumsum(axis=1)
    counts = matrix.notna().cumsum(axis=1).replace(0, np.nan)
    return filled / counts


def window_dependence(frame: pd.DataFrame, first: int, last: int) -> tuple[float, int]:
    """Mean over layout runs of each run's share of S1 in plays first..last (1-based),
    and the number of layout runs with a play in the window."""
    sub = frame[(frame["play"] >= first - 1) & (frame["play"] <= last - 1)]
    if sub.empty:
        return math.nan, 0
    per_run = sub.groupby(list(SIM_RUN_KEYS))["in_s1"].mean()
    return float(per_run.mean()), int(per_run.size)


def simulation_claims(records: pd.DataFrame, *, last_plays: int = 10,
                      early: tuple[int, int] = (1, 25),
                      late: tuple[int, int] = (51, 100)) -> pd.DataFrame:
    """Per policy, our simulation numbers beside the paper's claims, judged.

    - ``dependence_plays_a_b``: each layout run's share of plays a..b (1-based,
      inclusive) in S1, averaged over every layout run of the policy (all
      configurations and coverages pooled);
    - ``improvement_max_coverage_m``: Control - Reinforced (RSS only), each over the
      last ``last_plays`` plays of a run, averaged over the runs at the highest
      coverage; ``improvement_mean_over_coverages_m``: the same averaged per coverage,
      then over coverages (each coverage weighing the same);
    - the paper's claims (:mod:`greenloc.reports.paper`), ``dependence_agrees`` (judged
      on the late window, see :func:`judge`) and ``improvement_agrees`` (judged at the
      highest coverage); None where the paper makes no claim or nothing was measured.
    """
    frame = prepare_simulation(records)
    for name, (a, b) in (("early", early), ("late", late)):
        if not (isinstance(a, int) and isinstance(b, int) and 1 <= a <= b):
            raise GreenlocError(f"{name} must be a 1-based play window (first, last)")
    units = _layout_runs(frame, check_positive_int(last_plays, "last_plays"))
    rows = []
    for policy in order_policies(list(frame["policy"].unique())):
        sub = frame[frame["policy"] == policy]
        u = units[units["policy"] == policy]
        dep_early, _ = window_dependence(sub, *early)
        dep_late, _ = window_dependence(sub, *late)
        max_cov = float(u["coverage"].max())
        at_max = u[np.isclose(u["coverage"].astype(float), max_cov, atol=TOL)]
        imp_max = float(at_max[IMPROVEMENT].mean())
        imp_mean = float(u.groupby("coverage")[IMPROVEMENT].mean().mean())
        dep_claim = paper.SIM_DEPENDENCE_CLAIMS.get(policy)
        imp_claim = paper.SIM_IMPROVEMENT_CLAIMS.get(policy)
        dep_ok: bool | None = None
        imp_ok: bool | None = None
        if dep_claim is not None and imp_claim is not None:
            dep_ok = judge(dep_late, dep_claim).agrees
            imp_ok = judge(imp_max, imp_claim).agrees
        rows.append({
            "policy": policy,
            "n_layouts": len(u),
            f"dependence_plays_{early[0]}_{early[1]}": dep_early,
            f"dependence_plays_{late[0]}_{late[1]}": dep_late,
            "paper_dependence": dep_claim.text if dep_claim else "",
            "paper_dependence_value": dep_claim.value if dep_claim else math.nan,
            "max_coverage": max_cov,
            "improvement_max_coverage_m": imp_max,
            "improvement_mean_over_coverages_m": imp_mean,
            "paper_improvement": imp_claim.text if imp_claim else "",
            "paper_improvement_m": imp_claim.value if imp_claim else math.nan,
            "dependence_agrees": dep_ok,
            "improvement_agrees": imp_ok,
        })
    return pd.DataFrame(rows)


def end_of_run_gap(records: pd.DataFrame, last_plays: int) -> tuple[float, float]:
    """Mean Control and Underlying error over the last ``last_plays`` plays of the
    records (the bound on any improvement)."""
    end = records[records["play"] >= records["play"].max() - last_plays + 1]
    return float(end["err_control_m"].mean()), float(end["err_underlying_m"].mean())


def simulation_tradeoff(records: pd.DataFrame, where: Where = None, *, last_plays: int = 10,
                        error: str = "err_reinforced_m") -> pd.DataFrame:
    """Per policy, the end-of-run error ``error`` against the energy (see :func:`tradeoff`),
    over the layout runs left by ``where`` (each counting once)."""
    if error not in SIM_ERRORS:
        raise GreenlocError(f"error must be one of {', '.join(SIM_ERRORS)}, not {error!r}")
    frame = select_simulation(records, None, where)
    check_energy(frame, "simulation records")
    return tradeoff(_layout_runs(frame, check_positive_int(last_plays, "last_plays")), error)
