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
  sensors' reports, :func:`evidence_score`); the difference, summed over the S1
  plays with each earlier play's share scaled by ``gate_forget``, decides which
  of the two the localiser uses: the adapted model while it forecasts the
  oracles at least as well as the reference, the reference otherwise. The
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
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.geometry import NO_LABEL
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import e_step, transition_rows
from greenloc.hmm.stats import (
    GaussianStats,
    clip_hearing,
    house_rate,
    listening_aps,
    shrunk_mean,
    transition_counts,
)
from greenloc.observations import hard_evidence
from greenloc.reestimate.evidence import PlayEvidence

FloatArray = NDArray[np.float64]

HEAR_ROOM_PRIOR = math.inf
"""Default of ``hear_room_prior`` (chosen by cross-validation: ``docs/adaptation.md``
section 11)."""
PLAY_MASS_CAP = 30.0
"""Default of ``play_mass_cap``: a 60-window play gives a (room, AP) pair 20 effective
readings, where the cap of 100 gave it 37.5. On SPHERE a play's readings are worth
about 4 independent ones (their within-play variance against the spread of the play
means); caps of 10 and 30 score alike on the sequential protocol, and 30 keeps more of
what one recording can teach in scenario L. Chosen with :data:`WEAK_WEIGHT` and
:data:`FORGET` (``docs/adaptation.md`` section 13)."""
NEW_AP_READINGS = 15.0
"""Default of ``new_ap_readings``: with the cap of :data:`PLAY_MASS_CAP`, about one play
of a room; 60 kept 00007's Study AP out of the model all recording long
(``docs/adaptation.md`` section 13)."""
WEAK_WEIGHT = 3.0
"""Default of ``weak_weight``: the weak sensors' say in the E-step against the RSS,
whose likelihood over-states its certainty in a home that is not the training one."""
FORGET = 0.97
"""Default of ``forget``: each play scales what was learned before by 0.97, so that what
is learned on one day fades over the next days' plays."""

MAX_EM_ITERATIONS = 100
"""Most E-steps per play: the work of a play stays bounded (the default takes 2)."""
_STAT_KEYS = ("mass", "sum", "sumsq", "moves")
_REF_KEYS = ("ref_startprob", "ref_transmat", "ref_means", "ref_stds", "ref_options")
_STATE_KEYS = frozenset(_STAT_KEYS + _REF_KEYS)
_HEAR_KEY = "ref_hearprob"
"""The reference's hearing probabilities: in the state when it has them
(``missing="hear"``), ``ref_options`` then holding its ``hear_prior`` too."""
FORGET_EVERY = ("play", "s1-play")
"""What ``forget`` counts: every play (the default: what one play taught fades while
the oracles are off, as a home changes with time, not with oracle use), or only the
plays learned from."""
_GATE_KEY = "gate_score"
"""The gate's summed score difference, in the state (a state written before the gate
existed loads with 0)."""
_HEAR_STATS = ("heard", "listened")
"""The hearing counts, in the state beside ``ref_hearprob``; a state written before
they were kept loads with zero counts (the hearing probabilities were not learned
then: the reference's, as zero counts give)."""


