"""One adaptive run: an agent and the sensing environment over a deployment's plays."""

from __future__ import annotations

from collections.abc import MutableMapping
from typing import Any

import numpy as np
import pandas as pd

from greenloc.agents import TabularAgent, make_agent, make_policy
from greenloc.envs import A1, A2, SensingEnv
from greenloc.envs.sensing import LabelMode
from greenloc.errors import GreenlocError
from greenloc.observations import PlaySource
from greenloc.reestimate import ReestimationConfig
from greenloc.seeding import AGENT_STREAM, Seed, child_rng

LEARNING_POLICIES = ("greedy", "epsilon-greedy", "softmax")
FIXED_POLICIES = {"always-on": A1, "always-off": A2}
"""Reference controllers: oracles always on (every play in S1) or always off."""
POLICIES = (*LEARNING_POLICIES, *FIXED_POLICIES)


def run_episode(env: SensingEnv, agent: TabularAgent | None = None, *,
                fixed_action: int | None = None) -> list[dict[str, Any]]:
    """Run one episode of Algorithm 1 and return the per-play records (``info`` dicts).

    With an ``agent``: it picks ``a_0`` in ``s_0``, and after each step picks
    ``a_{t+1}`` in ``s_{t+1}`` and updates ``Q(s_t, a_t)`` (SARSA-style loop; the
    agent decides how the target is formed). With ``fixed_action`` every play ends
    with that action (no learning).
    """
    if (agent is None) == (fixed_action is None):
        raise GreenlocError("pass exactly one of agent= or fixed_action=")
    obs, _ = env.reset()
    action = agent.act(int(obs)) if agent is not None else int(fixed_action)  # type: ignore[arg-type]
    records: list[dict[str, Any]] = []
    while True:
        next_obs, reward, terminated, truncated, info = env.step(action)
        records.append(info)
        if agent is None:
            next_action = action
        else:
            next_action = agent.act(int(next_obs))
            agent.update(int(obs), action, reward, int(next_obs), next_action,
                         terminated=terminated)
        if terminated or truncated:
            return records
        obs, action = next_obs, next_action


def controller_for(policy: str, env: SensingEnv, *, agent: str = "sarsa", alpha: float = 0.4,
                   gamma: float = 0.9, epsilon: float = 0.1, tau: float = 1.0,
                   seed: int | np.random.Generator | None = None
                   ) -> tuple[TabularAgent | None, int | None]:
    """The agent (or the fixed action) that drives ``env`` under ``policy``."""
    if policy in FIXED_POLICIES:
        return None, FIXED_POLICIES[policy]
    if policy not in LEARNING_POLICIES:
        raise GreenlocError(f"unknown policy {policy!r}; choose one of {', '.join(POLICIES)}")
    params: dict[str, float] = {}
    if policy == "epsilon-greedy":
        params["epsilon"] = epsilon
    elif policy == "softmax":
        params["tau"] = tau
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    learner = make_agent(agent, env.observation_space, env.action_space,
                         policy=make_policy(policy, **params), alpha=alpha, gamma=gamma,
                         seed=rng)
    return learner, None


def run_adaptive(source: PlaySource | None = None, *, policy: str = "greedy",
                 n_plays: int = 100, seed: Seed = 0, agent: str = "sarsa",
                 alpha: float = 0.4, gamma: float = 0.9, epsilon: float = 0.1,
                 tau: float = 1.0, label_mode: LabelMode = "hard",
                 reestimation: ReestimationConfig | None = None,
                 baseline_cache: MutableMapping[int, tuple[float, float]] | None = None,
                 **sim_options: Any) -> pd.DataFrame:
    """One run: one deployment, one policy, ``n_plays`` plays; the per-play records.

    Parameters
    ----------
    source : PlaySource, optional
        The deployment. Default: a simulated one from ``sim_options`` (``n_cells``,
        ``n_aps``, ``coverage``, ``n_steps``, ...; see
        :func:`greenloc.sim.make_source`) seeded by ``seed``.
    policy : str
        "greedy", "epsilon-greedy", "softmax", or the references "always-on" /
        "always-off".
    seed : int or sequence of ints
        Seeds the simulated deployment, its plays and the agent's exploration, each
        from its own :class:`numpy.random.SeedSequence` (entropy ``(*seed, 0)``,
        ``(*seed, 1)``, ``(*seed, 2)``): the same seed gives every policy the same
        layout and the same plays (common random numbers).
    agent : str
        "sarsa" (the paper), "q-learning" (the authors' code) or "expected-sarsa".
    baseline_cache : mutable mapping, optional
        Shared Underlying / Control errors per play (see :class:`SensingEnv`).

    Returns
    -------
    DataFrame
        One row per play with the environment's record plus ``policy``.
    """
    if source is None:
        from greenloc.sim import make_source

        source = make_source(seed=seed, **sim_options)
    elif sim_options:
        raise GreenlocError(f"simulation options {sorted(sim_options)} only apply without a source")
    env = SensingEnv(source, n_plays=n_plays, label_mode=label_mode, reestimation=reestimation,
                     baseline_cache=baseline_cache)
    learner, fixed = controller_for(policy, env, agent=agent, alpha=alpha, gamma=gamma,
                                    epsilon=epsilon, tau=tau, seed=child_rng(seed, AGENT_STREAM))
    records = run_episode(env, learner, fixed_action=fixed)
    frame = pd.DataFrame.from_records(records)
    frame.insert(0, "policy", policy)
    return frame
