"""Tabular temporal-difference agents for Discrete Gymnasium spaces.

All agents keep a table ``q_`` of shape ``(n_observations, n_actions)`` and
apply the same one-step update

    Q(s, a) <- Q(s, a) + alpha * (target - Q(s, a))

differing only in the bootstrap term of ``target = r + gamma * B(s', a')``:

* :class:`SarsaAgent`: ``B = Q(s', a')`` (on-policy, the paper's rule);
* :class:`QLearningAgent`: ``B = max_b Q(s', b)`` (what the authors' code did);
* :class:`ExpectedSarsaAgent`: ``B = sum_b pi(b | s') Q(s', b)`` with ``pi`` the
  agent's policy.

With ``terminated=True`` the bootstrap term is 0. The agents never step an
environment themselves: the caller runs the loop and hands them transitions.
"""

from __future__ import annotations

import math
import operator
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from greenloc.agents.policies import Greedy, Policy, check_real, make_policy
from greenloc.errors import GreenlocError

FloatArray = NDArray[np.float64]

__all__ = [
    "AGENT_KINDS",
    "DEFAULT_ALPHA",
    "DEFAULT_GAMMA",
    "DEFAULT_INITIAL_Q00",
    "ExpectedSarsaAgent",
    "QLearningAgent",
    "SarsaAgent",
    "TabularAgent",
    "make_agent",
]

#: Default initial value of ``Q(0, 0)``; every other entry starts at 0. In the
#: sensing MDP observation 0 is S1 and action 0 is A1 (stay in S1): the tiny
#: positive value makes a greedy agent first stay in S1 (from the authors' code).
DEFAULT_INITIAL_Q00 = 1e-6

DEFAULT_ALPHA = 0.4
"""Default learning rate (the paper's value)."""
DEFAULT_GAMMA = 0.9
"""Default discount factor (the paper's value)."""


def _check_space(name: str, space: object) -> int:
    """Number of elements of a Discrete space starting at 0."""
    if not isinstance(space, spaces.Discrete):
        raise GreenlocError(
            f"{name} must be a gymnasium.spaces.Discrete (e.g. Discrete(2)), "
            f"got {type(space).__name__}"
        )
    if int(space.start) != 0:
        raise GreenlocError(
            f"{name} must start at 0 (tabular agents index Q by the raw value), got "
            f"Discrete(n={int(space.n)}, start={int(space.start)}); pass Discrete({int(space.n)})"
        )
    return int(space.n)


def _check_index(name: str, value: object, n: int) -> int:
    """An integer index in ``range(n)`` (Python or NumPy integer, not bool)."""
    if isinstance(value, bool | np.bool_):
        raise GreenlocError(f"{name} must be an integer in [0, {n}), got {value!r}")
    try:
        index = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise GreenlocError(f"{name} must be an integer in [0, {n}), got {value!r}") from None
    if not 0 <= index < n:
        raise GreenlocError(f"{name} must be in [0, {n}), got {index}")
    return index