@dataclass
class AdaptiveUpdate:
    """MAP adaptation of the reference model from the oracle evidence of every S1 play.

    Parameters
    ----------
    reference : GaussianHMM, optional
        The model adaptation starts from and shrinks towards (the Control model).
        Default: the model handed to the first :meth:`update`.
    room_prior : float, default 30
        Readings the reference mean of a (room, AP) pair is worth.
    play_mass_cap : float, default 30
        Effective readings one play can contribute to a (room, AP) pair at most
        (``n c / (n + c)`` for ``n`` readings); ``math.inf`` counts every reading.
        The same cap applies to the windows of the hearing counts.
    hear_room_prior : float, default inf
        Windows the reference hearing probability of a (room, AP) pair is worth
        (a reference with ``missing="hear"``); ``math.inf`` keeps the reference's
        hearing probabilities (not learned).
    transition_prior : float or None, default 1
        Moves a reference transition row is worth; None leaves the transitions
        as they are.
    new_ap_prior : float, default 10
        Readings the house-wide mean of a new AP is worth in each room.
    new_ap_rooms : int, default 3
        Rooms that must hold ``new_ap_readings`` effective readings of a new AP
        before it enters the model.
    new_ap_readings : float, default 15
        See ``new_ap_rooms``.
    weak_weight : float, default 3
        Scale of the weak sensors' log-likelihoods in the E-step; 0 learns from
        the camera windows alone.
    em_iterations : int, default 2
        E-steps per play (each with the model of the previous one), at most
        :data:`MAX_EM_ITERATIONS`.
    offset_prior : float or None, default None
        Readings (at the AP's typical precision) the zero offset of an AP is worth;
        None: no per-AP offset.
    offset_min_dbm : float, default -90
        Pairs whose reference mean is below this level (readings near the radio's
        floor, censored and compressed) do not inform the offset.
    guard : bool, default False
        Reject updates that make the play's camera windows less likely (see the
        module notes).
    guard_tolerance : float, default 0.05
        Drop in mean log posterior (nats per camera window) the guard lets pass.
    forget : float, default 0.97
        Scale of the accumulated statistics before each play's are added, in (0, 1]
        (1: nothing forgotten).
    forget_every : {"play", "s1-play"}, default "play"
        What the forgetting counts: the plays learned from, or every play (the
        localiser calls :meth:`elapse` after a play it does not learn from).
    gate : bool, default False
        Use the reference instead of the adapted model while the adapted model
        forecasts the oracle evidence worse (see the module notes).
    gate_forget : float, default 0.9
        Scale of the gate's past score differences before each play's is added, in
        [0, 1].

    Notes
    -----
    The ``model`` handed to :meth:`update` is used for the E-step; the model
    returned is rebuilt from the reference and the accumulated statistics.
    :meth:`get_state` returns the reference and the statistics as arrays, and
    :meth:`set_state` restores them exactly.
    """

    reference: GaussianHMM | None = None
    room_prior: float = 30.0
    play_mass_cap: float = PLAY_MASS_CAP
    hear_room_prior: float = HEAR_ROOM_PRIOR
    transition_prior: float | None = 1.0
    new_ap_prior: float = 10.0
    new_ap_rooms: int = 3
    new_ap_readings: float = NEW_AP_READINGS
    weak_weight: float = WEAK_WEIGHT
    em_iterations: int = 2
    offset_prior: float | None = None
    offset_min_dbm: float = -90.0
    guard: bool = False
    guard_tolerance: float = 0.05
    forget: float = FORGET
    forget_every: str = FORGET_EVERY[0]
    gate: bool = False
    gate_forget: float = 0.9
    name: ClassVar[str] = "adaptive"
    _stats: dict[str, FloatArray] = field(default_factory=dict, init=False, repr=False)
    _gate_score: float = field(default=0.0, init=False, repr=False)

    def __post_init__(self) -> None:
        positive: dict[str, float] = {"room_prior": self.room_prior,
                                      "play_mass_cap": self.play_mass_cap,
                                      "new_ap_prior": self.new_ap_prior}
        if self.offset_prior is not None:
            positive["offset_prior"] = self.offset_prior
        positive["hear_room_prior"] = self.hear_room_prior
        unbounded = ("play_mass_cap", "hear_room_prior")
        for what, value in positive.items():
            if not (value > 0 and (math.isfinite(value) or what in unbounded)):
                raise GreenlocError(f"{what} must be positive"
                                f"{' (or inf)' if what in unbounded else ' and finite'}, "
                                f"got {value!r}")
        optional: tuple[tuple[str, float | None], ...] = (
            ("transition_prior", self.transition_prior), ("weak_weight", self.weak_weight),
            ("guard_tolerance", self.guard_tolerance),
            ("new_ap_readings", self.new_ap_readings))
        for what, maybe in optional:
            if maybe is not None and not (maybe >= 0 and math.isfinite(maybe)):
                raise GreenlocError(f"{what} must be finite and >= 0, got {maybe!r}")
        if not -130.0 <= self.offset_min_dbm <= 0.0:  # NaN too
            raise GreenlocError(f"offset_min_dbm must be an RSS in [-130, 0] dBm, got "
                                f"{self.offset_min_dbm!r}")
        if not 0 < self.forget <= 1:
            raise GreenlocError(f"forget must be in (0, 1], got {self.forget!r}")
        if self.forget_every not in FORGET_EVERY:
            raise GreenlocError(f"forget_every must be one of {', '.join(FORGET_EVERY)}, got "
                                f"{self.forget_every!r}")
        if not 0 <= self.gate_forget <= 1:
            raise GreenlocError(f"gate_forget must be in [0, 1], got {self.gate_forget!r}")
        if not isinstance(self.new_ap_rooms, int) or self.new_ap_rooms < 1:
            raise GreenlocError(f"new_ap_rooms must be an integer >= 1, got {self.new_ap_rooms!r}")
        if not isinstance(self.em_iterations, int) or \
                not 1 <= self.em_iterations <= MAX_EM_ITERATIONS:
            raise GreenlocError(f"em_iterations must be an integer >= 1 and <= "
                                f"{MAX_EM_ITERATIONS}, got {self.em_iterations!r}")
        if self.reference is not None:
            self.reference = self.reference.copy()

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
            self._stats = _empty_stats(self.reference)
        weak_on = _weak_windows(evidence)
        hard = evidence.oracle_states != NO_LABEL
        if not (hard.any() or weak_on.any()):
            return model
        if self.gate:
            adapted = self._build(self._stats)
            self._gate_score = self.gate_forget * self._gate_score + (
                evidence_score(adapted, evidence) - evidence_score(self.reference, evidence))
        weights = [self.weak_weight]
        if self.guard and self.weak_weight > 0 and weak_on.any():
            weights.append(0.0)  # the fallback: the cameras alone
        baseline = _camera_score(model, evidence) if self.guard and hard.any() else None
        for weak_weight in weights:
            candidate, stats = self._candidate(model, x, evidence, weak_weight)
            if baseline is None or \
                    _camera_score(candidate, evidence) >= baseline - self.guard_tolerance:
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
        return self._served(self._build(self._stats))

    def _served(self, adapted: GaussianHMM) -> GaussianHMM:
        """The model the localiser uses: ``adapted``, or with the gate closed the
        reference."""
        assert self.reference is not None
        if self.gate and self._gate_score < 0:
            return self.reference.copy()
        return adapted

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
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.init and f.name != "reference"}

    def get_state(self) -> dict[str, NDArray[Any]]:
        """The reference and the accumulated statistics (empty before the first update)."""
        if self.reference is None:
            return {}
        ref = self.reference
        state = {k: v.copy() for k, v in self._stats.items()} if self._stats else \
            _empty_stats(ref)
        state.update({
            "ref_startprob": ref.startprob_.copy(), "ref_transmat": ref.transmat_.copy(),
            "ref_means": ref.means_.copy(), "ref_stds": ref.stds_.copy(),
            "ref_options": np.array([ref.min_std_db, ref.smoothing, ref.min_samples],
                                    dtype=np.float64)})
        if ref.hearing is not None:
            state[_HEAR_KEY] = ref.hearing.copy()
            state["ref_options"] = np.append(state["ref_options"], ref.hear_prior)
        state[_GATE_KEY] = np.array([self._gate_score])
        return state

    def set_state(self, state: Mapping[str, NDArray[Any]]) -> None:
        """Restore a state returned by :meth:`get_state` (empty: forget everything)."""
        if not state:
            self.reference = None
            self._stats = {}
            self._gate_score = 0.0
            return
        gate = np.asarray(state.get(_GATE_KEY, np.zeros(1)), dtype=np.float64)
        if gate.shape != (1,) or not np.isfinite(gate).all():
            raise GreenlocError(f"state[{_GATE_KEY!r}] must be one finite number")
        state = {k: v for k, v in state.items() if k != _GATE_KEY}
        hearing = _HEAR_KEY in state
        counts = [k for k in _HEAR_STATS if k in state]
        if set(state) - {_HEAR_KEY, *_HEAR_STATS} != _STATE_KEYS or \
                (counts and (not hearing or len(counts) != len(_HEAR_STATS))):
            raise GreenlocError(
                f"an adaptive-update state holds {sorted(_STATE_KEYS)} (and {_HEAR_KEY} for a "
                f"reference with hearing, with {' and '.join(_HEAR_STATS)} once it is "
                f"learned), got {sorted(state)}")
        opts = np.asarray(state["ref_options"], dtype=np.float64)
        n_opts = 4 if hearing else 3
        if opts.shape != (n_opts,):
            raise GreenlocError(f"ref_options must hold {n_opts} numbers, got shape "
                                f"{opts.shape}")
        extra = {"hear_prior": float(opts[3])} if hearing else {}
        ref = GaussianHMM.from_params(state["ref_startprob"], state["ref_transmat"],
                                      state["ref_means"], state["ref_stds"],
                                      hearprob=state.get(_HEAR_KEY),
                                      min_std_db=float(opts[0]), smoothing=float(opts[1]),
                                      min_samples=int(opts[2]), **extra)
        n, m = ref.n_states, ref.n_aps
        shapes = {"mass": (n, m), "sum": (n, m), "sumsq": (n, m), "moves": (n, n)}
        if counts:
            shapes.update({key: (n, m) for key in _HEAR_STATS})
        stats = {}
        for key, shape in shapes.items():
            value = np.array(state[key], dtype=np.float64)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise GreenlocError(f"state[{key!r}] must be a finite {shape} array")
            stats[key] = value
        if hearing and not counts:
            stats.update({key: np.zeros((n, m)) for key in _HEAR_STATS})
        if any((stats[key] < 0).any() for key in ("mass", "moves", *_HEAR_STATS)
               if key in stats):
            raise GreenlocError("state['mass'], state['moves'] and the hearing counts must be "
                                ">= 0")
        if hearing and (stats["heard"] > stats["listened"] * (1 + 1e-9) + 1e-12).any():
            raise GreenlocError("state['heard'] must not exceed state['listened']")
        self.reference = ref
        self._stats = stats
        self._gate_score = float(gate[0])

    def current_model(self) -> GaussianHMM:
        """The model the localiser uses: the one the accumulated statistics give (the
        reference before any update), or with the gate closed the reference."""
        if self.reference is None:
            raise GreenlocError("no reference yet: pass reference= or call update() first")
        if not self._stats:
            return self.reference.copy()
        return self._served(self._build(self._stats))

    # ------------------------------------------------------------- internals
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

    def _candidate(self, model: GaussianHMM, x: FloatArray, evidence: PlayEvidence,
                   weak_weight: float) -> tuple[GaussianHMM, dict[str, FloatArray]]:
        """EM on one play: the adapted model and the statistics it was built from."""
        current, kept = model, {k: v * self.forget for k, v in self._stats.items()}
        stats = kept
        moves = (transition_counts(np.asarray(evidence.oracle_states), model.n_states)
                 if self.transition_prior is not None else None)
        for _ in range(self.em_iterations):
            resp = _responsibilities(current, evidence, weak_weight)
            play = _play_stats(x, resp, self.play_mass_cap, hearing="heard" in self._stats)
            stats = {k: kept[k] + v for k, v in play.items()}
            stats["moves"] = kept["moves"] + (moves if moves is not None else 0.0)
            current = self._build(stats)
        return current, stats

    def _build(self, stats: Mapping[str, FloatArray]) -> GaussianHMM:
        ref = self.reference
        assert ref is not None
        means = self._means(stats)
        stds = ref.stds_.copy()
        new_aps = np.zeros(ref.n_aps, dtype=bool)
        for k in np.flatnonzero(np.isnan(ref.means_[0])):
            if (stats["mass"][:, k] >= self.new_ap_readings).sum() < self.new_ap_rooms:
                continue
            learned = _new_ap(stats["mass"][:, k], stats["sum"][:, k], stats["sumsq"][:, k],
                              self.new_ap_prior, ref.min_std_db)
            if learned is not None:
                means[:, k], stds[:, k] = learned
                new_aps[k] = True
        transmat = ref.transmat_
        if self.transition_prior is not None:
            transmat = _blend_rows(ref.transmat_, stats["moves"], self.transition_prior)
        hearprob = None
        if ref.hearing is not None and math.isfinite(self.hear_room_prior):
            hearprob = _map_hearing(ref.hearing, stats["heard"], stats["listened"],
                                    self.hear_room_prior, new_aps)
        return ref.with_params(transmat=transmat, means=means, stds=stds, hearprob=hearprob)

    def _means(self, stats: Mapping[str, FloatArray]) -> FloatArray:
        """MAP means of the known APs (room deviations, plus the offset if asked for)."""
        ref = self.reference
        assert ref is not None
        mu0, var0 = ref.means_, ref.stds_**2
        n, total = stats["mass"], stats["sum"]
        kappa = self.room_prior
        resid = np.where(n > 0, total / np.where(n > 0, n, 1.0) - np.nan_to_num(mu0), 0.0)
        offset = np.zeros(mu0.shape[1])
        if self.offset_prior is not None:
            informs = np.nan_to_num(mu0, nan=-np.inf) > self.offset_min_dbm
            prec = np.where(informs, n * kappa / (n + kappa) / var0, 0.0)
            typical = 1.0 / var0.mean(axis=0)
            offset = (prec * resid).sum(axis=0) / (prec.sum(axis=0) + self.offset_prior * typical)
            offset = np.where(np.isnan(mu0[0]), 0.0, offset)
        delta = n * (resid - offset) / (n + kappa)
        return np.asarray(mu0 + offset + delta, dtype=np.float64)


