"""The sensing environment (Gymnasium) composing engine, re-estimation and a data source."""

import gymnasium as gym

from greenloc.envs.sensing import (
    A1,
    A2,
    MODE_NAMES,
    S1,
    S2,
    SensingEnv,
    base_reward,
    boost,
    distance_matrix_m,
    mean_distance_m,
)

ENV_ID = "greenloc/Sensing-v0"


def register_envs() -> None:
    """Register ``greenloc/Sensing-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="greenloc.envs.sensing:SensingEnv")


__all__ = ["A1", "A2", "ENV_ID", "MODE_NAMES", "S1", "S2", "SensingEnv", "base_reward", "boost",
           "distance_matrix_m", "mean_distance_m", "register_envs"]
