"""The energy of the runs (both studies), as DataFrames.

Per run, the energy columns of its plays are summed (for a point of the stream:
the plays up to the point play): joules, average watts (J over the summed
``play_seconds``) and the share saved against the oracles always on,
100 (1 - E / E_always_on); means and stds are over runs. The share saved is the
one rule of :func:`greenloc.energy.saved_pct`.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from greenloc.energy import saved_pct
from greenloc.reports.columns import (
    ENERGY,
    RUN_ENERGY_NAMES,
)


def energy_quantities(sums: pd.DataFrame) -> pd.DataFrame:
    """The :data:`~greenloc.reports.columns.RUN_ENERGY` quantities from summed energy
    columns (one row per run, or per run and point)."""
    seconds = sums["play_seconds"].to_numpy(dtype=float)
    energy = sums["energy_j"].to_numpy(dtype=float)
    always_on = sums["energy_always_on_j"].to_numpy(dtype=float)
    rss_only = sums["energy_rss_only_j"].to_numpy(dtype=float)
    out = pd.DataFrame({
        "energy_j": energy,
        "power_w": energy / seconds,
        "saved_pct": saved_pct(energy, always_on),
        "always_on_power_w": always_on / seconds,
        "rss_only_power_w": rss_only / seconds,
        "rss_only_saved_pct": saved_pct(rss_only, always_on),
    }, index=sums.index)
    return out[list(RUN_ENERGY_NAMES)]


def run_energy(records: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """Per run (the rows sharing ``keys``): the energy quantities over all its plays."""
    sums = records.groupby(list(keys), sort=True)[list(ENERGY)].sum()
    return energy_quantities(sums).reset_index()