def _empty_stats(ref: GaussianHMM) -> dict[str, FloatArray]:
    """Zero statistics for the reference (the hearing counts if it has hearing)."""
    n_states, n_aps = ref.n_states, ref.n_aps
    keys = ("mass", "sum", "sumsq") + (_HEAR_STATS if ref.hearing is not None else ())
    stats = {key: np.zeros((n_states, n_aps)) for key in keys}
    stats["moves"] = np.zeros((n_states, n_states))
    return stats


def _weak_windows(evidence: PlayEvidence) -> NDArray[np.bool_]:
    """Windows where a weak sensor says something (a non-zero log-likelihood row)."""
    if evidence.weak_loglik is None:
        return np.zeros(evidence.rss_dbm.shape[0], dtype=bool)
    return np.asarray((np.asarray(evidence.weak_loglik) != 0).any(axis=1))


def _responsibilities(model: GaussianHMM, evidence: PlayEvidence,
                      weak_weight: float) -> FloatArray:
    """Posterior of the play with the cameras pinned and the weak evidence fused; zero
    rows for windows that no sensor speaks about (and for weak windows at weight 0): the
    engine's :func:`~greenloc.hmm.em.e_step` on the fused evidence."""
    hard = evidence.oracle_states != NO_LABEL
    fused = hard_evidence(evidence.oracle_states, model.n_states)
    use = hard.copy()
    if evidence.weak_loglik is not None and weak_weight > 0:
        fused = fused + weak_weight * np.asarray(evidence.weak_loglik, dtype=np.float64)
        use |= _weak_windows(evidence)
    return e_step(model, evidence.rss_dbm, fused, use)


