"""``greenloc/Sensing-v0``: the sensing environment over a simulated deployment, as
``gym.make`` builds it (the registration owns this default; :class:`SensingEnv`
itself takes any source)."""

from __future__ import annotations

from typing import Any

from greenloc.envs.sensing import SensingEnv
from greenloc.localiser import AdaptiveLocaliser

ENV_ID = "greenloc/Sensing-v0"


def simulated_sensing_env(*, n_plays: int | None = None, **sim_options: Any) -> SensingEnv:
    """A :class:`SensingEnv` over a simulated deployment, starting from its Control model.

    ``sim_options`` are :func:`greenloc.sim.make_source`'s (``n_cells``, ``n_aps``,
    ``coverage``, ``n_steps``, ``seed``, ...); ``n_plays`` is the episode's length
    (default :data:`~greenloc.envs.sensing.DEFAULT_PLAYS`).
    """
    from greenloc.sim import make_source

    source = make_source(**sim_options)
    localiser = AdaptiveLocaliser(source.deployment.control, source.state_coords_m)
    return SensingEnv(source, localiser=localiser, n_plays=n_plays)


def register_envs() -> None:
    """Register ``greenloc/Sensing-v0`` with Gymnasium (idempotent), without a
    ``TimeLimit``: the environment's ``n_plays`` ends its episodes (pass
    ``max_episode_steps=`` to ``gym.make`` for a limit of Gymnasium's on top)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=f"{__name__}:simulated_sensing_env")
