"""The simulation study (paper section 4) as a sweep of independent tasks.

A task is one random layout of one (APs, cells) configuration; it runs every
oracle coverage and every policy on that layout with the same plays (common
random numbers), sharing the plays and the Underlying / Control inference, which
no controller changes. Seeds derive from the study seed and the task's identity,
so the records are the same whatever the backend, worker count or order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from greenloc.energy import simulation_energy_model
from greenloc.experiments.adaptive import play_records
from greenloc.experiments.config import SimulationConfig
from greenloc.experiments.evaluation import ReferenceErrors, energy_of_run
from greenloc.experiments.runner import run_tasks
from greenloc.experiments.store import ResultStore
from greenloc.localiser import AdaptiveLocaliser
from greenloc.records import SIMULATION
from greenloc.sim import make_source


@dataclass(frozen=True)
class SimulationTask:
    """All coverages and policies on layout ``layout`` of (``n_aps``, ``n_cells``)."""

    n_aps: int
    n_cells: int
    layout: int
    config: SimulationConfig

    @property
    def key(self) -> str:
        """Stable file name of the task's records."""
        return f"aps{self.n_aps}-cells{self.n_cells}-layout{self.layout:04d}"

    @property
    def seed(self) -> tuple[int, ...]:
        """The task's seed: the study seed and the task's identity."""
        return (self.config.seed, self.n_aps, self.n_cells, self.layout)

    def __call__(self, shared: Any = None) -> pd.DataFrame:
        """The task's records (``shared`` is unused: each task generates its own data)."""
        cfg = self.config
        source = make_source(n_cells=self.n_cells, n_aps=self.n_aps, coverage=cfg.coverage[0],
                             n_steps=cfg.steps, seed=self.seed, snr_db=cfg.snr_db,
                             calibration_draws=cfg.calibration_draws,
                             sensitivity_dbm=cfg.sensitivity_dbm, missing=cfg.missing,
                             hear_prior=cfg.hear_prior)
        dep = source.deployment
        localiser = AdaptiveLocaliser(dep.control, source.state_coords_m,
                                      method=cfg.update_method())
        # the plays' RSS is the same at every coverage: one decoding per play
        references = ReferenceErrors.compute(
            source, {"control": dep.control, "underlying": dep.underlying}, cfg.plays)
        keys = {"n_aps": self.n_aps, "n_cells": self.n_cells, "layout": self.layout}
        rows = []
        for coverage in cfg.coverage:
            covered = source.with_coverage(coverage)
            energy = energy_of_run(simulation_energy_model(self.n_aps,
                                                           len(covered.oracle_cells)))
            for policy in cfg.policies:
                for row in play_records(covered, localiser, policy=policy, config=cfg,
                                        n_plays=cfg.plays, seed=self.seed,
                                        references=references, energy=energy):
                    rows.append({**keys, "coverage": coverage, "policy": policy, **row})
        return SIMULATION.frame(rows)


def simulation_tasks(config: SimulationConfig) -> list[SimulationTask]:
    """Every task of the study's grid."""
    return [SimulationTask(a, c, layout, config)
            for a in config.aps for c in config.cells for layout in range(config.layouts)]


def run_simulation(config: SimulationConfig, out_dir: str | Path, *, workers: int | None = None,
                   dask_scheduler: str | None = None, progress: bool = True,
                   extra_config: dict[str, Any] | None = None) -> pd.DataFrame:
    """Run (or resume) the sweep into ``out_dir``; write and return ``records.parquet``."""
    saved = {"simulation": config.to_dict(), **(extra_config or {})}
    store = ResultStore(out_dir, saved)
    tasks = simulation_tasks(config)
    keys = run_tasks(tasks, store, workers=workers, dask_scheduler=dask_scheduler,
                     progress=progress, description="simulation")
    records = store.gather(keys, list(SIMULATION.sort_by))
    store.write_records(records)
    return records


def write_study_report(out_dir: str | Path, config: SimulationConfig) -> Path:
    """Write the report of the study in ``out_dir`` from its ``records.parquet``; its path."""
    from greenloc.reports import write_simulation_report

    records = pd.read_parquet(Path(out_dir) / "records.parquet")
    return write_simulation_report(records, out_dir, config=config.to_dict())


def run_simulation_study(config: SimulationConfig, out_dir: str | Path, *,
                         workers: int | None = None, dask_scheduler: str | None = None,
                         progress: bool = True) -> tuple[pd.DataFrame, Path]:
    """Run (or resume) the sweep, then write its report; the records and the report path."""
    from greenloc.reports import write_simulation_report

    records = run_simulation(config, out_dir, workers=workers, dask_scheduler=dask_scheduler,
                             progress=progress)
    return records, write_simulation_report(records, out_dir, config=config.to_dict())