def _play_stats(x: FloatArray, resp: FloatArray, cap: float,
                hearing: bool) -> dict[str, FloatArray]:
    """Responsibility-weighted mass, sum and sum of squares per (room, AP), capped;
    with ``hearing`` the windows heard and listened per (room, AP), capped alike
    (the cap on the listened windows, the rate kept)."""
    stats = GaussianStats.from_responsibilities(x, resp)
    mass = stats.mass
    scale = cap / (mass + cap) if math.isfinite(cap) else np.ones_like(mass)
    play = {"mass": mass * scale, "sum": stats.total * scale,
            "sumsq": stats.total_sq * scale}
    if hearing:
        listened = stats.listened(listening_aps(x))
        scale = cap / (listened + cap) if math.isfinite(cap) else np.ones_like(listened)
        play["heard"] = mass * scale
        play["listened"] = listened * scale
    return play


def _map_hearing(reference: FloatArray, heard: FloatArray, listened: FloatArray,
                 prior: float, new_aps: NDArray[np.bool_]) -> FloatArray:
    """MAP hearing probabilities: the reference worth ``prior`` windows (a Beta prior
    of that mean and weight); pairs never listened to keep the reference's. A new
    AP's prior mean is its house-wide rate so far in every room (as its Gaussian)."""
    if new_aps.any():
        reference = reference.copy()
        reference[:, new_aps] = house_rate(heard[:, new_aps], listened[:, new_aps])
    p = shrunk_mean(heard, listened, reference, prior)
    return clip_hearing(np.where(listened > 0, p, reference))


