"""Simulated deployments of the paper's section 4: layouts, radio, plays.

It knows no controller: it produces :class:`greenloc.observations.Play` objects
through :class:`SimulatedSource`, a :class:`greenloc.observations.PlaySource`.
"""

from greenloc.sim.deployment import SimulatedDeployment, SimulatedSource, make_source
from greenloc.sim.layout import CELL_SIZE_M, Layout, random_walk_layout
from greenloc.sim.radio import (
    PathLossModel,
    awgn,
    awgn_noise_variance,
    place_aps,
)
from greenloc.sim.reference import MIN_TRANSITION_PROB, noisy_transmat

__all__ = [
    "CELL_SIZE_M",
    "MIN_TRANSITION_PROB",
    "Layout",
    "PathLossModel",
    "SimulatedDeployment",
    "SimulatedSource",
    "awgn",
    "awgn_noise_variance",
    "make_source",
    "noisy_transmat",
    "place_aps",
    "random_walk_layout",
]
