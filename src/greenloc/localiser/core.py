"""The adaptive localiser: one object every driver composes.

An :class:`AdaptiveLocaliser` holds the current model and an update method. For
each play it decodes the RSS alone and, when the oracles are on, the RSS fused
with the hard oracle labels; it measures ``e(t)``, the error of its RSS-only
prediction against the oracle labels of the play (before it learns from them),
and then updates itself from the play's oracle evidence. A user's corrections are
the play's own input, in either mode (:meth:`AdaptiveLocaliser.process` states the
rule): hard labels that win over the cameras' in S1 and are learned alone in S2,
at no oracle cost. It knows nothing of
ground truth, baselines, files or the controller that decides when the oracles
are on: the Gymnasium environment, the studies, ``greenloc run`` and the live
service drive it.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.geometry import NO_LABEL, distance_matrix_m, mean_distance_m
from greenloc.hmm import GaussianHMM
from greenloc.hmm.kernel_cache import kernel
from greenloc.observations import hard_evidence, with_corrections
from greenloc.reestimate import PaperUpdate, PlayEvidence, UpdateMethod, make_update_method

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

Decoder = Literal["map", "viterbi"]
DECODERS: tuple[Decoder, ...] = ("map", "viterbi")


@dataclass(frozen=True, eq=False)
class PlayOutcome:
    """What the localiser did with one play.

    Attributes
    ----------
    predicted : ndarray (T,)
        The system's location per step: oracle-fused when the oracles were on and
        saw the person, RSS alone otherwise.
    predicted_rss : ndarray (T,)
        The model's location per step from the RSS alone (before the update).
    posterior : ndarray (T, N)
        Posterior of each location at each step, from the inference ``predicted``
        comes from (:attr:`probability` is that of ``predicted``).
    oracles_on : bool
        Whether the oracles were on during the play.
    n_oracle_labels : int
        Steps labelled by hard evidence in the fused inference: a camera or a user's
        correction (0 when the oracles were off).
    error_t : float
        ``e(t)`` in metres: the RSS-only prediction's mean distance to the hard
        labels (the cameras' and the corrections'), or ``e(t-1)`` when the oracles
        were off or nothing labelled the play.
    error_prev : float
        ``e(t-1)`` (``inf`` before the first play).
    n_corrected_learned : int
        Steps labelled by a user's correction that the update learned from (every
        corrected step, in S1 and in S2).
    """

    predicted: IntArray
    predicted_rss: IntArray
    posterior: FloatArray
    oracles_on: bool
    n_oracle_labels: int
    error_t: float
    error_prev: float
    n_corrected_learned: int = 0

    @property
    def probability(self) -> FloatArray:
        """(T,) posterior probability of ``predicted`` at each step."""
        return posterior_of(self.posterior, self.predicted)


class AdaptiveLocaliser:
    """The current model, how it decodes, how it learns, and its error memory.

    Parameters
    ----------
    model : GaussianHMM
        The starting model (copied: the caller's model is never changed).
    coords_m : array (N, D)
        Coordinates of each state's location in metres (for ``e(t)``).
    method : UpdateMethod, optional
        How the model learns from a play's oracle evidence; default
        :class:`~greenloc.reestimate.PaperUpdate` with its defaults.
    decoder : {"map", "viterbi"}, default "map"
        How a play's posterior becomes a location per step.

    Attributes
    ----------
    model : GaussianHMM
        The current model.
    plays_done : int
        Plays processed so far.
    error_prev : float
        ``e(t-1)``, the error memory of the controller's boost (``inf`` at first).
    """

    def __init__(self, model: GaussianHMM, coords_m: ArrayLike, *,
                 method: UpdateMethod | None = None, decoder: Decoder = "map") -> None:
        if not isinstance(model, GaussianHMM):
            raise GreenlocError(f"model must be a fitted GaussianHMM, got {type(model).__name__}")
        coords = np.asarray(coords_m, dtype=np.float64)
        if coords.ndim != 2 or coords.shape[0] != model.n_states or not np.isfinite(coords).all():
            raise GreenlocError(
                f"coords_m must be finite with shape ({model.n_states}, D) for a model of "
                f"{model.n_states} states, got {coords.shape}")
        if decoder not in DECODERS:
            raise GreenlocError(f"decoder must be 'map' or 'viterbi', got {decoder!r}")
        self.model = model.copy()
        self.coords_m = coords
        self.method: UpdateMethod = (method if method is not None
                                     else make_update_method(PaperUpdate.name))
        self.decoder: Decoder = decoder
        self.plays_done = 0
        self.error_prev = math.inf
        self._distances_m = distance_matrix_m(coords)

    @property
    def n_states(self) -> int:
        """Number of locations."""
        return self.model.n_states

    @property
    def distances_m(self) -> FloatArray:
        """(N, N) distances between the locations in metres."""
        return self._distances_m

    def copy(self) -> AdaptiveLocaliser:
        """An independent copy (model, method state and error memory)."""
        other = copy.copy(self)
        other.model = self.model.copy()
        other.method = copy.deepcopy(self.method)
        return other

    # -------------------------------------------------------------- decoding
    def localise(self, rss_dbm: ArrayLike, oracle_states: ArrayLike | None = None
                 ) -> tuple[IntArray, FloatArray]:
        """Locations and their posterior probabilities per step of one stretch of RSS.

        ``oracle_states`` (T,), where given, pins the labelled steps (oracle fusion).
        The model is not changed.
        """
        x = np.asarray(rss_dbm, dtype=np.float64)
        evidence = (None if oracle_states is None
                    else hard_evidence(np.asarray(oracle_states, dtype=np.int64), self.n_states))
        states, proba = self._decode(x, evidence)
        return states, posterior_of(proba, states)

    def _decode(self, x: FloatArray, evidence: FloatArray | None
                ) -> tuple[IntArray, FloatArray]:
        """Locations per step and the posterior they come from."""
        proba = self.model.predict_proba(x, evidence)
        if self.decoder == "viterbi":
            return self.model.decode(x, evidence)[1], proba
        return np.asarray(proba.argmax(axis=-1), dtype=np.int64), proba

    # -------------------------------------------------------------- one play
    def process(self, rss_dbm: ArrayLike, *, oracles_on: bool,
                oracle_states: ArrayLike | None = None,
                weak_loglik: ArrayLike | None = None,
                corrected_states: ArrayLike | None = None) -> PlayOutcome:
        """Decode one play, measure ``e(t)`` and learn from its evidence.

        The rule for the user's corrections, the one every driver follows (``greenloc
        run`` from ``corrections.csv``, the live service from ``<device>/teach``): a
        corrected step is a hard label, as a camera's.

        * S1 (``oracles_on``): the correction wins over the cameras' label in its
          steps; the merged labels pin the fused inference, ``e(t)`` is measured on
          them and the update learns from them with the weak evidence.
        * S2: the play stays an S2 play: RSS-only decode, ``e(t) = e(t-1)``, the
          cameras' labels and the weak evidence ignored; if any step is corrected,
          the update method then learns from the corrected steps alone (hard labels,
          no weak evidence): a correction costs no oracle energy.
        * A play the method learns nothing from is handed to the method's ``elapse``
          when it has one (a method that forgets over time).

        Parameters
        ----------
        rss_dbm : array (T, M)
            The play's RSS in dBm, NaN where an AP heard nothing.
        oracles_on : bool
            Whether the oracles were on during the play (S1). Off (S2): the
            oracles' evidence is ignored, and the model learns only from the
            corrections.
        oracle_states : array (T,), optional
            Location reported by a hard oracle per step, ``NO_LABEL`` where none.
        weak_loglik : array (T, N), optional
            Weak sensors' log-likelihood per step and location (re-estimation only).
        corrected_states : array (T,), optional
            Location a user's correction gives each step, ``NO_LABEL`` where none.
        """
        x = np.asarray(rss_dbm, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] < 1:
            raise GreenlocError(f"a play's rss_dbm must be (T, M) with T >= 1, got {x.shape}")
        n_steps = x.shape[0]
        cameras = self._labels(oracle_states, n_steps, "oracle_states")
        corrected = self._labels(corrected_states, n_steps, "corrected_states")
        n_corrected = 0 if corrected_states is None else int((corrected != NO_LABEL).sum())
        labels = with_corrections(cameras, corrected) if oracles_on else corrected
        error_prev = self.error_prev
        n_labels = int((labels != NO_LABEL).sum()) if oracles_on else 0
        if oracles_on and n_labels:
            # RSS alone and oracle-fused in one batched call
            pair = np.empty((2, *x.shape))
            pair[0] = pair[1] = x
            pair_evidence = np.zeros((2, n_steps, self.n_states))
            pair_evidence[1] = hard_evidence(labels, self.n_states)
            both, proba = self._decode(pair, pair_evidence)
            pred_rss, predicted, posterior = both[0], both[1], proba[1]
            error_t = mean_distance_m(self._distances_m, pred_rss, labels)
        else:  # nothing labels the play (or the oracles were off): RSS alone
            pred_rss, posterior = self._decode(x, None)
            predicted = pred_rss
            error_t = error_prev
        if oracles_on:
            weak = None if weak_loglik is None else np.asarray(weak_loglik, dtype=np.float64)
            self.model = self.method.update(self.model, PlayEvidence(x, labels, weak))
        elif n_corrected:
            self.model = self.method.update(self.model, PlayEvidence(x, corrected, None))
        else:  # a play the method does not learn from: one that forgets over time may
            elapse = getattr(self.method, "elapse", None)
            if elapse is not None:
                self.model = elapse(self.model)
        self.error_prev = error_t
        self.plays_done += 1
        return PlayOutcome(predicted=predicted, predicted_rss=pred_rss, posterior=posterior,
                           oracles_on=bool(oracles_on), n_oracle_labels=n_labels,
                           error_t=error_t, error_prev=error_prev,
                           n_corrected_learned=n_corrected)

    def _labels(self, states: ArrayLike | None, n_steps: int, what: str) -> IntArray:
        """(T,) location labels of a play (``NO_LABEL`` where none), checked."""
        if states is None:
            return _no_labels(n_steps)
        labels = np.asarray(states, dtype=np.int64)
        if labels.shape != (n_steps,):
            raise GreenlocError(f"{what} must have shape ({n_steps},), got {labels.shape}")
        if _outside(labels, self.n_states):
            raise GreenlocError(f"{what} must hold locations 0..{self.n_states - 1} or "
                                f"{NO_LABEL} (none)")
        return labels


@kernel()
def _outside(labels, n_states):  # pragma: no cover - compiled
    """Whether some label is neither a location in [0, n_states) nor NO_LABEL."""
    for s in labels:
        if s < NO_LABEL or s >= n_states:
            return True
    return False


@functools.lru_cache(maxsize=16)
def _no_labels(n_steps: int) -> IntArray:
    """(T,) ``NO_LABEL`` everywhere, read-only (shared by every play of that length)."""
    labels = np.full(n_steps, NO_LABEL, dtype=np.int64)
    labels.flags.writeable = False
    return labels


def posterior_of(posterior: FloatArray, states: IntArray) -> FloatArray:
    """The posterior probability of ``states`` at each step (``(..., T)``)."""
    return np.asarray(np.take_along_axis(posterior, states[..., None], axis=-1)[..., 0],
                      dtype=np.float64)
