"""The sensing MDP of the paper as a Gymnasium environment.

Mapping of Algorithm 1 onto ``reset``/``step`` (t = play index, 0-based):

* ``reset()`` sets the Reinforced model to a copy of the Control model, the
  error memory to ``e(-1) = +inf`` and returns the observation ``s_0 = S1`` (the
  system starts in enhanced sensing). No play is processed.
* ``step(a_t)`` processes play ``t`` in the current mode ``s_t``: RSS-only
  inference with the Reinforced model; in S1 also oracle-fused inference, the
  error ``e(t)`` of the RSS-only prediction against the oracle labels (before
  re-estimation) and the re-estimation ``lambda <- lambda*``; in S2 ``e(t) =
  e(t-1)``. It returns the observation ``s_{t+1} = a_t`` and the reward
  ``r(s_t, a_t) + B_t`` with ``B_t = +1`` if ``e(t) < e(t-1)`` else ``-1``.

A SARSA agent then picks ``a_{t+1}`` from ``s_{t+1}`` and updates
``Q(s_t, a_t)`` with that reward: exactly the loop of Algorithm 1.
"""

from __future__ import annotations

import math
from collections.abc import MutableMapping
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.observations import NO_LABEL, Play, PlaySource, hard_evidence
from greenloc.reestimate import ReestimationConfig, weighted_update

S1, S2 = 0, 1
A1, A2 = 0, 1
MODE_NAMES = ("S1", "S2")
LabelMode = Literal["hard", "soft"]
Decoder = Literal["map", "viterbi"]


def base_reward(state: int, action: int) -> float:
    """The paper's r(s, a): -1 for staying in S1, +1 for staying in S2, else 0."""
    if state == S1 and action == A1:
        return -1.0
    if state == S2 and action == A2:
        return 1.0
    return 0.0


def boost(error_t: float, error_prev: float) -> float:
    """The paper's B_t: +1 if the error fell, else -1."""
    return 1.0 if error_t < error_prev else -1.0


