"""Who decides the next mode: a learning agent or a fixed reference policy.

:class:`ControllerSettings` is what a config or a deployment's ``[controller]``
table says (the policy and the agent's parameters); :meth:`ControllerSettings.make_controller`
builds the :class:`Controller` every driver uses: the Gymnasium loop of the
studies, ``greenloc run`` and the live service. A :class:`DutyCycle` is the learned
controller's peer in the studies: a timer that turns the oracles on in a fixed share
of the plays (:func:`duty_cycle_controller`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any

from greenloc.agents import (
    AGENT_KINDS,
    DEFAULT_ALPHA,
    DEFAULT_GAMMA,
    POLICY_NAMES,
    EpsilonGreedy,
    Softmax,
    TabularAgent,
    make_agent,
    make_policy,
)
from greenloc.controller.mdp import A1, A2, mode_space
from greenloc.errors import GreenlocError
from greenloc.seeding import AGENT_STREAM, Seed, child_rng
from greenloc.settings import Interval, Key, OneOf, settings

LEARNING_POLICIES = POLICY_NAMES
"""Policies of a learning agent."""
FIXED_POLICIES = {"always-on": A1, "always-off": A2}
"""Reference controllers: oracles always on (every play in S1) or always off."""
POLICIES = (*LEARNING_POLICIES, *FIXED_POLICIES)
DEFAULT_POLICY = "epsilon-greedy"
"""The policy when none is named (the paper's recommendation: it keeps using the
oracles a little)."""


def check_policy(policy: str) -> str:
    """``policy`` if the controller knows it, else a :class:`GreenlocError`."""
    if policy not in POLICIES:
        raise GreenlocError(f"unknown policy {policy!r}; choose one of {', '.join(POLICIES)}")
    return policy


@dataclass(frozen=True)
class DutyCycle:
    """A timer: the oracles on in ``on_plays`` of every ``every_plays`` plays, evenly spread.

    Play ``t`` (counted from 1: play 0 is in ``s_0``, the environment's S1) is in S1
    when ``floor((t - 1 + offset + 1) m / n) > floor((t - 1 + offset) m / n)`` with
    ``m = on_plays`` and ``n = every_plays``: any ``n`` consecutive plays hold exactly
    ``m`` in S1, spaced ``floor(n / m)`` or ``ceil(n / m)`` apart. ``m = 1`` is "one play
    in ``n``"; ``m = 0`` never turns the oracles on, ``m = n`` always. ``offset`` (in
    ``[0, n)``) is the timer's phase.
    """

    on_plays: int
    every_plays: int
    offset: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.every_plays, int) and self.every_plays >= 1):
            raise GreenlocError(f"a duty cycle's every_plays must be an int >= 1, got "
                                f"{self.every_plays!r}")
        if not (isinstance(self.on_plays, int) and 0 <= self.on_plays <= self.every_plays):
            raise GreenlocError(f"a duty cycle's on_plays must be an int in [0, every_plays="
                                f"{self.every_plays}], got {self.on_plays!r}")
        if not (isinstance(self.offset, int) and 0 <= self.offset < self.every_plays):
            raise GreenlocError(f"a duty cycle's offset must be an int in [0, "
                                f"{self.every_plays}), got {self.offset!r}")

    @property
    def share(self) -> float:
        """The share of the plays in S1, ``on_plays / every_plays``."""
        return self.on_plays / self.every_plays

    def mode_of(self, play: int) -> int:
        """The action that puts play ``play`` (>= 1) in its mode: A1 (oracles on) or A2."""
        if play < 1:
            raise GreenlocError(f"a duty cycle decides plays 1, 2, ...; got play {play}")
        i = play - 1 + self.offset
        m, n = self.on_plays, self.every_plays
        return A1 if (i + 1) * m // n > i * m // n else A2


def duty_cycle_controller(on_plays: int, every_plays: int, seed: Seed) -> Controller:
    """A :class:`DutyCycle` controller with ``on_plays`` of ``every_plays`` plays in S1 and
    its phase (``offset``) drawn uniformly from ``child_rng(seed, AGENT_STREAM)``.

    A common divisor of ``on_plays`` and ``every_plays`` is taken out first (3 of 12 is
    one play in 4), so the phase is drawn over one period of the timer.
    """
    if every_plays >= 1 and 0 <= on_plays <= every_plays:
        g = math.gcd(on_plays, every_plays)
        on_plays, every_plays = on_plays // g, every_plays // g
    offset = int(child_rng(seed, AGENT_STREAM).integers(max(every_plays, 1)))
    return Controller(None, timer=DutyCycle(on_plays, every_plays, offset))


@dataclass
class Controller:
    """Chooses the action at each play's end: an agent that learns, a fixed action or a
    timer.

    Attributes
    ----------
    agent : TabularAgent or None
        The learning agent (None for a fixed policy or a timer).
    fixed_action : int or None
        The action of a fixed policy.
    timer : DutyCycle or None
        The duty cycle of a timer: it acts on the play count, never on the reward.
    """

    agent: TabularAgent | None
    fixed_action: int | None = None
    timer: DutyCycle | None = None
    _next_play: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        given = sum(x is not None for x in (self.agent, self.fixed_action, self.timer))
        if given != 1:
            raise GreenlocError("a controller has exactly one of an agent, a fixed action "
                                "and a timer")

    def first_action(self, state: int) -> int:
        """``a_0``, chosen in ``s_0`` (a timer: the mode of play 1)."""
        if self.timer is not None:
            self._next_play = 1
            return self.timer.mode_of(1)
        if self.agent is None:
            return int(self.fixed_action)  # type: ignore[arg-type]
        return self.agent.act(state)

    def next_action(self, state: int, action: int, reward: float, next_state: int) -> int:
        """``a_{t+1}`` in ``s_{t+1}``, after learning ``Q(s_t, a_t)`` from the reward (an
        agent picks, then updates; a fixed policy repeats its action; a timer gives the
        mode of the play after next)."""
        if self.timer is not None:
            if self._next_play < 1:
                raise GreenlocError("a timer's first action comes first (first_action)")
            self._next_play += 1
            return self.timer.mode_of(self._next_play)
        if self.agent is None:
            return action
        next_action = self.agent.act(next_state)
        self.agent.update(state, action, reward, next_state, next_action, terminated=False)
        return next_action


@dataclass(frozen=True)
class KnownPolicy(OneOf):
    """A policy the controller knows, refused as :func:`check_policy` refuses it."""

    choices: tuple[str, ...] = POLICIES

    def refused(self, name: str, value: Any, integer: bool) -> str:
        """``unknown policy 'x'; choose one of ...``."""
        return f"unknown policy {value!r}; choose one of {', '.join(self.choices)}"


@settings
class ControllerSettings:
    """The controller a config or a ``[controller]`` table asks for.

    Every default is the paper's, taken from the component that owns it (the
    agents, the policies); every range and doc is the field's :class:`Key`.
    """

    policy: Annotated[str, Key(str, KnownPolicy(), "the controller's policy")] = \
        DEFAULT_POLICY
    seed: Annotated[int, Key(int, Interval(0, 10**18), "seed of the controller's "
                                                       "exploration")] = 0
    agent: Annotated[str, Key(str, OneOf(AGENT_KINDS), "learning rule")] = AGENT_KINDS[0]
    alpha: Annotated[float, Key(float, Interval(0.0, 1.0, low_open=True),
                                "learning rate")] = DEFAULT_ALPHA
    gamma: Annotated[float, Key(float, Interval(0.0, 1.0), "discount factor")] = \
        DEFAULT_GAMMA
    epsilon: Annotated[float, Key(float, Interval(0.0, 1.0),
                                  "exploration of epsilon-greedy")] = EpsilonGreedy.epsilon
    tau: Annotated[float, Key(float, Interval(0.0, 1e6, low_open=True),
                              "softmax temperature")] = Softmax.tau

    def make_controller(self, seed: Seed | None = None) -> Controller:
        """A fresh controller; the agent's exploration is seeded by
        ``child_rng(seed, AGENT_STREAM)`` (``seed`` defaults to :attr:`seed`), so the
        same seed gives the same decisions in every driver."""
        if self.policy in FIXED_POLICIES:
            return Controller(None, FIXED_POLICIES[self.policy])
        params: dict[str, float] = {}
        if self.policy == "epsilon-greedy":
            params["epsilon"] = self.epsilon
        elif self.policy == "softmax":
            params["tau"] = self.tau
        rng = child_rng(self.seed if seed is None else seed, AGENT_STREAM)
        agent = make_agent(self.agent, mode_space(), mode_space(),
                           policy=make_policy(self.policy, **params), alpha=self.alpha,
                           gamma=self.gamma, seed=rng)
        return Controller(agent)
