"""Hypothesis properties of the policies and of the TD update."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from greenloc.agents import EpsilonGreedy, Greedy, Softmax, make_agent

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
moderate = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
q_rows = hnp.arrays(np.float64, st.integers(1, 8), elements=finite)
# rows with many ties (small integer values)
tied_rows = hnp.arrays(np.float64, st.integers(1, 8), elements=st.integers(-2, 2).map(float))
any_row = st.one_of(q_rows, tied_rows)
epsilons = st.floats(min_value=0.0, max_value=1.0)
taus = st.floats(min_value=1e-3, max_value=1e3)
policies = st.one_of(st.just(Greedy()), epsilons.map(EpsilonGreedy), taus.map(Softmax))


@given(any_row, policies)
def test_probabilities_are_a_distribution(q, policy):
    probs = policy.probabilities(q)
    assert probs.shape == q.shape
    assert np.all(np.isfinite(probs)) and np.all(probs >= 0)
    assert abs(probs.sum() - 1.0) <= 1e-9


@settings(max_examples=50)
@given(any_row, policies, st.integers(0, 2**32 - 1))
def test_select_returns_a_supported_action(q, policy, seed):
    rng = np.random.default_rng(seed)
    probs = policy.probabilities(q)
    for _ in range(5):
        a = policy.select(q, rng)
        assert isinstance(a, int) and 0 <= a < len(q)
        assert probs[a] > 0


@given(any_row, epsilons)
def test_epsilon_greedy_matches_its_definition(q, epsilon):
    # Enumerate: greedy g uniform over the maximisers, kept w.p. 1 - eps, otherwise
    # a uniform action among the n - 1 others.
    n = len(q)
    maximisers = [i for i in range(n) if q[i] == q.max()]
    expected = np.zeros(n)
    for g in maximisers:
        if n == 1:
            expected[g] += 1.0
            continue
        expected[g] += (1 - epsilon) / len(maximisers)
        for other in range(n):
            if other != g:
                expected[other] += epsilon / (n - 1) / len(maximisers)
    np.testing.assert_allclose(EpsilonGreedy(epsilon).probabilities(q), expected,
                               rtol=1e-12, atol=1e-15)


@given(any_row)
def test_greedy_puts_uniform_mass_on_maximisers(q):
    probs = Greedy().probabilities(q)
    best = q == q.max()
    np.testing.assert_allclose(probs[best], 1.0 / best.sum())
    assert np.all(probs[~best] == 0)


@given(q_rows, taus)
def test_softmax_huge_magnitudes_stay_finite(q, tau):
    with np.errstate(all="raise"):   # no overflow warnings escape either
        probs = Softmax(tau).probabilities(q)
    assert np.all(np.isfinite(probs)) and abs(probs.sum() - 1.0) <= 1e-9
    assert probs[int(np.argmax(q))] == probs.max()
    # ordering is preserved: a larger Q never gets a smaller probability
    order = np.argsort(q, kind="stable")
    assert np.all(np.diff(probs[order]) >= -1e-15)


@given(hnp.arrays(np.float64, st.integers(1, 6), elements=moderate),
       st.floats(min_value=0.1, max_value=10.0), st.floats(min_value=-1e3, max_value=1e3))
def test_softmax_matches_formula_and_shift_invariance(q, tau, shift):
    w = np.exp((q - q.max()) / tau)
    np.testing.assert_allclose(Softmax(tau).probabilities(q), w / w.sum(), rtol=1e-12)
    np.testing.assert_allclose(Softmax(tau).probabilities(q + shift),
                               Softmax(tau).probabilities(q), rtol=1e-6, atol=1e-12)


@settings(max_examples=50)
@given(st.sampled_from(["sarsa", "q-learning", "expected-sarsa"]),
       st.floats(min_value=0.01, max_value=1.0), st.floats(min_value=0.0, max_value=1.0),
       st.lists(st.tuples(st.integers(0, 2), st.integers(0, 1), moderate,
                          st.integers(0, 2), st.integers(0, 1), st.booleans()),
                min_size=1, max_size=10))
def test_update_touches_only_q_s_a_and_moves_by_alpha_td(kind, alpha, gamma, transitions):
    agent = make_agent(kind, observation_space=spaces.Discrete(3),
                       action_space=spaces.Discrete(2), policy=EpsilonGreedy(0.2),
                       alpha=alpha, gamma=gamma)
    for s, a, r, s2, a2, term in transitions:
        before = agent.q_.copy()
        td = agent.update(s, a, r, s2, a2, terminated=term)
        changed = before != agent.q_
        changed[s, a] = False
        assert not changed.any()
        np.testing.assert_allclose(agent.q_[s, a], before[s, a] + alpha * td,
                                   rtol=1e-12, atol=1e-9)
        if term:
            np.testing.assert_allclose(td, r - before[s, a], rtol=1e-12, atol=1e-9)