def _new_ap(mass: FloatArray, total: FloatArray, total_sq: FloatArray, prior: float,
            min_std_db: float) -> tuple[FloatArray, FloatArray] | None:
    """Means and the shared std of a new AP per room, or None before any reading."""
    pooled_mass = float(mass.sum())
    if pooled_mass <= 0:
        return None
    pooled_mean = float(total.sum()) / pooled_mass
    pooled_var = float(total_sq.sum()) / pooled_mass - pooled_mean**2
    std = math.sqrt(max(pooled_var, min_std_db**2))
    means = shrunk_mean(total, mass, pooled_mean, prior)
    return means, np.full_like(means, std)


def _blend_rows(reference: FloatArray, moves: FloatArray, prior: float) -> FloatArray:
    """MAP transitions: each reference row worth ``prior`` moves (Dirichlet
    pseudo-moves, :func:`~greenloc.hmm.em.transition_rows`); impossible moves stay
    impossible; a row without moves at ``prior = 0`` keeps the reference's."""
    return transition_rows(moves, prior * reference, zeros_of=reference, otherwise=reference)


def _camera_score(model: GaussianHMM, evidence: PlayEvidence) -> float:
    """Mean log posterior (RSS alone) of the camera rooms over the play's camera windows."""
    labels = evidence.oracle_states
    ok = np.flatnonzero(labels != NO_LABEL)
    post = model.predict_proba(evidence.rss_dbm)
    return float(np.log(np.maximum(post[ok, labels[ok]], 1e-300)).mean())


