"""Tests of the sensing environment: Algorithm 1 step by step, Gymnasium compliance."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import greenloc.envs  # noqa: F401  (registers the environment)
from greenloc import GreenlocError
from greenloc.controller import A1, A2, S1, S2, base_reward, boost
from greenloc.envs import DEFAULT_PLAYS, ENV_ID, SensingEnv, simulated_sensing_env
from greenloc.observations import NO_LABEL
from greenloc.reestimate import PlayEvidence
from tests.helpers_sensing import ScriptedSource, hand_worked_source, localiser, make_play


def test_reward_pieces() -> None:
    assert base_reward(S1, A1) == -1 and base_reward(S2, A2) == 1
    assert base_reward(S1, A2) == 0 and base_reward(S2, A1) == 0
    assert boost(1.0, 2.0) == 1 and boost(2.0, 2.0) == -1 and boost(3.0, 2.0) == -1
    assert boost(1.0, math.inf) == 1


def test_algorithm1_step_by_step() -> None:
    """A hand-worked run of Algorithm 1: s_t, e(t), B_t, r(s_t, a_t), s_{t+1} = a_t."""
    env = SensingEnv(hand_worked_source(), localiser=localiser())
    obs, info = env.reset(seed=0)
    assert obs == S1 and info["mode"] == "S1"
    # play 0 in S1, a_0 = A1: e(0) = 1.5 < e(-1) = inf, B = +1, r = -1
    obs, reward, term, trunc, info = env.step(A1)
    assert obs == S1 and not term and not trunc
    assert info["mode"] == "S1" and info["oracles_on"] and info["oracle_seconds"] == 4.0
    assert info["play_seconds"] == 4.0 and info["n_oracle_labels"] == 2
    assert info["error_t"] == pytest.approx(1.5) and info["boost"] == 1 and reward == 0.0
    np.testing.assert_array_equal(info["predicted"], [0, 0, 1, 0])
    np.testing.assert_array_equal(info["predicted_rss"], [0, 0, 1, 1])
    # play 1 in S1, a_1 = A2: right at the oracle's steps: e(1) = 0 < 1.5
    obs, reward, *_rest, info = env.step(A2)
    assert obs == S2 and info["mode"] == "S1"
    assert info["error_t"] == 0.0 and info["boost"] == 1 and reward == 1.0
    # play 2 in S2, a_2 = A2: no oracle, e(2) = e(1): B = -1, r(S2, A2) = +1
    before = env.localiser.model.means_.copy()
    obs, reward, *_rest, info = env.step(A2)
    assert obs == S2 and info["mode"] == "S2" and not info["oracles_on"]
    assert info["oracle_seconds"] == 0.0 and info["n_oracle_labels"] == 0
    assert info["error_t"] == 0.0 and info["boost"] == -1 and reward == 0.0
    np.testing.assert_array_equal(env.localiser.model.means_, before)
    # play 3 in S2, a_3 = A1: B = -1, r(S2, A1) = 0
    obs, reward, *_rest, info = env.step(A1)
    assert obs == S1 and info["mode"] == "S2" and reward == -1.0
    # play 4 in S1 with no oracle label: e(4) = e(3), B = -1, r = -1; the stream runs
    # out: truncated (no terminal state of the MDP), never terminated
    obs, reward, term, trunc, info = env.step(A1)
    assert info["mode"] == "S1" and info["error_t"] == 0.0 and reward == -2.0
    assert trunc and not term
    with pytest.raises(GreenlocError, match="reset"):
        env.step(A1)


def test_reset_restarts_from_the_initial_localiser() -> None:
    start = localiser()
    env = SensingEnv(hand_worked_source(), localiser=start)
    env.reset()
    env.step(A1)
    assert env.localiser.model.means_[0, 0] != -50.0
    env.reset()
    assert env.localiser.model.means_[0, 0] == -50.0 and env.localiser.plays_done == 0
    assert start.model.means_[0, 0] == -50.0  # the caller's localiser is never changed


def test_play_budget_truncates_and_bad_input() -> None:
    env = SensingEnv(hand_worked_source(), localiser=localiser(), n_plays=2)
    env.reset()
    assert env.step(A2)[3] is False
    *_head, term, trunc, _info = env.step(A2)
    assert trunc and not term
    env.reset()
    with pytest.raises(GreenlocError, match="action must be"):
        env.step(2)
    with pytest.raises(GreenlocError, match="source has 5 plays"):
        SensingEnv(hand_worked_source(), localiser=localiser(), n_plays=6)
    with pytest.raises(GreenlocError, match="pass localiser="):
        SensingEnv(hand_worked_source(), localiser=None)  # type: ignore[arg-type]


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")  # on purpose
def test_registered_env_passes_the_checker_with_its_wrappers() -> None:
    env = gym.make(ENV_ID, n_cells=10, n_aps=5, coverage=0.5, n_steps=20, seed=3)
    assert env.spec is not None and env.spec.max_episode_steps is None  # no TimeLimit
    assert env.unwrapped.n_plays == DEFAULT_PLAYS  # type: ignore[attr-defined]
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs == S1
    obs, _reward, term, trunc, info = env.step(A2)
    assert obs == S2 and not term and not trunc
    assert set(info) >= {"mode", "error_t", "reward", "oracles_on", "predicted", "posterior"}
    short = gym.make(ENV_ID, n_cells=10, n_aps=5, seed=3, max_episode_steps=3)
    short.reset(seed=0)
    flags = [short.step(A1)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_simulated_env_is_deterministic() -> None:
    def run() -> list[list[int]]:
        env = simulated_sensing_env(n_cells=10, n_aps=5, coverage=1.0, n_steps=30, seed=7,
                                    n_plays=6)
        env.reset()
        return [env.step(a)[4]["predicted_rss"].tolist() for a in (A1, A1, A2, A1, A2, A2)]

    assert run() == run()


def test_a_plays_corrections_go_to_the_step_in_either_mode() -> None:
    """The environment hands a play's corrections to the step: counted in S1 and S2, and
    learned in S2 as one update from them alone."""
    _ = NO_LABEL
    plays = [replace(p, corrected_states=np.array(fix)) for p, fix in zip(
        [make_play([-50, -50, -80, -70], [0, 0, 1, 0], [0, _, _, _]),
         make_play([-60, -62, -80, -66], [0, 0, 1, 1], [0, 0, 1, 1])],
        [[_, 0, _, 0], [_, 1, _, 1]], strict=True)]
    env = SensingEnv(ScriptedSource(plays), localiser=localiser())
    env.reset(seed=0)
    *_rest, info = env.step(A2)
    assert info["mode"] == "S1" and info["n_corrected_learned"] == 2
    assert info["n_oracle_labels"] == 3  # the camera's step 0 and the corrected 1 and 3
    np.testing.assert_array_equal(info["predicted"], [0, 0, 1, 0])
    twin = env.localiser.copy()
    *_rest, info = env.step(A2)
    assert info["mode"] == "S2" and not info["oracles_on"] and info["oracle_seconds"] == 0.0
    assert info["n_corrected_learned"] == 2 and info["n_oracle_labels"] == 0
    np.testing.assert_array_equal(info["predicted"], info["predicted_rss"])
    expected = twin.method.update(twin.model, PlayEvidence(plays[1].rss_dbm,
                                                           plays[1].corrected_states, None))
    np.testing.assert_array_equal(env.localiser.model.means_, expected.means_)
    np.testing.assert_array_equal(env.localiser.model.stds_, expected.stds_)
    assert not np.array_equal(expected.means_, twin.model.means_)


def test_one_rule_ends_a_registered_episode() -> None:
    """``n_plays`` alone ends an episode of ``gym.make``: 120 plays, not a TimeLimit's 100."""
    env = gym.make(ENV_ID, n_cells=10, n_aps=5, coverage=0.5, n_steps=2, seed=3, n_plays=120)
    env.reset(seed=0)
    flags = [env.step(A2)[3] for _ in range(120)]
    assert flags == [False] * 119 + [True]
