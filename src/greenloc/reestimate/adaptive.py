"""The adaptive update: MAP adaptation of the initial model from accumulated oracle evidence.

:class:`AdaptiveUpdate` keeps the model the localiser started from (the
*reference*, normally the Control model) and the sufficient statistics of every
oracle-labelled window seen so far, and rebuilds the model from both after each
play in S1 (maximum a posteriori adaptation of the reference, in the manner of
Gauvain and Lee's MAP adaptation of HMMs):

* **Evidence.** Only windows that an oracle speaks about are learned from: a
  camera window is pinned to its room, a window with weak evidence (PIR) gets
  the posterior of the play under the current model with the cameras and the
  weak evidence fused. Windows no sensor saw are left out (learning from the
  model's own RSS-only guess reinforces its errors).
* **Room means.** Per room and AP, the reference mean is worth ``room_prior``
  readings: ``mu = (kappa mu_ref + sum x) / (kappa + n)``. Readings within a play
  are strongly correlated (the person stays put), so one play contributes at
  most ``play_mass_cap`` effective readings to a pair (``n c / (n + c)``):
  repeated visits teach more than one long one. Standard deviations of the
  reference are kept (sharpening them from a few plays over-fits the spot the
  person stood on).
* **Hearing probabilities** (a reference with ``missing="hear"``): per room and
  AP, the windows the AP was listening in (it heard at least once in the play:
  the engine leaves an AP silent for a whole play out of it) and those it heard,
  from the same responsibilities and under the same per-play cap (on the
  windows: the hearing of one long visit is as correlated as its readings);
  the reference probability is worth ``hear_room_prior`` windows:
  ``p = (heard + kappa_h p_ref) / (listened + kappa_h)``; ``math.inf`` keeps the
  reference's. A new AP, once it enters, has its house-wide rate so far
  (Laplace-smoothed) as ``p_ref`` in every room.
* **Transitions.** Moves between consecutive camera-labelled windows are
  counted; row ``i`` becomes ``(kappa_t ref_i + counts_i) / (kappa_t + n_i)``
  (zeros of the reference stay zero).
* **A new AP** (a NaN column of the reference, an AP the training data never
  heard) stays out of the likelihood until ``new_ap_rooms`` rooms hold at least
  ``new_ap_readings`` effective readings of it: learned from one or two rooms,
  it tells those rooms apart from a house-wide guess for all the others, and
  the guess is the learned rooms' level (with the oracles always on the gate
  opens within one SPHERE recording: 00007's Study AP, learned, takes a model
  fitted without it from 1.71 m to 0.80 m there; with the earlier 60 readings it
  stayed out, 1.13 m). Then every room gets the house-wide
  Gaussian of its readings so far, with the room's own readings blended into
  the mean (worth ``new_ap_prior`` readings for the house-wide mean) and one
  shared standard deviation, so that a room learned early is neither favoured
  nor penalised by a narrower Gaussian than the rooms not seen yet.
* **Optional per-AP offset** (``offset_prior``): a shift of every room's mean of
  an AP, estimated jointly with the room deviations (a two-level Gaussian
  model), so that it reaches rooms no oracle covers: the model of a device or
  gain change. Off by default: on the SPHERE recordings the differences between
  recordings are room-specific, not shared.
* **Forgetting** (``forget``): at every play (``forget_every = "play"``; the
  localiser hands a play it learns nothing from to :meth:`AdaptiveUpdate.elapse`)
  or only before each S1 play's statistics are added (``"s1-play"``), those
  accumulated so far are scaled by ``forget`` (1: kept whole), so that the
  adapted model follows the home as it is now (a new day, a new person) and the
  reference keeps a share of at least ``room_prior / (room_prior + cap / (1 -
  forget))`` in every room.
* **Optional gate** (``gate``): before a play is learned from, the adapted model
  and the reference each forecast the play's oracle evidence from its RSS alone
  (the mean log predictive probability of the camera labels and of the weak
  sensors' reports, :func:`~greenloc.reestimate.adaptive_guard.evidence_score`); the
  difference, summed over the S1 plays with each earlier play's share scaled by
  ``gate_forget``, decides which of the two the localiser uses: the adapted
  model while it forecasts the oracles at least as well as the reference, the
  reference otherwise. The
  statistics accumulate either way, so the adapted model goes on learning and
  takes over again once it forecasts better.
* **Optional guard** (``guard``): an update that lowers the mean log posterior
  of the play's camera rooms (RSS alone) by more than ``guard_tolerance`` is
  retried without the weak evidence, and dropped if it still does.

Why these choices, and what was tried and measured on the SPHERE recordings:
``docs/adaptation.md``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.geometry import NO_LABEL
from greenloc.hmm import GaussianHMM
from greenloc.reestimate.adaptive_em import adapted_model, em_play, weak_windows
from greenloc.reestimate.adaptive_guard import Guard, gate_score
from greenloc.reestimate.adaptive_settings import AdaptiveSettings
from greenloc.reestimate.adaptive_state import empty_stats, read_state, state_arrays
from greenloc.reestimate.evidence import PlayEvidence

FloatArray = NDArray[np.float64]


class AdaptiveUpdate(AdaptiveSettings):
    """MAP adaptation of the reference model from the oracle evidence of every S1 play.

    Its settings, their defaults and their ranges are :class:`AdaptiveSettings`' (frozen:
    a built update keeps them); the statistics it accumulates and its state are
    :mod:`~greenloc.reestimate.adaptive_state`'s, the EM of a play
    :mod:`~greenloc.reestimate.adaptive_em`'s, the guard and the gate
    :mod:`~greenloc.reestimate.adaptive_guard`'s.

    Parameters
    ----------
    reference : GaussianHMM, optional
        The model adaptation starts from and shrinks towards (the Control model).
        Default: the model handed to the first :meth:`update`.
    **settings
        The :class:`AdaptiveSettings`.

    Notes
    -----
    The ``model`` handed to :meth:`update` is used for the E-step; the model
    returned is rebuilt from the reference and the accumulated statistics.
    :meth:`get_state` returns the reference and the statistics as arrays, and
    :meth:`set_state` restores them exactly.
    """

    name: ClassVar[str] = "adaptive"
    reference: GaussianHMM | None
    _stats: dict[str, FloatArray]
    _gate_score: float

    def __init__(self, *args: Any, reference: GaussianHMM | None = None,
                 **settings: Any) -> None:
        known = {f.name for f in dataclasses.fields(AdaptiveSettings)}
        unknown = [k for k in settings if k not in known]
        if unknown:  # the words of a dataclass's own __init__
            raise TypeError(f"{type(self).__qualname__}.__init__() got an unexpected "
                            f"keyword argument {unknown[0]!r}")
        super().__init__(*args, **settings)
        self.reference = None if reference is None else reference.copy()
        self._stats = {}
        self._gate_score = 0.0

    # ------------------------------------------------------------- interface
    def update(self, model: GaussianHMM, evidence: PlayEvidence) -> GaussianHMM:
        """The model adapted with one more play's evidence (``model`` left unchanged).

        A play without camera labels or weak evidence changes nothing and
        returns ``model`` itself.
        """
        x = self._check(model, evidence)
        if self.reference is None:
            self.reference = model.copy()
        if not self._stats:
            self._stats = empty_stats(self.reference)
        if not ((evidence.oracle_states != NO_LABEL).any() or weak_windows(evidence).any()):
            return model
        if self.gate:
            self._gate_score = gate_score(self, self._gate_score, self._adapted(self._stats),
                                          self.reference, evidence)
        guard = Guard.of_play(self, model, evidence)
        for weak_weight in guard.weak_weights:
            candidate, stats = em_play(self, self.reference, self._stats, model, x, evidence,
                                       weak_weight)
            if guard.keeps(candidate, evidence):
                self._stats = stats
                return self._served(candidate)
        return self._served(model)

    def elapse(self, model: GaussianHMM) -> GaussianHMM:
        """The model after a play it did not learn from: with ``forget_every = "play"``
        the statistics are scaled by ``forget`` and the model rebuilt from them;
        otherwise (or before any update) ``model`` itself."""
        if self.forget_every != "play" or not self._stats or self.forget == 1:
            return model
        self._stats = {k: v * self.forget for k, v in self._stats.items()}
        return self._served(self._adapted(self._stats))

    def current_model(self) -> GaussianHMM:
        """The model the localiser uses: the one the accumulated statistics give (the
        reference before any update), or with the gate closed the reference."""
        if self.reference is None:
            raise GreenlocError("no reference yet: pass reference= or call update() first")
        if not self._stats:
            return self.reference.copy()
        return self._served(self._adapted(self._stats))

    @classmethod
    def from_options(cls, **options: Any) -> AdaptiveUpdate:
        """Build from flat options (the fields but ``reference``, which travels in the
        state)."""
        if "reference" in options:
            raise GreenlocError("adaptive update: the reference is the starting model, not "
                                "an option")
        try:
            return cls(**options)
        except TypeError as exc:
            raise GreenlocError(f"adaptive update: {exc}") from None

    def options(self) -> dict[str, Any]:
        """The constructor options but the reference (which travels in the state)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(AdaptiveSettings)}

    def get_state(self) -> dict[str, NDArray[Any]]:
        """The reference and the accumulated statistics (empty before the first update)."""
        if self.reference is None:
            return {}
        return state_arrays(self.reference, self._stats, self._gate_score)

    def set_state(self, state: Mapping[str, NDArray[Any]]) -> None:
        """Restore a state returned by :meth:`get_state` (empty: forget everything)."""
        if not state:
            self.reference = None
            self._stats = {}
            self._gate_score = 0.0
            return
        self.reference, self._stats, self._gate_score = read_state(state)

    # ------------------------------------------------------------- internals
    def _adapted(self, stats: dict[str, FloatArray]) -> GaussianHMM:
        """The model ``stats`` give."""
        assert self.reference is not None
        return adapted_model(self, self.reference, stats)

    def _served(self, adapted: GaussianHMM) -> GaussianHMM:
        """The model the localiser uses: ``adapted``, or with the gate closed the
        reference."""
        assert self.reference is not None
        if self.gate and self._gate_score < 0:
            return self.reference.copy()
        return adapted

    def _check(self, model: GaussianHMM, evidence: PlayEvidence) -> FloatArray:
        x = np.asarray(evidence.rss_dbm, dtype=np.float64)
        n, m = model.n_states, model.n_aps
        if x.ndim != 2 or x.shape[1] != m or x.shape[0] < 1:
            raise GreenlocError(f"evidence.rss_dbm must be (T, {m}) with T >= 1, got {x.shape}")
        labels = np.asarray(evidence.oracle_states)
        if labels.shape != (x.shape[0],) or ((labels < NO_LABEL) | (labels >= n)).any():
            raise GreenlocError(
                f"evidence.oracle_states must be ({x.shape[0]},) with values in [0, {n}) or "
                f"{NO_LABEL}")
        weak = evidence.weak_loglik
        if weak is not None and (np.shape(weak) != (x.shape[0], n)
                                 or not np.all(np.isfinite(weak))):
            raise GreenlocError(
                f"evidence.weak_loglik must be a finite ({x.shape[0]}, {n}) array or None")
        ref = self.reference
        if ref is not None and (ref.n_states, ref.n_aps) != (n, m):
            raise GreenlocError(
                f"the model has {n} states and {m} APs, the reference {ref.n_states} and "
                f"{ref.n_aps}")
        return x