class TabularAgent:
    """Base class of the tabular TD agents (use a subclass or :func:`make_agent`).

    Parameters
    ----------
    observation_space : gymnasium.spaces.Discrete
        Observations ``0 .. n_observations - 1`` (``start`` must be 0).
    action_space : gymnasium.spaces.Discrete
        Actions ``0 .. n_actions - 1`` (``start`` must be 0).
    policy : Policy, optional
        Action-selection policy; default :class:`~greenloc.agents.policies.Greedy`.
    alpha : float, default 0.4
        Learning rate, ``0 < alpha <= 1``.
    gamma : float, default 0.9
        Discount factor, ``0 <= gamma <= 1``.
    initial_q : array_like of shape (n_observations, n_actions), optional
        Finite initial Q table. Default: zeros with ``Q[0, 0] = 1e-6``
        (:data:`DEFAULT_INITIAL_Q00`).
    seed : int, numpy.random.Generator or None
        Seed of the agent's own generator, ``numpy.random.default_rng(seed)``.
        A Generator is used as is (shared with the caller, not copied).

    Attributes
    ----------
    q_ : ndarray of shape (n_observations, n_actions)
        The current Q table (float64).
    initial_q_ : ndarray of shape (n_observations, n_actions)
        A read-only copy of the initial Q table, restored by :meth:`reset_q`.
    rng : numpy.random.Generator
        The generator used by :meth:`act`.
    """

    kind: ClassVar[str] = ""

    q_: FloatArray
    initial_q_: FloatArray

    def __init__(self, observation_space: spaces.Space[Any], action_space: spaces.Space[Any],
                 policy: Policy | None = None, alpha: float = DEFAULT_ALPHA,
                 gamma: float = DEFAULT_GAMMA,
                 initial_q: ArrayLike | None = None,
                 seed: int | np.random.Generator | None = None) -> None:
        if type(self) is TabularAgent:
            raise GreenlocError(
                "TabularAgent is abstract; use SarsaAgent, QLearningAgent, "
                "ExpectedSarsaAgent or make_agent(kind)"
            )
        self.observation_space = observation_space
        self.action_space = action_space
        self.n_observations = _check_space("observation_space", observation_space)
        self.n_actions = _check_space("action_space", action_space)

        if policy is None:
            policy = Greedy()
        if not isinstance(policy, Policy):
            raise GreenlocError(
                "policy must be a greenloc.agents.Policy such as Greedy(), "
                f"EpsilonGreedy(0.1) or Softmax(1.0), got {policy!r}"
            )
        self.policy = policy

        alpha_f = check_real("alpha", alpha)
        if not 0.0 < alpha_f <= 1.0:
            raise GreenlocError(f"alpha must be in (0, 1], got {alpha!r}")
        gamma_f = check_real("gamma", gamma)
        if not 0.0 <= gamma_f <= 1.0:
            raise GreenlocError(f"gamma must be in [0, 1], got {gamma!r}")
        self.alpha = alpha_f
        self.gamma = gamma_f

        shape = (self.n_observations, self.n_actions)
        if initial_q is None:
            q0 = np.zeros(shape)
            q0[0, 0] = DEFAULT_INITIAL_Q00
        else:
            try:
                q0 = np.array(initial_q, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise GreenlocError(f"initial_q must be an array of numbers: {exc}") from exc
            if q0.shape != shape:
                raise GreenlocError(
                    f"initial_q must have shape (n_observations, n_actions) = {shape}, "
                    f"got {q0.shape}"
                )
            if not np.isfinite(q0).all():
                raise GreenlocError("initial_q must be finite (no NaN or infinity)")
        q0.setflags(write=False)
        self.initial_q_ = q0

        try:
            self.rng = np.random.default_rng(seed)
        except (TypeError, ValueError) as exc:
            raise GreenlocError(
                f"seed must be a non-negative int, a numpy Generator or None, got {seed!r}"
            ) from exc
        self.reset_q()

    # ------------------------------------------------------------------ acting
    def reset_q(self) -> None:
        """Restore ``q_`` to the initial Q table (the generator is left alone)."""
        self.q_ = self.initial_q_.copy()

    def action_probabilities(self, observation: int) -> FloatArray:
        """The policy's action distribution in ``observation``."""
        s = _check_index("observation", observation, self.n_observations)
        return self.policy._probabilities(self.q_[s])

    def act(self, observation: int) -> int:
        """Choose an action for ``observation`` with the policy and the agent's generator."""
        s = _check_index("observation", observation, self.n_observations)
        return self.policy._select(self.q_[s], self.rng)

    # ---------------------------------------------------------------- learning
    def update(self, observation: int, action: int, reward: float, next_observation: int,
               next_action: int | None = None, terminated: bool = False) -> float:
        """Apply one TD update to ``Q(observation, action)`` and return the TD error.

        ``td = reward + gamma * B(next_observation, next_action) - Q(s, a)`` with
        the subclass's bootstrap ``B`` (0 when ``terminated``), computed from the
        table before the update; then ``Q(s, a) += alpha * td``.
        ``next_action`` is required by SARSA (unless ``terminated``) and ignored
        by the other agents.
        """
        s = _check_index("observation", observation, self.n_observations)
        a = _check_index("action", action, self.n_actions)
        r = check_real("reward", reward)
        s_next = _check_index("next_observation", next_observation, self.n_observations)
        a_next = (None if next_action is None
                  else _check_index("next_action", next_action, self.n_actions))
        bootstrap = 0.0 if terminated else self._bootstrap(s_next, a_next)
        q = float(self.q_[s, a])
        td = r + self.gamma * bootstrap - q
        learned = q + self.alpha * td
        if not math.isfinite(learned):
            raise GreenlocError(f"the TD update of Q({s}, {a}) overflowed to {learned} "
                                f"(reward {r!r}): scale the rewards down")
        self.q_[s, a] = learned
        return td

    def _bootstrap(self, next_observation: int, next_action: int | None) -> float:
        raise NotImplementedError

    # ------------------------------------------------------------------ misc
    def get_state(self) -> dict[str, Any]:
        """The learned state as plain data: the Q table and the generator's state.

        :meth:`set_state` restores it exactly, so that an agent saved after a
        play and restored acts and learns as the original would have.
        """
        return {"kind": self.kind, "policy": {"name": self.policy.name,
                                              **self.policy.params()},
                "alpha": self.alpha, "gamma": self.gamma,
                "initial_q": self.initial_q_.tolist(), "q": self.q_.tolist(),
                "rng": self.rng.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state` (same kind and shape)."""
        if state.get("kind") != self.kind:
            raise GreenlocError(
                f"agent state is of kind {state.get('kind')!r}, this agent is {self.kind!r}")
        q = np.array(state["q"], dtype=np.float64)
        if q.shape != self.q_.shape or not np.isfinite(q).all():
            raise GreenlocError(
                f"agent state holds a Q table of shape {q.shape}, expected {self.q_.shape}")
        try:
            self.rng.bit_generator.state = state["rng"]
        except (TypeError, ValueError, KeyError) as exc:
            raise GreenlocError(f"agent state holds a bad generator state: {exc}") from None
        self.q_ = q

    @classmethod
    def from_state(cls, state: dict[str, Any],
                   observation_space: spaces.Space[Any] | None = None,
                   action_space: spaces.Space[Any] | None = None) -> TabularAgent:
        """Rebuild the agent a :meth:`get_state` describes (any kind).

        The spaces default to ``Discrete`` spaces of the Q table's shape.
        """
        try:
            if observation_space is None or action_space is None:
                n_obs, n_act = np.array(state["initial_q"], dtype=np.float64).shape
                observation_space = observation_space or spaces.Discrete(n_obs)
                action_space = action_space or spaces.Discrete(n_act)
            params = dict(state["policy"])
            policy = make_policy(params.pop("name"), **params)
            agent = make_agent(state["kind"], observation_space, action_space, policy=policy,
                               alpha=state["alpha"], gamma=state["gamma"],
                               initial_q=state["initial_q"])
        except (KeyError, TypeError, ValueError) as exc:
            raise GreenlocError(f"agent state lacks or mangles a field: {exc}") from None
        agent.set_state(state)
        return agent

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(n_observations={self.n_observations}, "
                f"n_actions={self.n_actions}, policy={self.policy!r}, "
                f"alpha={self.alpha!r}, gamma={self.gamma!r})")


class SarsaAgent(TabularAgent):
    """SARSA: ``target = r + gamma * Q(s', a')`` with ``a'`` the action actually taken next."""

    kind: ClassVar[str] = "sarsa"

    def _bootstrap(self, next_observation: int, next_action: int | None) -> float:
        if next_action is None:
            raise GreenlocError(
                "SARSA needs next_action (the action chosen in next_observation) "
                "unless terminated=True"
            )
        return float(self.q_[next_observation, next_action])


class QLearningAgent(TabularAgent):
    """Q-learning: ``target = r + gamma * max_b Q(s', b)``; ``next_action`` is ignored."""

    kind: ClassVar[str] = "q-learning"

    def _bootstrap(self, next_observation: int, next_action: int | None) -> float:
        return float(self.q_[next_observation].max())


class ExpectedSarsaAgent(TabularAgent):
    """Expected SARSA: ``target = r + gamma * sum_b pi(b|s') Q(s', b)``, ``pi`` = the policy.

    ``next_action`` is ignored. With a :class:`Greedy` policy this equals Q-learning.
    """

    kind: ClassVar[str] = "expected-sarsa"

    def _bootstrap(self, next_observation: int, next_action: int | None) -> float:
        row = self.q_[next_observation]
        return float(self.policy._probabilities(row) @ row)


_AGENTS: dict[str, type[TabularAgent]] = {
    SarsaAgent.kind: SarsaAgent,
    QLearningAgent.kind: QLearningAgent,
    ExpectedSarsaAgent.kind: ExpectedSarsaAgent,
}

#: The kinds accepted by :func:`make_agent`.
AGENT_KINDS: tuple[str, ...] = tuple(_AGENTS)


def make_agent(kind: str = "sarsa", observation_space: spaces.Space[Any] | None = None,
               action_space: spaces.Space[Any] | None = None,
               policy: Policy | str | None = None, alpha: float = DEFAULT_ALPHA,
               gamma: float = DEFAULT_GAMMA,
               seed: int | np.random.Generator | None = None, *,
               initial_q: ArrayLike | None = None) -> TabularAgent:
    """Build an agent by kind: ``"sarsa"``, ``"q-learning"`` or ``"expected-sarsa"``.

    ``kind`` is case-insensitive and underscores are read as hyphens. Both spaces
    are required (Discrete, starting at 0). ``policy`` may be a :class:`Policy`, a
    policy name for :func:`make_policy` with default parameters, or None (greedy).
    The other arguments are those of :class:`TabularAgent`.
    """
    if not isinstance(kind, str):
        raise GreenlocError(f"agent kind must be a string, one of {list(AGENT_KINDS)}")
    key = kind.strip().lower().replace("_", "-")
    try:
        cls = _AGENTS[key]
    except KeyError:
        raise GreenlocError(
            f"unknown agent kind {kind!r}; valid kinds are {', '.join(AGENT_KINDS)}"
        ) from None
    if observation_space is None or action_space is None:
        raise GreenlocError(
            "make_agent needs observation_space and action_space, e.g. "
            "make_agent('sarsa', env.observation_space, env.action_space)"
        )
    if isinstance(policy, str):
        policy = make_policy(policy)
    return cls(observation_space, action_space, policy=policy, alpha=alpha, gamma=gamma,
               initial_q=initial_q, seed=seed)
