"""The ``greenloc`` command line: parses, calls, prints."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import click

from greenloc import __version__
from greenloc.errors import GreenlocError


class _Group(click.Group):
    """Turns :class:`GreenlocError` into a one-line message and exit code 2."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except GreenlocError as exc:
            click.echo(f"greenloc: error: {exc}", err=True)
            sys.exit(2)
        except KeyboardInterrupt:
            click.echo("greenloc: interrupted; finished tasks are saved, run the same command "
                       "again to resume", err=True)
            sys.exit(130)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="greenloc")
def main() -> None:
    """Energy-aware adaptive indoor localisation (HMM + reinforcement-learning controller)."""


def _execution_options(fn: Any) -> Any:
    fn = click.option("--workers", type=int, default=None,
                      help="Local worker processes (default: all cores).")(fn)
    fn = click.option("--dask-scheduler", "dask_scheduler", default=None, metavar="ADDRESS",
                      help="Run the tasks on an existing Dask cluster (e.g. tcp://host:8786).")(fn)
    fn = click.option("--no-progress", is_flag=True, help="Hide the progress bar.")(fn)
    return fn


def _simulation_options(fn: Any) -> Any:
    opts = [
        ("--aps", str, "AP counts, comma-separated (default 5,6,7,8)."),
        ("--cells", str, "Layout sizes in cells (default 10,20,30)."),
        ("--coverage", str, "Oracle coverages in (0, 1] (default 0.1,...,1.0)."),
        ("--policies", str, "greedy, epsilon-greedy, softmax, always-on, always-off."),
        ("--layouts", int, "Independent random layouts per configuration (default 20)."),
        ("--plays", int, "Plays per run (default 100)."),
        ("--steps", int, "Steps per play (default 100)."),
        ("--seed", int, "Study seed (default 0)."),
        ("--agent", str, "sarsa (default), q-learning or expected-sarsa."),
        ("--alpha", float, "Learning rate (default 0.4)."),
        ("--gamma", float, "Discount factor (default 0.9)."),
        ("--epsilon", float, "Epsilon of epsilon-greedy (default 0.1)."),
        ("--tau", float, "Softmax temperature (default 1.0)."),
        ("--oracle-weight", float, "Re-estimation weight of the oracle samples (default 0.7)."),
        ("--label-mode", str, "hard (oracle labels, default) or soft (fused posterior)."),
        ("--snr-db", float, "SNR of the Control model's noise (default 3 dB)."),
        ("--calibration-draws", int, "Calibration draws per cell and AP (default 10)."),
    ]
    for name, kind, text in reversed(opts):
        fn = click.option(name, type=kind, default=None, help=text)(fn)
    return fn


_SIM_KEYS = ("aps", "cells", "coverage", "policies", "layouts", "plays", "steps", "seed", "agent",
             "alpha", "gamma", "epsilon", "tau", "oracle_weight", "label_mode", "snr_db",
             "calibration_draws")


def _simulation_config(config_file: Path | None, options: dict[str, Any]) -> Any:
    """Defaults, then the config file (top level or its [simulation] table), then options."""
    from greenloc.experiments.config import SimulationConfig, build_config, read_section

    return build_config(SimulationConfig, read_section(config_file, "simulation"),
                        {k: options.get(k) for k in _SIM_KEYS}, config_file)


def _run_simulation(out: Path, config: Any, workers: int | None, dask_scheduler: str | None,
                    progress: bool) -> Path:
    from greenloc.experiments.simulation import run_simulation
    from greenloc.plots import write_simulation_report

    start = time.perf_counter()
    records = run_simulation(config, out, workers=workers, dask_scheduler=dask_scheduler,
                             progress=progress)
    report = write_simulation_report(records, out, config=config.to_dict())
    click.echo(f"simulation: {len(records)} plays in {time.perf_counter() - start:.1f} s -> "
               f"{out / 'records.parquet'}, {report}")
    return report


@main.command()
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="Output folder (created; rerun to resume).")
@click.option("--config", "config_file", type=click.Path(path_type=Path), default=None,
              help="TOML file with the same keys as the options.")
@_simulation_options
@_execution_options
def simulate(out: Path, config_file: Path | None, workers: int | None,
             dask_scheduler: str | None, no_progress: bool, **options: Any) -> None:
    """Run the simulation study (paper section 4): records, summary, figures, report."""
    config = _simulation_config(config_file, options)
    _run_simulation(out, config, workers, dask_scheduler, not no_progress)


@main.command()
@click.option("--out", type=click.Path(path_type=Path), default=Path("greenloc-results"),
              show_default=True, help="Output folder.")
@click.option("--config", "config_file", type=click.Path(path_type=Path), default=None,
              help="TOML file with a [simulation] table (and later [validation]).")
@_execution_options
def reproduce(out: Path, config_file: Path | None, workers: int | None,
              dask_scheduler: str | None, no_progress: bool) -> None:
    """Reproduce the paper's studies on their defaults into one folder."""
    config = _simulation_config(config_file, {})
    _run_simulation(out / "simulation", config, workers, dask_scheduler, not no_progress)