SCORE_FLOOR = 1e-4
"""The least predictive probability a window's evidence is scored with, so that one
window the model rules out costs at most ``log(1e4)`` nats."""


def evidence_score(model: GaussianHMM, evidence: PlayEvidence) -> float:
    """How well ``model`` forecasts a play's oracle evidence from its RSS alone: the mean
    over the windows an oracle speaks about of the log predictive probability of what
    it said (a camera's room; a weak sensor's report, ``log sum_s p(s | rss) L(s)`` with
    its likelihood ``L`` scaled to a maximum of 1), each floored at
    :data:`SCORE_FLOOR`; 0 for a play without such a window."""
    labels = np.asarray(evidence.oracle_states)
    hard = labels != NO_LABEL
    weak_on = _weak_windows(evidence) & ~hard
    if not (hard.any() or weak_on.any()):
        return 0.0
    post = model.predict_proba(evidence.rss_dbm)
    scores = [post[hard, labels[hard]]]
    if weak_on.any():
        weak = np.asarray(evidence.weak_loglik, dtype=np.float64)[weak_on]
        likelihood = np.exp(weak - weak.max(axis=1, keepdims=True))
        scores.append((post[weak_on] * likelihood).sum(axis=1))
    return float(np.log(np.maximum(np.concatenate(scores), SCORE_FLOOR)).mean())
