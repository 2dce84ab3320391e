"""Tabular agents: hand-computed updates, seeding, spaces, validation."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from greenloc.agents import (
    AGENT_KINDS,
    DEFAULT_INITIAL_Q00,
    EpsilonGreedy,
    ExpectedSarsaAgent,
    Greedy,
    QLearningAgent,
    SarsaAgent,
    Softmax,
    TabularAgent,
    make_agent,
)
from greenloc.errors import GreenlocError

ALPHA, GAMMA, EPS0 = 0.4, 0.9, 1e-6

# (s, a, r, s', a', terminated): a scripted episode over the 2x2 sensing MDP.
SCRIPT = [
    (0, 0, 1.0, 0, 0, False),   # s' = s, a' = a: the target must use Q before the update
    (0, 1, -1.0, 1, 0, False),
    (1, 0, 2.0, 0, 0, False),
    (0, 0, 0.0, 1, 1, False),   # SARSA bootstraps on Q(1,1)=0, Q-learning on max Q(1,:)
    (1, 1, 0.5, 0, 0, True),    # terminal: no bootstrap
]


def d(n: int) -> spaces.Discrete:
    return spaces.Discrete(n)


def run_script(agent: TabularAgent) -> list[tuple[float, list[list[float]]]]:
    out = []
    for s, a, r, s2, a2, term in SCRIPT:
        td = agent.update(s, a, r, s2, a2, terminated=term)
        out.append((td, agent.q_.tolist()))
    return out


def test_default_initial_q():
    agent = SarsaAgent(d(2), d(2))
    assert agent.q_.dtype == np.float64
    assert agent.q_.tolist() == [[1e-6, 0.0], [0.0, 0.0]]
    assert DEFAULT_INITIAL_Q00 == 1e-6
    # greedy first stays in S1: action A1 (index 0) in observation S1 (index 0)
    assert all(agent.act(0) == 0 for _ in range(50))


def test_sarsa_updates_by_hand():
    steps = run_script(SarsaAgent(d(2), d(2), alpha=ALPHA, gamma=GAMMA))
    # 1: td = 1 + 0.9*1e-6 - 1e-6 = 0.9999999;  Q00 = 1e-6 + 0.4*0.9999999 = 0.40000096
    td1 = 1 + GAMMA * EPS0 - EPS0
    q00 = EPS0 + ALPHA * td1
    assert td1 == pytest.approx(0.9999999, rel=1e-12)
    assert q00 == pytest.approx(0.40000096, rel=1e-12)
    # 2: td = -1 + 0.9*Q(1,0)=0 - Q(0,1)=0 = -1;  Q01 = -0.4
    # 3: td = 2 + 0.9*Q(0,0) - 0 = 2 + 0.9*0.40000096 = 2.360000864;  Q10 = 0.9440003456
    # 4: td = 0 + 0.9*Q(1,1)=0 - Q00 = -0.40000096;  Q00 = 0.40000096 - 0.160000384 = 0.240000576
    # 5: terminal, td = 0.5 - Q(1,1)=0 = 0.5;  Q11 = 0.2
    expected = [
        (0.9999999, [[0.40000096, 0.0], [0.0, 0.0]]),
        (-1.0, [[0.40000096, -0.4], [0.0, 0.0]]),
        (2.360000864, [[0.40000096, -0.4], [0.9440003456, 0.0]]),
        (-0.40000096, [[0.240000576, -0.4], [0.9440003456, 0.0]]),
        (0.5, [[0.240000576, -0.4], [0.9440003456, 0.2]]),
    ]
    for (td, q), (td_exp, q_exp) in zip(steps, expected, strict=True):
        assert td == pytest.approx(td_exp, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(q, q_exp, rtol=1e-12, atol=1e-15)


def test_q_learning_updates_by_hand():
    steps = run_script(QLearningAgent(d(2), d(2), alpha=ALPHA, gamma=GAMMA))
    # 1: max Q(0,:) = 1e-6, same as SARSA: Q00 = 0.40000096
    # 2: max Q(1,:) = 0: Q01 = -0.4
    # 3: max Q(0,:) = max(0.40000096, -0.4): Q10 = 0.4*(2 + 0.9*0.40000096) = 0.9440003456
    # 4: max Q(1,:) = 0.9440003456 (not Q(1,1)=0 as SARSA):
    #    td = 0.9*0.9440003456 - 0.40000096 = 0.84960031104 - 0.40000096 = 0.44959935104
    #    Q00 = 0.40000096 + 0.4*0.44959935104 = 0.579840700416
    # 5: terminal: Q11 = 0.2
    expected = [
        (0.9999999, [[0.40000096, 0.0], [0.0, 0.0]]),
        (-1.0, [[0.40000096, -0.4], [0.0, 0.0]]),
        (2.360000864, [[0.40000096, -0.4], [0.9440003456, 0.0]]),
        (0.44959935104, [[0.579840700416, -0.4], [0.9440003456, 0.0]]),
        (0.5, [[0.579840700416, -0.4], [0.9440003456, 0.2]]),
    ]
    for (td, q), (td_exp, q_exp) in zip(steps, expected, strict=True):
        assert td == pytest.approx(td_exp, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(q, q_exp, rtol=1e-12, atol=1e-15)


def test_expected_sarsa_updates_by_hand():
    agent = ExpectedSarsaAgent(d(2), d(2), policy=EpsilonGreedy(0.1), alpha=ALPHA, gamma=GAMMA)
    steps = run_script(agent)
    # pi(greedy) = 0.9, pi(other) = 0.1; a tie gives 0.5 / 0.5.
    # 1: E = 0.9*1e-6 + 0.1*0 = 9e-7; td = 1 + 0.9*9e-7 - 1e-6 = 0.99999981
    #    Q00 = 1e-6 + 0.4*0.99999981 = 0.400000924
    # 2: Q(1,:) = [0, 0] tie: E = 0; td = -1; Q01 = -0.4
    # 3: E = 0.9*0.400000924 + 0.1*(-0.4) = 0.3200008316
    #    td = 2 + 0.9*0.3200008316 = 2.28800074844; Q10 = 0.915200299376
    # 4: E = 0.9*0.915200299376 + 0.1*0 = 0.8236802694384
    #    td = 0.9*0.8236802694384 - 0.400000924 = 0.34131131849456
    #    Q00 = 0.400000924 + 0.4*0.34131131849456 = 0.536525451397824
    # 5: terminal: Q11 = 0.2
    expected = [
        (0.99999981, [[0.400000924, 0.0], [0.0, 0.0]]),
        (-1.0, [[0.400000924, -0.4], [0.0, 0.0]]),
        (2.28800074844, [[0.400000924, -0.4], [0.915200299376, 0.0]]),
        (0.34131131849456, [[0.536525451397824, -0.4], [0.915200299376, 0.0]]),
        (0.5, [[0.536525451397824, -0.4], [0.915200299376, 0.2]]),
    ]
    for (td, q), (td_exp, q_exp) in zip(steps, expected, strict=True):
        assert td == pytest.approx(td_exp, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(q, q_exp, rtol=1e-12, atol=1e-15)


def test_expected_sarsa_softmax_bootstrap():
    q0 = [[1.0, 3.0], [0.0, 2.0]]
    agent = ExpectedSarsaAgent(d(2), d(2), policy=Softmax(tau=2.0), initial_q=q0,
                               alpha=0.5, gamma=0.8)
    w = np.exp(np.array([0.0, 2.0]) / 2.0)
    expectation = (w / w.sum()) @ np.array([0.0, 2.0])
    td = agent.update(0, 0, 1.0, 1, None)
    assert td == pytest.approx(1.0 + 0.8 * expectation - 1.0, rel=1e-12)
    assert agent.q_[0, 0] == pytest.approx(1.0 + 0.5 * td, rel=1e-12)


def test_expected_sarsa_with_greedy_equals_q_learning():
    a = ExpectedSarsaAgent(d(3), d(3), policy=Greedy(), seed=1)
    b = QLearningAgent(d(3), d(3), seed=1)
    rng = np.random.default_rng(5)
    for _ in range(200):
        s, act, s2 = (int(x) for x in rng.integers(3, size=3))
        r = float(rng.normal())
        assert a.update(s, act, r, s2, None) == pytest.approx(b.update(s, act, r, s2, None))
    np.testing.assert_allclose(a.q_, b.q_)


def test_terminated_drops_bootstrap_for_every_kind():
    q0 = [[5.0, 7.0], [11.0, 13.0]]
    for kind in AGENT_KINDS:
        agent = make_agent(kind, observation_space=d(2), action_space=d(2),
                           initial_q=q0, alpha=1.0, gamma=1.0)
        td = agent.update(0, 1, 2.0, 1, 1, terminated=True)
        assert td == 2.0 - 7.0
        assert agent.q_[0, 1] == 2.0   # alpha = 1: Q becomes the target
        assert agent.q_[1].tolist() == [11.0, 13.0]


def test_sarsa_uses_next_action_not_max():
    agent = SarsaAgent(d(2), d(2), initial_q=[[0.0, 0.0], [1.0, 10.0]], alpha=1.0, gamma=0.5)
    assert agent.update(0, 0, 0.0, 1, 0) == 0.5    # 0.5 * Q(1,0), not 0.5 * 10
    assert agent.q_[0, 0] == 0.5


def test_sarsa_requires_next_action_unless_terminal():
    agent = SarsaAgent(d(2), d(2))
    with pytest.raises(GreenlocError, match="next_action"):
        agent.update(0, 0, 1.0, 1, None)
    agent.update(0, 0, 1.0, 1, None, terminated=True)


def test_numpy_integer_observations_from_gymnasium():
    obs_space, act_space = spaces.Discrete(4, seed=3), spaces.Discrete(3, seed=4)
    agent = SarsaAgent(obs_space, act_space, policy=EpsilonGreedy(0.3), seed=0)
    assert agent.q_.shape == (4, 3)
    for _ in range(100):
        s, s2 = obs_space.sample(), obs_space.sample()
        assert isinstance(s, np.integer)
        a = agent.act(s)
        assert act_space.contains(a) and isinstance(a, int)
        agent.update(s, a, 1.0, s2, act_space.sample())
    assert np.isfinite(agent.q_).all()


def test_same_seed_same_actions():
    def actions(seed: int) -> list[int]:
        agent = QLearningAgent(d(3), d(4), policy=EpsilonGreedy(0.5), seed=seed)
        out = []
        for t in range(300):
            s = t % 3
            a = agent.act(s)
            agent.update(s, a, float(a == 2), (t + 1) % 3, None)
            out.append(a)
        return out

    assert actions(42) == actions(42)
    assert actions(42) != actions(43)


def test_generator_seed_is_used_as_is():
    rng = np.random.default_rng(0)
    agent = SarsaAgent(d(1), d(3), policy=Softmax(), seed=rng)
    assert agent.rng is rng


def test_initial_q_override_and_reset():
    q0 = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    agent = SarsaAgent(d(3), d(2), initial_q=q0)
    q0[0, 0] = 99.0                    # the agent holds a copy
    assert agent.q_[0, 0] == 1.0
    agent.update(0, 0, 10.0, 1, 1)
    assert agent.q_[0, 0] != 1.0
    agent.reset_q()
    assert agent.q_.tolist() == [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
    assert agent.q_ is not agent.initial_q_
    with pytest.raises(ValueError):
        agent.initial_q_[0, 0] = 0.0   # read-only


def test_pickle_roundtrip_preserves_q_and_rng():
    agent = SarsaAgent(d(2), d(2), policy=EpsilonGreedy(0.4), seed=7)
    agent.update(0, 0, 1.0, 1, 1)
    clone = pickle.loads(pickle.dumps(agent))
    assert type(clone) is SarsaAgent
    np.testing.assert_array_equal(clone.q_, agent.q_)
    assert clone.policy == agent.policy
    assert [clone.act(0) for _ in range(50)] == [agent.act(0) for _ in range(50)]
    clone.reset_q()
    assert clone.q_.tolist() == [[1e-6, 0.0], [0.0, 0.0]]


def test_make_agent_kinds_and_policy_names():
    kinds = {"sarsa": SarsaAgent, "q-learning": QLearningAgent,
             "expected-sarsa": ExpectedSarsaAgent}
    assert set(AGENT_KINDS) == set(kinds)
    for kind, cls in kinds.items():
        agent = make_agent(kind, observation_space=d(2), action_space=d(2), seed=0)
        assert type(agent) is cls and agent.kind == kind
        assert isinstance(agent.policy, Greedy)
    agent = make_agent("Q_Learning", observation_space=d(2), action_space=d(2),
                       policy="softmax", alpha=0.2, gamma=0.5)
    assert isinstance(agent, QLearningAgent) and agent.policy == Softmax(1.0)
    assert (agent.alpha, agent.gamma) == (0.2, 0.5)
    assert make_agent(observation_space=d(2), action_space=d(2)).kind == "sarsa"
    positional = make_agent("expected-sarsa", d(3), d(2), EpsilonGreedy(0.2), 0.3, 0.7, 5)
    assert isinstance(positional, ExpectedSarsaAgent)
    assert (positional.policy, positional.alpha, positional.gamma) == (EpsilonGreedy(0.2), 0.3, 0.7)
    assert positional.q_.shape == (3, 2)
    assert "SarsaAgent(" in repr(make_agent(observation_space=d(2), action_space=d(2)))


def test_action_probabilities():
    agent = SarsaAgent(d(2), d(2), policy=EpsilonGreedy(0.25))
    np.testing.assert_allclose(agent.action_probabilities(0), [0.75, 0.25])
    np.testing.assert_allclose(agent.action_probabilities(1), [0.5, 0.5])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"observation_space": spaces.Box(0, 1, (1,))}, "Discrete"),
        ({"action_space": 2}, "Discrete"),
        ({"observation_space": spaces.Discrete(3, start=1)}, "start at 0"),
        ({"action_space": spaces.MultiDiscrete([2, 2])}, "Discrete"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.5}, "alpha"),
        ({"alpha": float("nan")}, "alpha"),
        ({"alpha": "0.4"}, "alpha"),
        ({"gamma": -0.1}, "gamma"),
        ({"gamma": 1.01}, "gamma"),
        ({"gamma": True}, "gamma"),
        ({"initial_q": np.zeros((2, 3))}, "shape"),
        ({"initial_q": [[0.0, np.nan], [0.0, 0.0]]}, "finite"),
        ({"initial_q": [["a", "b"], ["c", "d"]]}, "initial_q"),
        ({"policy": "greedy"}, "Policy"),
        ({"policy": lambda q: 0}, "Policy"),
        ({"seed": -1}, "seed"),
        ({"seed": "abc"}, "seed"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    args = {"observation_space": d(2), "action_space": d(2)} | kwargs
    with pytest.raises(GreenlocError, match=match):
        SarsaAgent(**args)


def test_base_class_and_unknown_kind():
    with pytest.raises(GreenlocError, match="abstract"):
        TabularAgent(d(2), d(2))
    with pytest.raises(GreenlocError, match="sarsa, q-learning, expected-sarsa"):
        make_agent("dqn", observation_space=d(2), action_space=d(2))
    with pytest.raises(GreenlocError, match="observation_space and action_space"):
        make_agent("sarsa")
    with pytest.raises(GreenlocError, match="valid policies"):
        make_agent("sarsa", observation_space=d(2), action_space=d(2), policy="ucb")


@pytest.mark.parametrize(
    "args, match",
    [
        ((2, 0, 1.0, 0, 0), "observation"),
        ((-1, 0, 1.0, 0, 0), "observation"),
        ((0, 2, 1.0, 0, 0), "action"),
        ((0, 0, 1.0, 5, 0), "next_observation"),
        ((0, 0, 1.0, 0, 3), "next_action"),
        ((0.0, 0, 1.0, 0, 0), "observation"),
        ((True, 0, 1.0, 0, 0), "observation"),
        ((0, 0, float("inf"), 0, 0), "reward"),
        ((0, 0, None, 0, 0), "reward"),
    ],
)
def test_bad_update_arguments(args, match):
    agent = SarsaAgent(d(2), d(2))
    before = agent.q_.copy()
    with pytest.raises(GreenlocError, match=match):
        agent.update(*args)
    np.testing.assert_array_equal(agent.q_, before)   # nothing half-applied


def test_update_that_overflows_is_refused():
    agent = SarsaAgent(d(2), d(2), alpha=1.0, gamma=1.0, initial_q=[[1e308, 0.0], [0.0, 0.0]])
    before = agent.q_.copy()
    with pytest.raises(GreenlocError, match="overflowed"):
        agent.update(0, 0, 1e308, 0, 0)
    np.testing.assert_array_equal(agent.q_, before)   # the table stays finite


@pytest.mark.parametrize("policy", [Greedy(), EpsilonGreedy(0.3), Softmax(0.7)])
def test_act_picks_what_the_policy_picks_on_the_row(policy):
    """The agent hands its own (valid) row to the policy unchecked: the same draws and
    actions as the policy's checked select on that row, ties included."""
    agent = SarsaAgent(d(2), d(3), policy=policy, seed=5,
                       initial_q=[[0.5, 0.5, -1.0], [2.0, 1.0, 2.0]])
    rng = np.random.default_rng(5)
    for step in range(300):
        s = step % 2
        assert agent.act(s) == policy.select(agent.q_[s].tolist(), rng)
        np.testing.assert_array_equal(agent.action_probabilities(s),
                                      policy.probabilities(agent.q_[s].tolist()))


def test_bad_act_observation():
    agent = SarsaAgent(d(2), d(2))
    for bad in (2, -1, 1.5, "0", None):
        with pytest.raises(GreenlocError, match="observation"):
            agent.act(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", AGENT_KINDS)
def test_learns_deterministic_frozen_lake(kind):
    env = gym.make("FrozenLake-v1", is_slippery=False)
    agent = make_agent(kind, observation_space=env.observation_space,
                       action_space=env.action_space, policy=EpsilonGreedy(0.1), seed=0)
    for episode in range(500):
        obs, _ = env.reset(seed=episode)
        action = agent.act(obs)
        done = False
        while not done:
            next_obs, reward, terminated, truncated, _ = env.step(action)
            next_action = agent.act(next_obs)
            agent.update(obs, action, reward, next_obs, next_action, terminated=terminated)
            obs, action = next_obs, next_action
            done = terminated or truncated
    greedy = make_agent(kind, observation_space=env.observation_space,
                        action_space=env.action_space, initial_q=agent.q_, seed=0)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(greedy.act(obs))
        total += float(reward)
        done = terminated or truncated
    assert total == 1.0
    env.close()
