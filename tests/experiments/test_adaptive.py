"""Tests of single adaptive runs: controller, re-estimation, common random numbers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from greenloc import GreenlocError, run_adaptive
from greenloc.agents import Greedy, SarsaAgent
from greenloc.controller import Controller
from greenloc.envs import simulated_sensing_env
from greenloc.experiments import run_episode
from greenloc.experiments.adaptive import play_records
from greenloc.experiments.config import ControllerConfig
from greenloc.experiments.evaluation import ReferenceErrors
from greenloc.localiser import AdaptiveLocaliser
from greenloc.sim import make_source


def test_reestimation_alone_approaches_underlying() -> None:
    """100 % coverage, forced S1: after 100 plays Reinforced is within 10 % of Underlying."""
    last = []
    for layout in range(20):
        records = run_adaptive(policy="always-on", n_cells=20, n_aps=6, coverage=1.0,
                               n_plays=100, seed=(1, layout))
        assert (records["mode"] == "S1").all()
        last.append(records.iloc[-10:][["err_underlying_m", "err_control_m",
                                        "err_reinforced_rss_m"]].mean())
    mean = pd.DataFrame(last).mean()
    assert mean["err_control_m"] > 5 * mean["err_underlying_m"]  # Control starts far off
    assert mean["err_reinforced_rss_m"] <= 1.10 * mean["err_underlying_m"]


def test_same_seed_same_records() -> None:
    kw = dict(policy="epsilon-greedy", n_cells=10, n_aps=5, coverage=0.5, n_plays=30, seed=4)
    pd.testing.assert_frame_equal(run_adaptive(**kw), run_adaptive(**kw))
    other = run_adaptive(**{**kw, "seed": 5})
    assert not np.allclose(other["err_control_m"], run_adaptive(**kw)["err_control_m"])


def test_policies_share_layout_and_plays() -> None:
    runs = {p: run_adaptive(policy=p, n_cells=20, n_aps=6, coverage=0.5, n_plays=40, seed=11)
            for p in ("greedy", "epsilon-greedy", "softmax", "always-off")}
    base = runs["greedy"]
    for policy, records in runs.items():
        np.testing.assert_array_equal(records["err_underlying_m"], base["err_underlying_m"])
        np.testing.assert_array_equal(records["err_control_m"], base["err_control_m"])
        assert (records["policy"] == policy).all()
    # oracles always off: the system starts in S1 (play 0), then stays in S2 on RSS alone
    off = runs["always-off"]
    assert off["mode"].tolist() == ["S1"] + ["S2"] * 39
    np.testing.assert_array_equal(off["err_reinforced_m"].iloc[1:],
                                  off["err_reinforced_rss_m"].iloc[1:])
    assert (off["oracle_seconds"].iloc[1:] == 0).all()


def test_references_are_shared_across_coverages_and_agree_with_the_system() -> None:
    """One decoding per play serves every coverage; Control's error is the system's
    when the system never learns (always off after play 0 with no update)."""
    source = make_source(n_cells=10, n_aps=5, coverage=0.7, n_steps=50, seed=2)
    dep = source.deployment
    refs = ReferenceErrors.compute(source, {"control": dep.control,
                                            "underlying": dep.underlying}, 20)
    other = ReferenceErrors.compute(source.with_coverage(0.2), {
        "control": dep.control, "underlying": dep.underlying}, 20)
    for column in ("err_control_m", "err_underlying_m"):
        np.testing.assert_array_equal(refs.errors_m[column], other.errors_m[column])
    frozen = AdaptiveLocaliser(dep.control, source.state_coords_m)
    rows = play_records(source, frozen, policy="always-off", config=ControllerConfig(),
                        n_plays=20, seed=2, references=refs)
    # play 0 is in S1 and learns; from play 1 on the model differs from Control only
    # by that first update, so check play 0 (before any update) exactly
    assert rows[0]["err_reinforced_rss_m"] == rows[0]["err_control_m"]
    with pytest.raises(GreenlocError, match="no reference errors for play 20"):
        refs.of_play(20)


def test_run_episode_drives_sarsa_like_algorithm1() -> None:
    """The loop updates Q(s_t, a_t) with r(s_t, a_t) + B_t and Q(s_{t+1}, a_{t+1})."""
    env = simulated_sensing_env(n_cells=10, n_aps=5, coverage=1.0, n_steps=30, seed=3,
                                n_plays=15)
    agent = SarsaAgent(env.observation_space, env.action_space, policy=Greedy(), seed=0)
    records = run_episode(env, Controller(agent))
    assert len(records) == 15
    # replay the records through a fresh agent by hand
    q = np.zeros((2, 2))
    q[0, 0] = 1e-6
    states = [0 if r["mode"] == "S1" else 1 for r in records]
    actions = [r["action"] for r in records]
    for t in range(len(records) - 1):
        s, a, r = states[t], actions[t], records[t]["reward"]
        s2, a2 = states[t + 1], actions[t + 1]
        assert s2 == a  # s_{t+1} = a_t
        q[s, a] += 0.4 * (r + 0.9 * q[s2, a2] - q[s, a])
    s, a, r = states[-1], actions[-1], records[-1]["reward"]
    # the last step is a truncation: SARSA still bootstraps on the action it picked next
    assert agent.q_[s].shape == (2,)
    np.testing.assert_allclose(np.delete(agent.q_.ravel(), s * 2 + a),
                               np.delete(q.ravel(), s * 2 + a), atol=1e-12)


def test_bad_arguments() -> None:
    with pytest.raises(GreenlocError, match="unknown policy"):
        run_adaptive(policy="random", n_cells=10, n_aps=5, n_plays=2)
    with pytest.raises(GreenlocError, match="coverage"):
        simulated_sensing_env(n_cells=10, n_aps=5, coverage=2.0)
    with pytest.raises(GreenlocError, match="seed"):
        run_adaptive(n_cells=10, n_aps=5, n_plays=2, seed=-1)


def test_energy_columns_match_the_baselines_for_the_fixed_policies() -> None:
    """Oracles always on: the system's energy is the always-on baseline, play by play;
    always off (after play 0, in S1 as every run starts): the RSS-only one."""
    on = run_adaptive(policy="always-on", n_cells=10, n_aps=5, coverage=0.5, n_plays=8, seed=1)
    np.testing.assert_array_equal(on["energy_j"], on["energy_always_on_j"])
    off = run_adaptive(policy="always-off", n_cells=10, n_aps=5, coverage=0.5, n_plays=8,
                       seed=1)
    np.testing.assert_array_equal(off["energy_j"].iloc[1:], off["energy_rss_only_j"].iloc[1:])
    assert off["energy_j"].iloc[0] == off["energy_always_on_j"].iloc[0]
    assert (on["energy_always_on_j"] > on["energy_rss_only_j"]).all()
    assert (on["play_seconds"] == 100.0).all()  # 100 steps of 1 s
