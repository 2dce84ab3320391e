"""The sensing MDP of the paper as a Gymnasium environment: a thin MDP over
(adaptive localiser, play source).

Mapping of Algorithm 1 onto ``reset``/``step`` (t = play index, 0-based):

* ``reset()`` restarts the localiser from its initial copy (the Reinforced model
  is the starting model again, ``e(-1) = +inf``) and returns the observation
  ``s_0 = S1`` (the system starts in enhanced sensing). No play is processed.
* ``step(a_t)`` hands play ``t`` to the localiser in the current mode ``s_t``
  (:meth:`greenloc.localiser.AdaptiveLocaliser.process`: RSS-only inference; in
  S1 also the oracle-fused inference, ``e(t)`` and the update; in S2
  ``e(t) = e(t-1)``), with the play's corrections (``Play.corrected_states``) as
  their own input: they win over the cameras in S1 and are learned alone in S2.
  It returns the observation ``s_{t+1} = a_t`` and the reward
  ``r(s_t, a_t) + B_t`` with ``B_t = +1`` if ``e(t) < e(t-1)`` else ``-1``: one
  :func:`greenloc.controller.sensing_step`, the step every driver takes.

A SARSA agent then picks ``a_{t+1}`` from ``s_{t+1}`` and updates
``Q(s_t, a_t)`` with that reward: exactly the loop of Algorithm 1. The MDP has no
terminal state: an episode ends by truncation, when the play budget or a finite
stream runs out. The environment knows no ground truth: scoring against it is the
experiments' business (:mod:`greenloc.experiments.evaluation`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from greenloc.controller import A1, A2, MODE_NAMES, S1, mode_space, sensing_step
from greenloc.errors import GreenlocError
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import PlaySource

DEFAULT_PLAYS = 100
"""Episode length in plays when neither the caller nor the source says (the paper's)."""


class SensingEnv(gym.Env[np.int64, np.int64]):
    """Enhanced (S1) versus low-power (S2) sensing over a deployment's plays.

    Parameters
    ----------
    source : PlaySource
        Where plays come from (a simulated deployment or a recorded stream).
    localiser : AdaptiveLocaliser
        The localiser the controller drives; every ``reset`` starts from a copy of
        it.
    n_plays : int, optional
        Play budget of an episode; default ``source.n_plays``, else
        :data:`DEFAULT_PLAYS`. The episode is truncated when the budget or a finite
        stream runs out: the one rule that ends an episode.

    ``gym.make("greenloc/Sensing-v0", ...)`` builds one over a simulated deployment
    (:func:`greenloc.envs.registration.simulated_sensing_env`).

    The ``info`` of each step describes the play: ``play``, ``mode``, ``action``,
    ``error_t``, ``boost``, ``reward``, ``oracles_on``, ``oracle_seconds``,
    ``play_seconds``, ``n_oracle_labels``, ``n_corrected_learned`` (corrected steps
    the update learned from), and the localiser's output per step,
    ``predicted`` (the system's location) and ``predicted_rss`` (the model's on
    RSS alone), and ``posterior`` (T, N), the posterior ``predicted`` comes from.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}  # type: ignore[misc]

    def __init__(self, source: PlaySource, *, localiser: AdaptiveLocaliser,
                 n_plays: int | None = None) -> None:
        if not isinstance(localiser, AdaptiveLocaliser):
            raise GreenlocError("pass localiser= (an AdaptiveLocaliser: the model to start "
                                f"from), got {type(localiser).__name__}")
        limit = n_plays if n_plays is not None else (source.n_plays or DEFAULT_PLAYS)
        if limit < 1:
            raise GreenlocError(f"n_plays must be >= 1, got {limit!r}")
        if source.n_plays is not None and limit > source.n_plays:
            raise GreenlocError(f"n_plays={limit} but the source has {source.n_plays} plays")
        self.source = source
        self.n_plays = int(limit)
        self.observation_space = mode_space()
        self.action_space = mode_space()
        self._initial = localiser.copy()
        self.localiser = localiser.copy()
        self._state = S1
        self._play = 0
        self._done = True

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.int64, dict[str, Any]]:
        """Start over from the initial localiser, ``e(-1) = inf``, observation S1.

        The plays come from the source (deterministic per index), so ``seed`` only
        seeds ``self.np_random`` as Gymnasium requires.
        """
        super().reset(seed=seed)
        self.localiser = self._initial.copy()
        self._state = S1
        self._play = 0
        self._done = False
        return np.int64(self._state), {"mode": MODE_NAMES[self._state]}

    def step(self, action: np.int64 | int
             ) -> tuple[np.int64, float, bool, bool, dict[str, Any]]:
        """Process one play in the current mode and move to the mode ``action`` asks for."""
        if self._done:
            raise GreenlocError("the episode is over (or never started): call reset() first")
        a = int(action)
        if a not in (A1, A2):
            raise GreenlocError(f"action must be 0 (A1, enhanced) or 1 (A2, low-power), got {a}")
        state = self._state
        play = self.source.play(self._play)
        step = sensing_step(self.localiser, play.rss_dbm, state=state, action=a,
                            oracle_states=play.oracle_states, weak_loglik=play.weak_loglik,
                            corrected_states=play.corrected_states)
        outcome, oracles_on = step.outcome, step.oracles_on
        play_seconds = play.n_steps * play.step_s
        info = {
            "play": self._play,
            "mode": MODE_NAMES[state],
            "action": a,
            "error_t": outcome.error_t,
            "boost": step.boost,
            "reward": step.reward,
            "oracles_on": oracles_on,
            "oracle_seconds": play_seconds if oracles_on else 0.0,
            "play_seconds": play_seconds,
            "n_oracle_labels": outcome.n_oracle_labels,
            "n_corrected_learned": outcome.n_corrected_learned,
            "predicted": outcome.predicted,
            "predicted_rss": outcome.predicted_rss,
            "posterior": outcome.posterior,
        }
        self._state = step.next_state
        self._play += 1
        stream_over = self.source.n_plays is not None and self._play >= self.source.n_plays
        truncated = stream_over or self._play >= self.n_plays
        self._done = truncated
        return np.int64(self._state), step.reward, False, truncated, info
