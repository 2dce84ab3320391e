"""Tests of the sensing environment: Algorithm 1 step by step, Gymnasium compliance."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import greenloc  # noqa: F401  (registers the environment)
from greenloc import GaussianHMM, GreenlocError
from greenloc.envs import A1, A2, ENV_ID, S1, S2, SensingEnv, base_reward, boost
from greenloc.observations import NO_LABEL, Play

_ = NO_LABEL


def _play(rss: list[float], true: list[int], oracle: list[int]) -> Play:
    return Play(rss_dbm=np.array(rss, dtype=np.float64)[:, None],
                true_states=np.array(true), oracle_states=np.array(oracle))


@dataclass
class ScriptedSource:
    """Two rooms 3 m apart, one AP; plays given by hand."""

    plays: list[Play]
    control: GaussianHMM = field(default_factory=lambda: GaussianHMM.from_params(
        [0.5, 0.5], [[0.9, 0.1], [0.1, 0.9]], [[-50.0], [-80.0]], [[5.0], [5.0]]))
    underlying: GaussianHMM | None = None
    state_coords_m: np.ndarray = field(default_factory=lambda: np.array([[0.0, 0.0], [3.0, 0.0]]))

    @property
    def n_plays(self) -> int:
        return len(self.plays)

    def play(self, index: int) -> Play:
        return self.plays[index]


def _hand_worked_source() -> ScriptedSource:
    return ScriptedSource([
        # play 0: step 3 reads like room 1 but the person (and the oracle) is in room 0
        _play([-50, -50, -80, -70], [0, 0, 1, 0], [0, _, _, 0]),
        _play([-50, -80, -80, -50], [0, 1, 1, 0], [0, 1, _, _]),
        _play([-50, -50, -50, -50], [0, 0, 0, 0], [0, 0, 0, 0]),
        _play([-80, -80, -80, -80], [1, 1, 1, 1], [1, 1, 1, 1]),
        _play([-50, -80, -50, -80], [0, 1, 0, 1], [_, _, _, _]),
    ])


def test_reward_pieces() -> None:
    assert base_reward(S1, A1) == -1 and base_reward(S2, A2) == 1
    assert base_reward(S1, A2) == 0 and base_reward(S2, A1) == 0
    assert boost(1.0, 2.0) == 1 and boost(2.0, 2.0) == -1 and boost(3.0, 2.0) == -1
    assert boost(1.0, math.inf) == 1


def test_algorithm1_step_by_step() -> None:
    """A hand-worked run of Algorithm 1: s_t, e(t), B_t, r(s_t, a_t), s_{t+1} = a_t."""
    env = SensingEnv(_hand_worked_source())
    obs, info = env.reset(seed=0)
    assert obs == S1 and info["mode"] == "S1"

    # play 0 in S1, a_0 = A1: RSS-only prediction [0, 0, 1, 1]; at the oracle's steps
    # 0 and 3 it is right then 3 m off: e(0) = 1.5 < e(-1) = inf, B = +1, r = -1
    obs, reward, term, trunc, info = env.step(A1)
    assert obs == S1 and not term and not trunc
    assert info["mode"] == "S1" and info["oracles_on"] and info["oracle_seconds"] == 4.0
    assert info["error_t"] == pytest.approx(1.5)
    assert info["boost"] == 1 and reward == 0.0
    assert info["err_reinforced_rss_m"] == pytest.approx(3.0 / 4)  # step 3 wrong
    assert info["err_reinforced_m"] == 0.0   # the oracle pins step 3 to room 0
    assert info["err_control_m"] == pytest.approx(3.0 / 4)
    assert math.isnan(info["err_underlying_m"])
    # re-estimation from the oracle's samples of room 0 (-50, -70: m = -60, s2 = 100)
    # with w = 0.7: mu' = 0.3 mu + 0.7 m, var' = 0.3 var + 0.7 s2 + 0.21 (mu - m)^2
    assert env.reinforced.means_[0, 0] == pytest.approx(0.3 * -50 + 0.7 * -60)
    assert env.reinforced.stds_[0, 0] == pytest.approx(math.sqrt(0.3 * 25 + 0.7 * 100 + 0.21 * 100))
    assert env.reinforced.means_[1, 0] == -80.0

    # play 1 in S1, a_1 = A2: prediction right at the oracle's steps: e(1) = 0 < 1.5
    obs, reward, *_rest, info = env.step(A2)
    assert obs == S2 and info["mode"] == "S1"
    assert info["error_t"] == 0.0 and info["boost"] == 1 and reward == 1.0

    # play 2 in S2, a_2 = A2: no oracle, e(2) = e(1): B = -1, r(S2, A2) = +1
    before = env.reinforced.means_.copy()
    obs, reward, *_rest, info = env.step(A2)
    assert obs == S2 and info["mode"] == "S2" and not info["oracles_on"]
    assert info["oracle_seconds"] == 0.0 and info["n_oracle_labels"] == 0
    assert info["error_t"] == 0.0 and info["boost"] == -1 and reward == 0.0
    np.testing.assert_array_equal(env.reinforced.means_, before)  # no re-estimation in S2

    # play 3 in S2, a_3 = A1: B = -1, r(S2, A1) = 0
    obs, reward, *_rest, info = env.step(A1)
    assert obs == S1 and info["mode"] == "S2" and reward == -1.0

    # play 4 in S1 with no oracle label: e(4) = e(3), B = -1, r = -1; the stream ends
    obs, reward, term, trunc, info = env.step(A1)
    assert info["mode"] == "S1" and info["error_t"] == 0.0 and reward == -2.0
    assert info["n_oracle_labels"] == 0
    np.testing.assert_array_equal(env.reinforced.means_, before)  # nothing to learn from
    assert term and not trunc
    with pytest.raises(GreenlocError, match="reset"):
        env.step(A1)


def test_reset_restores_control() -> None:
    env = SensingEnv(_hand_worked_source())
    env.reset()
    env.step(A1)
    assert env.reinforced.means_[0, 0] != -50.0
    env.reset()
    assert env.reinforced.means_[0, 0] == -50.0
    assert env.source.control.means_[0, 0] == -50.0  # the Control model is never changed


def test_truncation_and_bad_action() -> None:
    env = SensingEnv(_hand_worked_source(), n_plays=2)
    env.reset()
    assert env.step(A2)[3] is False
    *_head, term, trunc, _info = env.step(A2)
    assert trunc and not term
    env.reset()
    with pytest.raises(GreenlocError, match="action must be"):
        env.step(2)
    with pytest.raises(GreenlocError, match="source has 5 plays"):
        SensingEnv(_hand_worked_source(), n_plays=6)


def test_soft_mode_uses_weak_evidence() -> None:
    weak = np.zeros((4, 2))
    weak[:, 1] = 5.0  # a weak sensor says "room 1" strongly at every step
    plays = [Play(rss_dbm=np.full((4, 1), -65.0), true_states=np.ones(4, dtype=np.int64),
                  oracle_states=np.full(4, NO_LABEL), weak_loglik=weak)]
    env = SensingEnv(ScriptedSource(plays), label_mode="soft")
    env.reset()
    env.step(A1)
    # the responsibilities put almost all the mass on room 1: its mean moves toward
    # -65; room 0 holds less than min_mass (one sample's worth) and is left alone
    assert -80.0 < env.reinforced.means_[1, 0] < -65.0
    assert env.reinforced.means_[0, 0] == -50.0
    hard = SensingEnv(ScriptedSource(plays), label_mode="hard")
    hard.reset()
    hard.step(A1)
    np.testing.assert_array_equal(hard.reinforced.means_, [[-50.0], [-80.0]])


def test_simulated_env_passes_gymnasium_checker() -> None:
    env = gym.make(ENV_ID, n_cells=10, n_aps=5, coverage=0.5, n_steps=20, seed=3,
                   disable_env_checker=True)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=1)
    assert obs == S1
    obs, _reward, _term, _trunc, info = env.step(A2)
    assert obs == S2 and set(info) >= {"mode", "error_t", "reward", "oracles_on",
                                       "err_underlying_m", "err_control_m", "err_reinforced_m",
                                       "err_reinforced_rss_m"}
    assert np.isfinite(info["err_underlying_m"])


def test_simulated_env_is_deterministic() -> None:
    def run() -> list[float]:
        env = SensingEnv(n_cells=10, n_aps=5, coverage=1.0, n_steps=30, seed=7, n_plays=6)
        env.reset()
        out = []
        for a in (A1, A1, A2, A1, A2, A2):
            out.append(env.step(a)[4]["err_reinforced_rss_m"])
        return out

    assert run() == run()
