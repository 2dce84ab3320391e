"""The statistics both studies share, as DataFrames: no figure, no prose, no file.

The policies in the paper's order, bands over runs (+-1 std or the 95 % CI of the
mean), means and standard deviations over runs (std with ddof = 1, as MATLAB's
``std``; NaN when there is a single run), a measured value judged against a claim
of the paper, and the error-against-energy trade-off. The studies' own statistics
are in :mod:`~greenloc.reports.simulation_stats` and
:mod:`~greenloc.reports.validation_stats`, the energy per run in
:mod:`~greenloc.reports.energy_stats`, the input checks in
:mod:`~greenloc.reports.checks`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from pandas.api.typing import DataFrameGroupBy

from greenloc.records import DUTY_CYCLE_PREFIX
from greenloc.reports import paper
from greenloc.reports.columns import (
    RUN_ENERGY_NAMES,
)

Band = Literal["std", "ci95"]
"""Figure bands and error bars: +-1 std over runs, or the 95 % CI of the mean."""


BANDS: tuple[Band, ...] = ("std", "ci95")


XAxis = Literal["fraction", "play"]
"""The x axis of the validation figures: share of the stream, or play."""


REFERENCE_POLICIES = ("always-on", "always-off")
"""The fixed controllers (oracles always on, never on): references, not choices."""


def order_policies(policies: Sequence[str]) -> list[str]:
    """The paper's policies in the paper's order, then any other sorted by name, then
    the duty cycles matched to policies (``duty-cycle@<policy>``) in their policies'
    order."""
    timers = {p for p in policies if p.startswith(DUTY_CYCLE_PREFIX)}
    plain = [p for p in dict.fromkeys(policies) if p not in timers]
    first = [p for p in paper.POLICIES if p in plain]
    ordered = first + sorted(p for p in plain if p not in paper.POLICIES)
    by_policy = [f"{DUTY_CYCLE_PREFIX}{p}" for p in ordered]
    return ordered + [t for t in by_policy if t in timers] + sorted(
        t for t in timers if t not in by_policy)


def band_from(mean: np.ndarray, std: np.ndarray, n: np.ndarray,
              band: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, lower, upper, n; a missing std (a single run) gives a zero-width band."""
    std = np.where(np.isfinite(std), std, 0.0)
    half = std if band == "std" else 1.96 * std / np.sqrt(np.maximum(n, 1.0))
    return mean, mean - half, mean + half, n


def grouped_band(grouped: DataFrameGroupBy, col: str,
                 band: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, lower, upper and n of ``col`` per group."""
    g = grouped[col]
    return band_from(g.mean().to_numpy(dtype=float), g.std(ddof=1).to_numpy(dtype=float),
                     g.count().to_numpy(dtype=float), band)


def matrix_band(matrix: pd.DataFrame, band: str) -> tuple[np.ndarray, ...]:
    """Per column (play or bin) mean, lower, upper and n over the rows (runs) of a matrix."""
    return band_from(matrix.mean(axis=0).to_numpy(dtype=float),
                     matrix.std(axis=0, ddof=1).to_numpy(dtype=float),
                     matrix.count(axis=0).to_numpy(dtype=float), band)


def mean_std(frame: pd.DataFrame, by: Sequence[str], columns: Sequence[str],
             count: str) -> pd.DataFrame:
    """Per group of ``by``: the number of rows (column ``count``), then ``<c>_mean``
    and ``<c>_std`` (ddof = 1) of each of ``columns``."""
    grouped = frame.groupby(list(by), sort=True)
    parts: dict[str, pd.Series] = {count: grouped.size()}
    for col in columns:
        parts[f"{col}_mean"] = grouped[col].mean()
        parts[f"{col}_std"] = grouped[col].std(ddof=1)
    return pd.DataFrame(parts).reset_index()


def sort_by_policy(frame: pd.DataFrame, first: Sequence[str] = (),
                   then: Sequence[str] = ()) -> pd.DataFrame:
    """Rows sorted by ``first``, the policy order of :func:`order_policies`, ``then``."""
    order = {p: i for i, p in enumerate(order_policies(list(frame["policy"].unique())))}
    out = frame.assign(_o=frame["policy"].map(order))
    return out.sort_values([*first, "_o", *then], kind="stable").drop(columns="_o") \
        .reset_index(drop=True)


@dataclass(frozen=True)
class Judgement:
    """A measured value against a claim of the paper.

    ``side`` is ``"inside"`` the accepted interval, ``"above"`` or ``"below"`` it,
    or ``"unknown"`` when there is no measurement; ``off`` is the distance to the
    interval (0 inside) and ``from_claim`` the measured minus the claimed value.
    """

    measured: float
    claim: paper.Claim
    side: Literal["inside", "above", "below", "unknown"]
    off: float
    from_claim: float


    @property
    def agrees(self) -> bool | None:
        """True inside the interval, False outside, None without a measurement."""
        return None if self.side == "unknown" else self.side == "inside"


def judge(measured: float, claim: paper.Claim) -> Judgement:
    """Where ``measured`` falls against ``claim`` and its accepted interval."""
    if not math.isfinite(measured):
        return Judgement(measured, claim, "unknown", math.nan, math.nan)
    if claim.accepts(measured):
        side: Literal["inside", "above", "below"] = "inside"
        off = 0.0
    elif measured > claim.high:
        side, off = "above", measured - claim.high
    else:
        side, off = "below", claim.low - measured
    return Judgement(measured, claim, side, off, measured - claim.value)


def tradeoff(runs: pd.DataFrame, error: str, accuracy: str | None = None) -> pd.DataFrame:
    """Per policy, the end-of-run error against the energy of the runs.

    ``runs`` holds one row per run with ``policy``, the error column ``error``,
    ``err_control_m`` and the energy quantities. Columns: policy, ``reference``
    (a fixed controller, :data:`REFERENCE_POLICIES`), n_runs, then ``<q>_mean`` and
    ``<q>_std`` for q in ``error_m`` (the ``error`` column), ``control_m`` and the
    energy quantities; with ``accuracy`` (a room-accuracy column of ``runs``), also
    ``accuracy`` and ``control_accuracy`` (Control's, ``acc_control``).
    """
    frame = runs.rename(columns={error: "error_m"}).assign(control_m=runs["err_control_m"])
    extra: list[str] = []
    if accuracy is not None:
        frame = frame.assign(accuracy=runs[accuracy], control_accuracy=runs["acc_control"])
        extra = ["accuracy", "control_accuracy"]
    out = mean_std(frame, ["policy"], ["error_m", "control_m", *extra, *RUN_ENERGY_NAMES],
                   "n_runs")
    out.insert(1, "reference", out["policy"].isin(REFERENCE_POLICIES))
    return sort_by_policy(out)