def distance_matrix_m(coords_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean distances (N, N) between the states' centres."""
    diff = coords_m[:, None, :] - coords_m[None, :, :]
    return np.asarray(np.sqrt((diff * diff).sum(axis=-1)), dtype=np.float64)


def mean_distance_m(distances_m: NDArray[np.float64], predicted: NDArray[np.int64],
                    reference: NDArray[np.int64]) -> float:
    """Mean distance between predicted and reference states over the referenced steps.

    ``distances_m`` is the (N, N) matrix of :func:`distance_matrix_m`; steps whose
    reference is ``NO_LABEL`` are skipped; NaN when none is left.
    """
    ok = reference != NO_LABEL
    n = int(np.count_nonzero(ok))
    if n == 0:
        return math.nan
    return float(distances_m[predicted[ok], reference[ok]].sum() / n)


class SensingEnv(gym.Env[np.int64, np.int64]):
    """Enhanced (S1) versus low-power (S2) sensing over a deployment's plays.

    Parameters
    ----------
    source : PlaySource, optional
        Where plays come from (a simulated deployment or a recorded stream). Default:
        a simulated deployment built from ``sim_options``.
    n_plays : int, optional
        Episode length in plays; default ``source.n_plays``, else 100. The episode
        is truncated after ``n_plays`` plays, and terminated when a finite stream
        runs out.
    label_mode : {"hard", "soft"}, default "hard"
        Re-estimation from the oracle labels only ("hard"), or from the
        responsibilities of the oracle-fused posterior of the whole play, weak
        sensors included ("soft": the full single EM step).
    reestimation : ReestimationConfig, optional
        Oracle weight (default 0.7), variance floor, transition options.
    decoder : {"map", "viterbi"}, default "map"
        How a play's posterior becomes a location per step.
    baseline_cache : mutable mapping, optional
        Shared store of the Underlying and Control errors per play index. Their
        inference does not depend on the controller, so runs over the same plays
        (other policies, other coverages) can share it.
    keep_predictions : bool, default False
        Keep the system's location per step of every play in ``predictions`` (one
        array per play since the last reset): the localiser's output stream.
    **sim_options
        Keyword arguments of :func:`greenloc.sim.make_source` when ``source`` is
        None (``n_cells``, ``n_aps``, ``coverage``, ``n_steps``, ``seed``).

    The ``info`` of each step is the play's record: ``play``, ``mode``, ``action``,
    ``error_t``, ``boost``, ``reward``, ``oracles_on``, ``oracle_seconds``,
    ``n_oracle_labels``, ``err_underlying_m``, ``err_control_m``,
    ``err_reinforced_m`` (system output) and ``err_reinforced_rss_m`` (model on RSS
    alone), distances in metres.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}  # type: ignore[misc]

    def __init__(self, source: PlaySource | None = None, *, n_plays: int | None = None,
                 label_mode: LabelMode = "hard",
                 reestimation: ReestimationConfig | None = None, decoder: Decoder = "map",
                 baseline_cache: MutableMapping[int, tuple[float, float]] | None = None,
                 keep_predictions: bool = False, **sim_options: Any) -> None:
        if source is None:
            from greenloc.sim import make_source

            source = make_source(**sim_options)
        elif sim_options:
            raise GreenlocError(
                f"simulation options {sorted(sim_options)} only apply without a source")
        if label_mode not in ("hard", "soft"):
            raise GreenlocError(f"label_mode must be 'hard' or 'soft', got {label_mode!r}")
        if decoder not in ("map", "viterbi"):
            raise GreenlocError(f"decoder must be 'map' or 'viterbi', got {decoder!r}")
        limit = n_plays if n_plays is not None else (source.n_plays or 100)
        if limit < 1:
            raise GreenlocError(f"n_plays must be >= 1, got {limit!r}")
        if source.n_plays is not None and limit > source.n_plays:
            raise GreenlocError(f"n_plays={limit} but the source has {source.n_plays} plays")
        self.source = source
        self.n_plays = int(limit)
        self.label_mode: LabelMode = label_mode
        self.reestimation = reestimation or ReestimationConfig()
        self.decoder: Decoder = decoder
        self.baseline_cache: MutableMapping[int, tuple[float, float]] = (
            {} if baseline_cache is None else baseline_cache)
        self.observation_space = spaces.Discrete(2)
        self.action_space = spaces.Discrete(2)
        self.keep_predictions = keep_predictions
        self.predictions: list[NDArray[np.int64]] = []
        self._distances_m = distance_matrix_m(np.asarray(source.state_coords_m, dtype=np.float64))
        self.reinforced: GaussianHMM = source.control.copy()
        self._state = S1
        self._play = 0
        self._error_prev = math.inf
        self._done = True

    # ------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.int64, dict[str, Any]]:
        """Start over: Reinforced = Control, ``e(-1) = inf``, observation S1.

        The plays come from the source (deterministic per index), so ``seed`` only
        seeds ``self.np_random`` as Gymnasium requires.
        """
        super().reset(seed=seed)
        self.reinforced = self.source.control.copy()
        self._state = S1
        self._play = 0
        self._error_prev = math.inf
        self._done = False
        self.predictions = []
        return np.int64(self._state), {"mode": MODE_NAMES[self._state]}

    def step(self, action: np.int64 | int
             ) -> tuple[np.int64, float, bool, bool, dict[str, Any]]:
        """Process one play in the current mode and move to the mode ``action`` asks for."""
        if self._done:
            raise GreenlocError("the episode is over (or never started): call reset() first")
        a = int(action)
        if a not in (A1, A2):
            raise GreenlocError(f"action must be 0 (A1, enhanced) or 1 (A2, low-power), got {a}")
        play = self.source.play(self._play)
        record = self._process(play, a)
        self._error_prev = record["error_t"]
        self._state = a
        self._play += 1
        stream_over = self.source.n_plays is not None and self._play >= self.source.n_plays
        truncated = self._play >= self.n_plays and not stream_over
        self._done = stream_over or truncated
        return np.int64(self._state), record["reward"], stream_over, truncated, record

    # ------------------------------------------------------------ internals
    def _decode(self, model: GaussianHMM, rss: NDArray[np.float64],
                evidence: NDArray[np.float64] | None) -> NDArray[np.int64]:
        if self.decoder == "viterbi":
            return model.decode(rss, evidence)[1]
        return np.asarray(model.predict_proba(rss, evidence).argmax(axis=-1), dtype=np.int64)

    def _baselines(self, play: Play) -> tuple[float, float]:
        cached = self.baseline_cache.get(self._play)
        if cached is None:
            underlying = self.source.underlying
            err_u = (math.nan if underlying is None else mean_distance_m(
                self._distances_m, self._decode(underlying, play.rss_dbm, None), play.true_states))
            err_c = mean_distance_m(self._distances_m,
                                    self._decode(self.source.control, play.rss_dbm, None),
                                    play.true_states)
            cached = (err_u, err_c)
            self.baseline_cache[self._play] = cached
        return cached

    def _process(self, play: Play, action: int) -> dict[str, Any]:
        state = self._state
        n_states = self.reinforced.n_states
        oracles_on = state == S1
        labelled = play.oracle_states != NO_LABEL
        if oracles_on:
            evidence = hard_evidence(play.oracle_states, n_states)
            if labelled.any():  # RSS alone and oracle-fused, in one batched call
                both = self._decode(self.reinforced, np.stack([play.rss_dbm, play.rss_dbm]),
                                    np.stack([np.zeros_like(evidence), evidence]))
                pred_rss, pred_out = both[0], both[1]
                error_t = mean_distance_m(self._distances_m, pred_rss, play.oracle_states)
            else:  # no oracle saw the person: fusing changes nothing
                pred_rss = pred_out = self._decode(self.reinforced, play.rss_dbm, None)
                error_t = self._error_prev
            self.reinforced = self._reestimate(play, evidence)
        else:
            pred_rss = pred_out = self._decode(self.reinforced, play.rss_dbm, None)
            error_t = self._error_prev
        if self.keep_predictions:
            self.predictions.append(pred_out)
        err_u, err_c = self._baselines(play)
        b = boost(error_t, self._error_prev)
        r = base_reward(state, action)
        return {
            "play": self._play,
            "mode": MODE_NAMES[state],
            "action": action,
            "error_t": error_t,
            "boost": b,
            "reward": r + b,
            "oracles_on": oracles_on,
            "oracle_seconds": play.n_steps * play.step_s if oracles_on else 0.0,
            "n_oracle_labels": int(labelled.sum()) if oracles_on else 0,
            "err_underlying_m": err_u,
            "err_control_m": err_c,
            "err_reinforced_m": mean_distance_m(self._distances_m, pred_out, play.true_states),
            "err_reinforced_rss_m": mean_distance_m(self._distances_m, pred_rss, play.true_states),
        }

    def _reestimate(self, play: Play, evidence: NDArray[np.float64]) -> GaussianHMM:
        cfg = self.reestimation
        if self.label_mode == "hard":
            if not (play.oracle_states != NO_LABEL).any():
                return self.reinforced
            return weighted_update(self.reinforced, play.rss_dbm, labels=play.oracle_states,
                                   config=cfg)
        soft_evidence = evidence if play.weak_loglik is None else evidence + play.weak_loglik
        resp = self.reinforced.predict_proba(play.rss_dbm, soft_evidence)
        return weighted_update(self.reinforced, play.rss_dbm, responsibilities=resp,
                               transition_labels=play.oracle_states, config=cfg)
