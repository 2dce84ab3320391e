"""Experiments: single runs, sweeps, protocols, the runner, records."""

from greenloc.experiments.adaptive import POLICIES, run_adaptive, run_episode

__all__ = ["POLICIES", "run_adaptive", "run_episode"]
