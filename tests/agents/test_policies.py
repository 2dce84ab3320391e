"""Policies: exact probabilities, empirical frequencies, tie-breaking, validation."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from greenloc.agents import POLICY_NAMES, EpsilonGreedy, Greedy, Policy, Softmax, make_policy
from greenloc.errors import GreenlocError

N_DRAWS = 20_000


def frequencies(policy: Policy, q, n_draws: int = N_DRAWS, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    counts = np.bincount([policy.select(q, rng) for _ in range(n_draws)], minlength=len(q))
    return counts / n_draws


def assert_within_4_se(freq: np.ndarray, probs, n_draws: int = N_DRAWS) -> None:
    probs = np.asarray(probs, dtype=float)
    se = np.sqrt(probs * (1 - probs) / n_draws)
    assert np.all(np.abs(freq - probs) <= 4 * se + 1e-12), (freq, probs)


# ------------------------------------------------------------------ greedy
def test_greedy_unique_max_always_picked():
    q = [0.3, -1.0, 2.5, 2.4999]
    policy = Greedy()
    np.testing.assert_array_equal(policy.probabilities(q), [0, 0, 1, 0])
    rng = np.random.default_rng(1)
    assert all(policy.select(q, rng) == 2 for _ in range(2_000))


def test_greedy_default_q_stays_in_s1():
    assert Greedy().select([1e-6, 0.0], np.random.default_rng(0)) == 0


def test_greedy_ties_uniform():
    q = [1.0, 0.0, 1.0, 1.0]
    policy = Greedy()
    third = 1 / 3
    np.testing.assert_allclose(policy.probabilities(q), [third, 0, third, third])
    freq = frequencies(policy, q, n_draws=30_000)
    assert freq[1] == 0.0
    assert_within_4_se(freq, [third, 0, third, third], n_draws=30_000)


# ---------------------------------------------------------- epsilon-greedy
@pytest.mark.parametrize("epsilon", [0.1, 0.3])
def test_epsilon_greedy_two_actions_exact(epsilon):
    policy = EpsilonGreedy(epsilon)
    q = [0.0, 2.0]          # greedy = 1, the alternative = 0
    np.testing.assert_allclose(policy.probabilities(q), [epsilon, 1 - epsilon])
    freq = frequencies(policy, q, seed=11)
    assert_within_4_se(freq, [epsilon, 1 - epsilon])


def test_epsilon_greedy_many_actions_frequencies():
    policy = EpsilonGreedy(0.3)
    q = [0.0, 5.0, -1.0, 2.0]   # greedy = 1; each other action 0.3/3 = 0.1
    expected = [0.1, 0.7, 0.1, 0.1]
    np.testing.assert_allclose(policy.probabilities(q), expected)
    assert_within_4_se(frequencies(policy, q, seed=2), expected)


def test_epsilon_greedy_ties_broken_first():
    policy = EpsilonGreedy(0.2)
    q = [1.0, 1.0, 0.0]
    # greedy g in {0, 1} with prob 1/2 each; then keep g w.p. 0.8, else one of the 2 others.
    # P(0) = 1/2*0.8 + 1/2*0.1 = 0.45 = P(1);  P(2) = 1/2*0.1 + 1/2*0.1 = 0.1
    expected = [0.45, 0.45, 0.1]
    np.testing.assert_allclose(policy.probabilities(q), expected)
    assert_within_4_se(frequencies(policy, q, seed=3), expected)


def test_epsilon_greedy_extremes():
    rng = np.random.default_rng(4)
    assert all(EpsilonGreedy(0.0).select([0.0, 1.0], rng) == 1 for _ in range(500))
    assert all(EpsilonGreedy(1.0).select([0.0, 1.0], rng) == 0 for _ in range(500))
    np.testing.assert_array_equal(EpsilonGreedy(1.0).probabilities([0.0, 1.0, 0.5]),
                                  [0.5, 0.0, 0.5])
    # a single action is always taken
    assert EpsilonGreedy(1.0).probabilities([3.0]).tolist() == [1.0]
    assert EpsilonGreedy(1.0).select([3.0], rng) == 0


# ----------------------------------------------------------------- softmax
@pytest.mark.parametrize("tau", [0.5, 1.0, 3.0])
def test_softmax_probabilities_and_frequencies(tau):
    q = np.array([0.2, 1.0, -0.5, 0.7])
    w = np.array([math.exp(v / tau) for v in q])
    expected = w / w.sum()
    policy = Softmax(tau=tau)
    np.testing.assert_allclose(policy.probabilities(q), expected, rtol=1e-12)
    assert_within_4_se(frequencies(policy, q, seed=int(tau * 10)), expected)


def test_softmax_large_magnitudes_stable():
    policy = Softmax(tau=1.0)
    with np.errstate(all="raise"):
        probs = policy.probabilities([1000.0, 999.0, -1e308, 1e308])
    np.testing.assert_array_equal(probs, [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(policy.probabilities([1000.0, 1000.0 - math.log(3)]),
                               [0.75, 0.25])
    assert policy.select([-1e308, 1e308], np.random.default_rng(0)) == 1


# ------------------------------------------------------------- make_policy
def test_make_policy_names_and_reprs():
    assert set(POLICY_NAMES) == {"greedy", "epsilon-greedy", "softmax"}
    assert make_policy("greedy") == Greedy()
    assert make_policy("epsilon-greedy", epsilon=0.2) == EpsilonGreedy(0.2)
    assert make_policy("Epsilon_Greedy") == EpsilonGreedy(0.1)
    assert make_policy("softmax", tau=0.5) == Softmax(0.5)
    for name in POLICY_NAMES:
        assert make_policy(name).name == name
    assert repr(Greedy()) == "Greedy()"
    assert repr(EpsilonGreedy(0.1)) == "EpsilonGreedy(epsilon=0.1)"
    assert repr(Softmax(2)) == "Softmax(tau=2.0)"


def test_policies_pickle():
    for policy in (Greedy(), EpsilonGreedy(0.3), Softmax(0.7)):
        assert pickle.loads(pickle.dumps(policy)) == policy


def test_make_policy_errors():
    with pytest.raises(GreenlocError, match="greedy, epsilon-greedy, softmax"):
        make_policy("boltzmann")
    with pytest.raises(GreenlocError, match="must be a string"):
        make_policy(3)  # type: ignore[arg-type]
    with pytest.raises(GreenlocError, match="bad parameters"):
        make_policy("greedy", epsilon=0.1)
    with pytest.raises(GreenlocError, match="bad parameters"):
        make_policy("softmax", temperature=1.0)


@pytest.mark.parametrize(
    "factory, match",
    [
        (lambda: EpsilonGreedy(-0.01), "epsilon"),
        (lambda: EpsilonGreedy(1.01), "epsilon"),
        (lambda: EpsilonGreedy(float("nan")), "epsilon"),
        (lambda: EpsilonGreedy("0.1"), "epsilon"),
        (lambda: EpsilonGreedy(True), "epsilon"),
        (lambda: Softmax(0.0), "tau"),
        (lambda: Softmax(-1.0), "tau"),
        (lambda: Softmax(float("inf")), "tau"),
        (lambda: make_policy("softmax", tau=None), "tau"),
    ],
)
def test_bad_policy_parameters(factory, match):
    with pytest.raises(GreenlocError, match=match):
        factory()


@pytest.mark.parametrize("q", [[], [[0.0, 1.0]], [0.0, np.nan], [np.inf, 0.0], ["x", "y"], 3.0])
@pytest.mark.parametrize("policy", [Greedy(), EpsilonGreedy(0.1), Softmax(1.0)])
def test_bad_q_rows(policy, q):
    with pytest.raises(GreenlocError, match="q_values"):
        policy.probabilities(q)
    with pytest.raises(GreenlocError, match="q_values"):
        policy.select(q, np.random.default_rng(0))
