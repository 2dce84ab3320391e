"""Fitting the model a localiser starts from: the Control family and the weak sensors.

One function, :func:`fit_starting_model`, for every driver: ``greenloc fit`` and
``greenloc run --train``, the live bootstrap, the SPHERE study (its Control model
and its in-sample reference), and the tests. It takes per-window arrays (RSS,
labels, the hard oracles' and the weak sensors' reports), never a dataset's
objects.

A recording with labels is fitted from its labels (the supervised fit of the
engine, :meth:`greenloc.hmm.GaussianHMM.fit`). A recording without labels is
fitted from the oracles' evidence by EM over the windows some oracle speaks
about, with the engine's E-step and M-step (:mod:`greenloc.hmm.em`), as the update methods:
the posterior of the recording under the current model with the hard oracles
pinning their windows and the weak sensors' log-likelihoods fused; windows no
oracle speaks about are left out. The EM starts from the house-wide prior (every
location gets each AP's house-wide Gaussian and hearing rate, which favours no
location, and sticky transitions) and a location that no oracle reports keeps
that prior. Before it, a weak-sensor audit (:func:`weak_reliability`) leaves out
the reports of a location that fall in windows known to be elsewhere (a label, a
hard oracle) as often as chance would have them: a motion sensor that sees the
neighbouring room, or only passers-by, would otherwise give its location the
statistics of another. Then the stay rule (:func:`stay_reliability`): a motion
sensor sees movement, not presence, so the silent windows between two of its
reports with no other oracle speaking in between are taken as the same stay and
weighed as its reports, for the locations whose stays pass the same audit (a
camera seldom sees the person elsewhere during them); without it the fit learns
a room only from the windows in which the person moves there (a third of a
bedroom's). ``docs/format.md`` (section "Fitting without labels") states the rules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Annotated

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import (
    MIN_SAMPLES,
    e_step,
    fitted_gaussians,
    start_probabilities,
    transition_rows,
)
from greenloc.hmm.model import MISSING
from greenloc.hmm.stats import SufficientStats, hearing_probabilities, one_hot
from greenloc.observations import (
    NO_LABEL,
    fit_weak_table,
    hard_evidence,
    symmetric_weak_table,
    weak_evidence,
)
from greenloc.settings import Interval, Key, OneOf, settings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

WEAK_MODELS = ("train", "symmetric", "none")
"""How the weak sensors' evidence is modelled: fitted on the training labels, a
symmetric sensor of a given hit probability, or none."""
WEAK_SMOOTHING = 1.0
"""Additive pseudo-count of the weak sensors' confusion fitted on the training labels
(or on the oracles' evidence)."""
ORACLE_EM_ITERATIONS = 10
"""Most EM iterations of the fit from the oracles' evidence."""
ORACLE_EM_TOL_DB = 0.01
"""The EM stops once no emission mean moves by more than this (dB) in an iteration."""
ORACLE_WEAK_WEIGHT = 2.0
"""Scale of the weak sensors' log-likelihoods in the E-step of the fit without labels,
chosen by nested leave-one-out cross-validation over the eight shared SPHERE
recordings among 1, 1.5, 2, 3 and 4 (2 in six of the eight outer folds), and again
with the stay rule and the variance prior among 1.5, 2 and 3 (2 in every fold;
``docs/run.md``)."""
ORACLE_SMOOTHING = 1.0
"""The transition smoothing of the fit from the oracles' evidence, in place of the
settings' (``FitSettings.smoothing``, 0.1 by default, chosen on the fit from labels):
the soft moves between covered windows are fewer and less sure than labelled ones.
Between the two, a nested leave-one-out on SPHERE chose 1 in five folds of eight
(Control within 0.1 point either way), and 0.1 costs the example home of ``greenloc
example`` 3.4 points (``docs/run.md``). The variance prior and the hearing prior are
the settings' (``std_prior``, ``hear_prior``), as in the fit from labels: with the
stay rule, the hearing prior 10 was chosen over 2 in every fold."""
WEAK_MIN_RELIABILITY = 0.5
"""The audits of the fit without labels (the camera audit's share, ``docs/format.md``):
the reports of a location less reliable than this against the labels and hard
oracles (:func:`weak_reliability`) are left out of its E-step, and the silent windows
between two reports of a location are weighed as its reports only where its stays
are at least this reliable (:func:`stay_reliability`)."""
PRIORS = ("house-wide", "path-loss")
"""The prior of a (location, AP) pair without evidence: the AP's house-wide Gaussian,
or the path loss from the positions fitted on the learned pairs."""
SOURCES = ("labels", "oracles", "labels+oracles", "prior")
"""Where a location's statistics come from (:attr:`LocationEvidence.source`)."""


@settings
class FitSettings:
    """How the starting model is fitted.

    Attributes
    ----------
    min_std_db : float
        Floor on the emission standard deviations (dB).
    smoothing : float
        Additive pseudo-count of the transition matrix (default 0.1).
    weak_model : {"train", "symmetric", "none"}
        The weak sensors' evidence model (:data:`WEAK_MODELS`).
    weak_hit_prob : float
        Hit probability of the symmetric weak sensor (``weak_model="symmetric"``).
    missing : {"ignore", "hear"}
        The emission family: a missing reading left out, or evidence (each AP's
        hearing probability per location; ``docs/hmm.md``). Default ``"hear"``, the
        winner of the cross-validation in ``docs/adaptation.md`` section 10.
    hear_prior : float
        Windows the AP's house-wide hearing rate is worth in each location's
        hearing probability (``missing="hear"``; default 10).
    std_prior : float
        Readings the AP's pooled within-location variance is worth in each location's
        variance (:func:`~greenloc.hmm.stats.shrunk_variances`; default 1000: a
        location fitted from few windows gets the AP's typical spread, not a narrow
        one of its own). This default, ``smoothing`` 0.1 and ``hear_prior`` 10 won a
        nested leave-one-recording-out cross-validation of the fit from labels on
        the SPHERE recordings (``docs/adaptation.md`` section 12). The fit from the
        oracles' evidence (any recording without labels) uses ``std_prior`` and
        ``hear_prior`` too, with its own smoothing, :data:`ORACLE_SMOOTHING`.
    """

    weak_model: Annotated[str, Key(str, OneOf(WEAK_MODELS), "the weak sensors' (PIRs') "
                                   "evidence model: their confusion from the training labels "
                                   "(train), a symmetric table (symmetric) or none")] = "train"
    weak_hit_prob: Annotated[float, Key(float, Interval(0.0, 1.0, low_open=True,
                                                        high_open=True),
                                        "hit probability of the symmetric weak-sensor "
                                        "model")] = 0.8
    min_std_db: Annotated[float, Key(float, Interval(0.01, 100.0), "floor of the "
                                     "emission standard deviations (dB)")] = 1.0
    smoothing: Annotated[float, Key(float, Interval(0.0, 1e6), "pseudo-count of the "
                                    "transitions")] = 0.1
    missing: Annotated[str, Key(str, OneOf(MISSING), "the emission family: a missing "
                                "reading left out (ignore) or evidence, each AP's hearing "
                                "probability per location (hear; docs/hmm.md)")] = "hear"
    hear_prior: Annotated[float, Key(float, Interval(1e-6, 1e6), "windows the AP's "
                                     "house-wide hearing rate is worth in each location's "
                                     "hearing probability")] = 10.0
    std_prior: Annotated[float, Key(float, Interval(0.0, 1e6), "readings the AP's pooled "
                                    "within-location variance is worth in each location's "
                                    "variance (0: each location's own)")] = 1000.0


@dataclass(frozen=True)
class LocationEvidence:
    """What the fit had for one location.

    Attributes
    ----------
    label_windows : int
        Labelled windows holding RSS (recordings with labels).
    oracle_windows : float
        Windows holding RSS that the oracles' evidence gave the location in the
        recordings without labels: the posterior mass of the oracle-covered windows
        (a camera's window counts one, a motion sensor's window, or a silent window
        of a stay its reports bracket, its share).
    weak_reliability : float or None
        The reliability of the weak reports of the location against the known
        windows (:func:`weak_reliability`) in a fit without labels; None where it
        was not measured (a fit from labels alone, no report, nothing known).
    """

    label_windows: int = 0
    oracle_windows: float = 0.0
    weak_reliability: float | None = None

    @property
    def weak_used(self) -> bool:
        """Whether the weak reports of the location taught the fit (not left out by the
        weak-sensor audit)."""
        return self.weak_reliability is None or \
            self.weak_reliability >= WEAK_MIN_RELIABILITY

    @property
    def source(self) -> str:
        """``"labels"``, ``"oracles"``, ``"labels+oracles"`` or ``"prior"`` (no evidence:
        the house-wide statistics, :data:`SOURCES`)."""
        parts = [name for name, n in (("labels", self.label_windows),
                                      ("oracles", self.oracle_windows)) if n > 0]
        return "+".join(parts) or "prior"

    @property
    def windows(self) -> float:
        """All the windows the location got (labelled and from the oracles)."""
        return self.label_windows + self.oracle_windows


@dataclass(frozen=True, eq=False)
class StartingModel:
    """A fitted starting point: the HMM, the weak sensors' log-likelihood table
    (``(N, N)``, row = the reported location; None without weak evidence), per
    location the evidence it was fitted from, and the prior of the pairs without
    evidence (:data:`PRIORS`: ``"path-loss"`` where it could be fitted)."""

    model: GaussianHMM
    weak_table: FloatArray | None
    evidence: tuple[LocationEvidence, ...] = ()
    prior: str = "house-wide"

    @property
    def unseen(self) -> list[int]:
        """Locations without evidence (their statistics are the prior)."""
        return [j for j, e in enumerate(self.evidence) if e.source == "prior"]


def fit_model_family(rss_dbm: Sequence[FloatArray], labels: Sequence[IntArray], n_states: int,
                     settings: FitSettings) -> GaussianHMM:
    """The supervised fit of the Control family on labelled windows (one array pair per
    recording: RSS (T, M), labels (T,))."""
    model = GaussianHMM(min_std_db=settings.min_std_db, smoothing=settings.smoothing,
                        missing=settings.missing, hear_prior=settings.hear_prior,
                        std_prior=settings.std_prior)
    return model.fit(list(rss_dbm), list(labels), n_states=n_states)


def fit_weak_sensors(weak_states: Sequence[IntArray], labels: Sequence[IntArray],
                     n_states: int, settings: FitSettings) -> FloatArray | None:
    """The weak sensors' table as ``settings.weak_model`` asks (None for ``"none"``)."""
    if settings.weak_model == "train":
        return fit_weak_table(list(weak_states), list(labels), n_states, WEAK_SMOOTHING)
    if settings.weak_model == "symmetric":
        return symmetric_weak_table(n_states, settings.weak_hit_prob)
    return None


def fit_starting_model(rss_dbm: Sequence[FloatArray], labels: Sequence[IntArray],
                       weak_states: Sequence[IntArray], n_states: int,
                       settings: FitSettings | None = None, *,
                       oracle_states: Sequence[IntArray] | None = None,
                       coords_m: ArrayLike | None = None,
                       ap_positions_m: Sequence[Sequence[float] | None] | None = None
                       ) -> StartingModel:
    """The model and the weak sensors' table fitted on recordings, with labels or not.

    Parameters
    ----------
    rss_dbm, labels, weak_states : sequences of arrays, one per recording
        Per window: the RSS (T, M), the labelled location (T,) (all ``NO_LABEL``
        for a recording without labels) and the location a weak sensor reported
        (T,) (``NO_LABEL`` where none).
    n_states : int
        Number of locations.
    settings : FitSettings, optional
        Variance floor, smoothing, weak-sensor model (defaults: :class:`FitSettings`).
    oracle_states : sequence of arrays (T,), optional
        Per window, the location a hard oracle (a camera, a user's correction)
        reported, ``NO_LABEL`` where none. Used for the recordings without labels
        only: a recording with labels is fitted from its labels (they win).
    coords_m, ap_positions_m : optional
        The locations' points (N, 3) and each AP's position (or None) in metres:
        with both, a location or pair without evidence gets a path-loss prior
        fitted on the learned pairs instead of the house-wide Gaussian (fit without
        labels only).

    Returns
    -------
    StartingModel
        When every recording has labels, the supervised fit (as before oracles
        could teach it). Otherwise EM over the oracle-covered windows of the
        recordings without labels (with the silent windows of the stays their
        motion sensors' reports bracket, where the stays pass the audit), with the
        labelled windows of the others held fixed (the module notes); a location no
        label and no oracle covers keeps the house-wide prior. ``evidence`` says
        what each location got.

    Raises
    ------
    GreenlocError
        For arrays of the wrong shapes or values, and when no recording has a label
        or any oracle evidence (nothing to fit on).
    """
    cfg = settings or FitSettings()
    recordings = _recordings(rss_dbm, labels, weak_states, oracle_states, n_states)
    if all(r.labelled for r in recordings):
        return StartingModel(fit_model_family(rss_dbm, labels, n_states, cfg),
                             fit_weak_sensors(weak_states, labels, n_states, cfg),
                             _evidence(recordings, [None] * len(recordings), n_states))
    distances = None
    if coords_m is not None and ap_positions_m is not None:
        if len(ap_positions_m) != recordings[0].rss_dbm.shape[1] or \
                np.shape(coords_m) != (n_states, 3):
            raise GreenlocError(f"coords_m must be ({n_states}, 3) and ap_positions_m list "
                                f"one position (or None) per AP "
                                f"({recordings[0].rss_dbm.shape[1]})")
        distances = log_distances(coords_m, ap_positions_m)
    return _fit_from_evidence(recordings, n_states, cfg, distances)


# -------------------------------------------------------------- without labels


@dataclass(frozen=True, eq=False)
class _Recording:
    """One recording's windows as the fit uses them: ``weak`` the weak reports its
    E-step fuses (those the audit kept, and the silent windows of the stays they
    bracket), ``reported`` the sensors' own, all of them (the weak table learns from
    these)."""

    rss_dbm: FloatArray
    labels: IntArray
    weak: IntArray
    hard: IntArray
    reported: IntArray = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        if self.reported is None:
            object.__setattr__(self, "reported", self.weak)

    @property
    def known(self) -> IntArray:
        """The location each window is known to be in: its label in a labelled
        recording, the hard oracles' elsewhere, ``NO_LABEL`` where none."""
        return self.labels if self.labelled else self.hard

    @property
    def labelled(self) -> bool:
        return bool((self.labels != NO_LABEL).any())

    @property
    def heard(self) -> NDArray[np.bool_]:
        """Windows holding a reading of some AP."""
        return np.asarray(~np.isnan(self.rss_dbm).all(axis=1))


def _recordings(rss_dbm: Sequence[FloatArray], labels: Sequence[IntArray],
                weak_states: Sequence[IntArray], oracle_states: Sequence[IntArray] | None,
                n_states: int) -> list[_Recording]:
    """The recordings' arrays, checked."""
    n_rec = len(rss_dbm)
    hard = list(oracle_states) if oracle_states is not None else [None] * n_rec
    if n_rec == 0:
        raise GreenlocError("the fit needs at least one recording")
    if not (len(labels) == len(weak_states) == len(hard) == n_rec):
        raise GreenlocError(f"the fit got {n_rec} RSS arrays, {len(labels)} label arrays, "
                            f"{len(weak_states)} weak-sensor arrays and {len(hard)} oracle "
                            "arrays: give one of each per recording")
    if not (isinstance(n_states, int | np.integer) and n_states >= 1):
        raise GreenlocError(f"n_states must be an integer >= 1, got {n_states!r}")
    out: list[_Recording] = []
    for i in range(n_rec):
        x = np.asarray(rss_dbm[i], dtype=np.float64)
        if x.ndim != 2 or x.shape[0] < 1 or (out and x.shape[1] != out[0].rss_dbm.shape[1]):
            raise GreenlocError(f"recording {i}: RSS must be (T, M) with T >= 1 and the APs of "
                                f"the others, got {x.shape}")
        if np.isinf(x).any():
            raise GreenlocError(f"recording {i}: RSS holds inf; use NaN for a missing reading")
        t = x.shape[0]
        arrays = []
        for what, a in (("labels", labels[i]), ("weak_states", weak_states[i]),
                        ("oracle_states", hard[i])):
            v = np.full(t, NO_LABEL, dtype=np.int64) if a is None else np.asarray(a)
            if v.shape != (t,) or (v.size and not np.issubdtype(v.dtype, np.integer)) or \
                    ((v < NO_LABEL) | (v >= n_states)).any():
                raise GreenlocError(f"recording {i}: {what} must be ({t},) location indices in "
                                    f"[0, {n_states}) or {NO_LABEL}")
            arrays.append(v.astype(np.int64))
        out.append(_Recording(x, *arrays))
    return out


def weak_reliability(known: Sequence[IntArray], weak_states: Sequence[IntArray],
                     n_states: int) -> FloatArray:
    """Per location r, how much more rarely the weak reports of r fall in windows known
    to be elsewhere than chance would have them: ``1 - k_r / e_r``, clipped to [0, 1],
    for ``k_r`` reports of r in windows whose known location (a label, a hard oracle)
    is another, and ``e_r = sum n_r p_r`` over the recordings, ``n_r`` the recording's
    reports of r and ``p_r`` its share of windows known to be in a location other
    than r (per recording: a labelled recording is known almost everywhere, one
    with cameras only where they see). 1: r is never reported while the person is
    known to be elsewhere; 0: no better than chance. NaN where it cannot be measured
    (no report of r, or no window known to be elsewhere).

    Parameters
    ----------
    known, weak_states : sequences of arrays (T,), one pair per recording
        The known location of each window and the weak sensors' report (``NO_LABEL``
        where none).
    n_states : int
        Number of locations.
    """
    expected = np.zeros(n_states)
    elsewhere = np.zeros(n_states)
    for loc, weak in zip(known, weak_states, strict=True):
        on = weak != NO_LABEL
        off = on & (loc != NO_LABEL) & (loc != weak)
        np.add.at(elsewhere, weak[off], 1.0)
        known_in = np.bincount(loc[loc != NO_LABEL], minlength=n_states).astype(np.float64)
        share = (known_in.sum() - known_in) / max(loc.size, 1)
        expected += np.bincount(weak[on], minlength=n_states) * share
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.clip(1.0 - elsewhere / expected, 0.0, 1.0)
    return np.asarray(np.where(expected > 0, out, np.nan), dtype=np.float64)


def _audited(recordings: Sequence[_Recording], n_states: int
             ) -> tuple[list[_Recording], FloatArray]:
    """The weak-sensor audit: the reports of a location whose reliability
    (:func:`weak_reliability`) is below :data:`WEAK_MIN_RELIABILITY` are left out of
    the E-step (kept for the weak table)."""
    reliability = weak_reliability([r.known for r in recordings],
                                   [r.weak for r in recordings], n_states)
    drop = np.nan_to_num(reliability, nan=1.0) < WEAK_MIN_RELIABILITY
    if not drop.any():
        return list(recordings), reliability
    return [r if r.labelled else
            replace(r, weak=np.where(drop[np.maximum(r.weak, 0)], NO_LABEL, r.weak)
                    .astype(np.int64), reported=r.weak) for r in recordings], reliability


def bracketed(weak_states: IntArray, hard_states: IntArray | None = None) -> IntArray:
    """Per window, the location whose weak reports bracket it: the window lies between
    two consecutive reports, both a weak report of that location, with no report in
    between; ``NO_LABEL`` elsewhere (and at the reports themselves).

    Parameters
    ----------
    weak_states : array (T,)
        The location a weak sensor reported in each window, ``NO_LABEL`` where none.
    hard_states : array (T,), optional
        The location a hard oracle reported, ``NO_LABEL`` where none. With it a hard
        report is a report too: it ends a bracket (a camera that sees the person
        says where they are) and cannot open or close one (a window a hard oracle
        reports is no motion sensor's report). Without it the hard reports are
        ignored (the windows :func:`stay_reliability` checks against them).

    Returns
    -------
    ndarray (T,)
        The bracketing location of each window, ``NO_LABEL`` where none.
    """
    weak = np.asarray(weak_states, dtype=np.int64)
    hard = np.full(weak.shape, NO_LABEL, dtype=np.int64) if hard_states is None \
        else np.asarray(hard_states, dtype=np.int64)
    report = np.where(hard != NO_LABEL, hard, weak)
    t = np.arange(weak.size)
    reported = report != NO_LABEL
    before = np.maximum.accumulate(np.where(reported, t, -1))
    after = np.minimum.accumulate(np.where(reported, t, weak.size)[::-1])[::-1]
    inside = np.flatnonzero(~reported & (before >= 0) & (after < weak.size))
    a, b = before[inside], after[inside]
    same = (report[a] == report[b]) & (hard[a] == NO_LABEL) & (hard[b] == NO_LABEL)
    out = np.full(weak.shape, NO_LABEL, dtype=np.int64)
    out[inside[same]] = report[a[same]]
    return out


def stay_reliability(known: Sequence[IntArray], weak_states: Sequence[IntArray],
                     n_states: int) -> FloatArray:
    """Per location r, how well the silent windows between two consecutive weak reports
    of r (:func:`bracketed`, the hard reports ignored) hold the person in r: the
    weak-sensor audit (:func:`weak_reliability`) of those windows as if r's sensor
    had reported them. 1: the person is never known elsewhere between two reports of
    r (a motion sensor that misses a still person, such as one asleep); near 0: the
    person is known elsewhere there as often as anywhere (a sensor that reports
    nearly every window of r, whose silence means they left). NaN where it cannot be
    measured.

    Parameters
    ----------
    known, weak_states : sequences of arrays (T,), one pair per recording
        The known location of each window (a label, a hard oracle) and the weak
        sensors' report (``NO_LABEL`` where none).
    n_states : int
        Number of locations.

    Returns
    -------
    ndarray (N,)
        The reliability of each location's stays, in [0, 1] or NaN.
    """
    return weak_reliability(known, [bracketed(w) for w in weak_states], n_states)


def _with_stays(recordings: Sequence[_Recording], n_states: int) -> list[_Recording]:
    """The stay rule: in each recording without labels, the silent windows its weak
    reports of a location bracket (:func:`bracketed`, with its hard reports) join the
    E-step as that location's reports, for the locations whose stays are at least
    :data:`WEAK_MIN_RELIABILITY` reliable (:func:`stay_reliability`; an unmeasured one
    is not extended). The weak table keeps learning from the sensors' own reports."""
    reliability = stay_reliability([r.known for r in recordings],
                                   [r.weak for r in recordings], n_states)
    holds = np.nan_to_num(reliability, nan=0.0) >= WEAK_MIN_RELIABILITY
    out = []
    for r in recordings:
        stay = bracketed(r.weak, r.hard)
        extend = (stay != NO_LABEL) & holds[np.maximum(stay, 0)] & (not r.labelled)
        out.append(replace(r, weak=np.where(extend, stay, r.weak).astype(np.int64))
                   if extend.any() else r)
    return out


def _fit_from_evidence(recordings: Sequence[_Recording], n_states: int,
                       cfg: FitSettings, log_distance: FloatArray | None = None
                       ) -> StartingModel:
    """EM over the oracle-covered windows (the module notes)."""
    cfg = replace(cfg, smoothing=ORACLE_SMOOTHING)
    weak_used = cfg.weak_model != "none"
    reliability = np.full(n_states, np.nan)
    if weak_used:
        recordings, reliability = _audited(recordings, n_states)
        recordings = _with_stays(recordings, n_states)
    covered = np.zeros(n_states, dtype=bool)
    for r in recordings:
        if r.labelled:
            covered[r.labels[r.labels != NO_LABEL]] = True
        else:
            covered[r.hard[r.hard != NO_LABEL]] = True
            if weak_used:
                covered[r.weak[r.weak != NO_LABEL]] = True
    if not covered.any():
        raise GreenlocError("nothing to fit on: no recording has a label, a hard oracle's "
                            "detection or (with weak_model other than 'none') a weak "
                            "sensor's report")
    prior = _HousePrior.of(np.concatenate([r.rss_dbm for r in recordings]), cfg.min_std_db,
                           log_distance)
    table = _initial_weak_table(n_states, cfg)
    model = prior.model(n_states, cfg)
    resps: list[FloatArray | None] = [None] * len(recordings)
    for _ in range(ORACLE_EM_ITERATIONS):
        resps = [None if r.labelled else _responsibilities(model, r, table) for r in recordings]
        previous = model
        model, kind = _m_step(recordings, resps, covered, prior, n_states, cfg)
        if cfg.weak_model == "train":
            table = _weak_table(recordings, resps, covered, n_states)
        if _converged(previous, model):
            break
    resps = [None if r.labelled else _responsibilities(model, r, table) for r in recordings]
    evidence = _evidence(recordings, resps, n_states, covered)
    return StartingModel(model, table, tuple(
        replace(e, weak_reliability=None if np.isnan(q) else float(q))
        for e, q in zip(evidence, reliability, strict=True)), kind)


@dataclass(frozen=True)
class _HousePrior:
    """The house-wide statistics of every window: each AP's pooled Gaussian (NaN for an
    AP never heard) and hearing rate; with the locations' and APs' positions, the
    path-loss term ``10 log10(max(d, 1 m))`` of each (location, AP) pair (NaN for an AP
    without a position)."""

    mean_dbm: FloatArray
    std_db: FloatArray
    hear_rate: FloatArray
    log_distance: FloatArray | None = None

    def fill(self, mean: FloatArray, std: FloatArray, ok: NDArray[np.bool_], n_states: int
             ) -> tuple[FloatArray, FloatArray, str]:
        """Means and standard deviations (N, M) for the pairs without evidence (``~ok``):
        the house-wide Gaussian, or, where the positions are known and the learned
        pairs fit a path loss (``mean = a_k - n 10 log10 d``, one ``a_k`` per AP, one
        exponent ``n > 0`` shared, least squares), the path loss's mean with the AP's
        median learned standard deviation. The third value names the prior
        (:data:`PRIORS`)."""
        means = np.tile(self.mean_dbm, (n_states, 1))
        stds = np.tile(self.std_db, (n_states, 1))
        fit = None if self.log_distance is None else _path_loss(self.log_distance, mean, ok)
        if fit is None:
            return means, stds, "house-wide"
        predicted, fitted_aps = fit
        for k in np.flatnonzero(fitted_aps):
            means[:, k] = predicted[:, k]
            stds[:, k] = float(np.median(std[ok[:, k], k]))
        return means, stds, "path-loss"

    @classmethod
    def of(cls, x: FloatArray, min_std_db: float,
           log_distance: FloatArray | None = None) -> _HousePrior:
        heard = ~np.isnan(x)
        count = heard.sum(axis=0)
        x0 = np.where(heard, x, 0.0)
        some = count > 0
        mean = np.divide(x0.sum(axis=0), count, out=np.full(x.shape[1], np.nan), where=some)
        var = np.divide((x0 * x0).sum(axis=0), count, out=np.zeros(x.shape[1]),
                        where=some) - np.nan_to_num(mean) ** 2
        std = np.maximum(np.sqrt(np.maximum(var, 0.0)), min_std_db)
        rate = (count + 1.0) / (x.shape[0] + 2.0)
        return cls(mean, std, rate, log_distance)

    def model(self, n_states: int, cfg: FitSettings) -> GaussianHMM:
        """The model the EM starts from: every location alike."""
        means = np.tile(self.mean_dbm, (n_states, 1))
        stds = np.tile(self.std_db, (n_states, 1))
        hear = np.tile(self.hear_rate, (n_states, 1)) if cfg.missing == "hear" else None
        return _build(np.full(n_states, 1.0 / n_states),
                      _transitions(np.zeros((n_states, n_states)), cfg.smoothing),
                      means, stds, hear, cfg)


def _path_loss(log_distance: FloatArray, mean: FloatArray, ok: NDArray[np.bool_]
               ) -> tuple[FloatArray, NDArray[np.bool_]] | None:
    """The path loss fitted on the learned pairs with positions: the predicted means
    (N, M) and the APs it fitted (those with a position and a learned pair), or None
    when it cannot be fitted (fewer pairs than unknowns plus one, or an exponent that
    is not positive: RSS that does not fall with distance)."""
    use = ok & np.isfinite(log_distance) & np.isfinite(mean)
    aps = np.flatnonzero(use.any(axis=0))
    if aps.size == 0 or int(use.sum()) < aps.size + 2:
        return None
    rows, cols = np.nonzero(use)
    design = np.zeros((rows.size, aps.size + 1))
    design[np.arange(rows.size), np.searchsorted(aps, cols)] = 1.0
    design[:, -1] = -log_distance[rows, cols]
    coef, *_ = np.linalg.lstsq(design, mean[rows, cols], rcond=None)
    exponent = float(coef[-1])
    if not (exponent > 0 and np.isfinite(coef).all()):
        return None
    predicted = np.full(mean.shape, np.nan)
    predicted[:, aps] = coef[:-1][None, :] - exponent * log_distance[:, aps]
    fitted = np.zeros(mean.shape[1], dtype=bool)
    fitted[aps] = True
    return predicted, fitted


def log_distances(coords_m: ArrayLike, ap_positions_m: Sequence[Sequence[float] | None]
                  ) -> FloatArray:
    """(N, M) ``10 log10(max(d, 1 m))`` between each location and each AP, NaN for an AP
    without a position: the path-loss term of the prior."""
    coords = np.asarray(coords_m, dtype=np.float64)
    out = np.full((coords.shape[0], len(ap_positions_m)), np.nan)
    for k, pos in enumerate(ap_positions_m):
        if pos is None:
            continue
        d = np.linalg.norm(coords - np.asarray(pos, dtype=np.float64)[None, :], axis=1)
        out[:, k] = 10.0 * np.log10(np.maximum(d, 1.0))
    return out


def _build(startprob: FloatArray, transmat: FloatArray, means: FloatArray, stds: FloatArray,
           hearing: FloatArray | None, cfg: FitSettings) -> GaussianHMM:
    return GaussianHMM.from_params(startprob, transmat, means, stds, hearprob=hearing,
                                   min_std_db=cfg.min_std_db, smoothing=cfg.smoothing,
                                   missing=cfg.missing, hear_prior=cfg.hear_prior,
                                   std_prior=cfg.std_prior)


def _initial_weak_table(n_states: int, cfg: FitSettings) -> FloatArray | None:
    """The weak sensors' table of the first E-step: the symmetric sensor of
    ``weak_hit_prob`` (``"train"`` then learns it from the evidence)."""
    if cfg.weak_model == "none":
        return None
    if n_states == 1:
        return np.zeros((1, 1))
    return symmetric_weak_table(n_states, cfg.weak_hit_prob)


def _responsibilities(model: GaussianHMM, rec: _Recording, table: FloatArray | None
                      ) -> FloatArray:
    """The update methods' E-step on one recording: the posterior with the hard oracles
    pinned and the weak evidence fused (scaled by :data:`ORACLE_WEAK_WEIGHT`), zero
    rows for windows no oracle speaks about (the engine's :func:`~greenloc.hmm.em.e_step`
    on the fused evidence)."""
    fused = hard_evidence(rec.hard, model.n_states)
    use = rec.hard != NO_LABEL
    if table is not None:
        fused = fused + ORACLE_WEAK_WEIGHT * weak_evidence(rec.weak, table)
        use = use | (rec.weak != NO_LABEL)
    return e_step(model, rec.rss_dbm, fused, use)


def _weights(rec: _Recording, resp: FloatArray | None, covered: NDArray[np.bool_]
             ) -> FloatArray:
    """Per window and location, the weight the window gives the location: its label,
    or its responsibility restricted to the covered locations."""
    if resp is None:
        return one_hot(rec.labels, covered.size)
    return np.asarray(resp * covered[None, :], dtype=np.float64)


def _m_step(recordings: Sequence[_Recording], resps: Sequence[FloatArray | None],
            covered: NDArray[np.bool_], prior: _HousePrior, n_states: int,
            cfg: FitSettings) -> tuple[GaussianHMM, str]:
    """The engine's M-step on the weighted windows (:mod:`greenloc.hmm.em`): per
    (location, AP) the weighted Gaussian where it holds at least the engine's
    :data:`~greenloc.hmm.em.MIN_SAMPLES` readings, its variance shrunk towards the AP's
    pooled within-location variance by ``cfg.std_prior`` readings (as the fit from
    labels), else the prior's (:meth:`_HousePrior.fill`); the hearing probabilities by
    the engine's rule; the transitions (:func:`_transitions`) and the start from the
    weighted moves. The second value names the prior of the pairs without evidence."""
    stats = SufficientStats.empty(n_states, recordings[0].rss_dbm.shape[1])
    for rec, resp in zip(recordings, resps, strict=True):
        stats = stats + SufficientStats.from_weights(rec.rss_dbm, _weights(rec, resp, covered))
    kinds: list[str] = []

    def fallback(mean: FloatArray, std: FloatArray, ok: NDArray[np.bool_]
                 ) -> tuple[FloatArray, FloatArray]:
        means, stds, kind = prior.fill(mean, std, ok, n_states)
        kinds.append(kind)
        return means, stds

    means, stds = fitted_gaussians(stats.emissions, fallback, min_samples=MIN_SAMPLES,
                                   std_prior=cfg.std_prior, min_std_db=cfg.min_std_db)
    hearing = hearing_probabilities(stats.emissions, cfg.hear_prior) \
        if cfg.missing == "hear" else None
    return _build(start_probabilities(stats.first, cfg.smoothing),
                  _transitions(stats.moves, cfg.smoothing), means, stds, hearing,
                  cfg), kinds[0]


def _transitions(moves: FloatArray, smoothing: float) -> FloatArray:
    """Rows of (weighted) moves plus a prior row worth ``smoothing`` moves per location
    (the engine's :func:`~greenloc.hmm.em.transition_rows`): the house-wide share of
    staying put on the diagonal (Laplace-smoothed), the rest spread evenly, so that a
    location with no evidence is as sticky as the house."""
    n = moves.shape[0]
    if n == 1:
        return np.ones((1, 1))
    stay = (float(np.trace(moves)) + 1.0) / (float(moves.sum()) + 2.0)
    prior = np.full((n, n), (1.0 - stay) / (n - 1))
    np.fill_diagonal(prior, stay)
    return transition_rows(moves, max(smoothing, 1e-6) * n * prior)


def _weak_table(recordings: Sequence[_Recording], resps: Sequence[FloatArray | None],
                covered: NDArray[np.bool_], n_states: int) -> FloatArray:
    """log P(weak sensor reports r | person in j) from the weighted windows where a weak
    sensor fired (:func:`~greenloc.observations.fit_weak_table` with soft labels)."""
    counts = np.full((n_states, n_states), WEAK_SMOOTHING)
    for rec, resp in zip(recordings, resps, strict=True):
        w = _weights(rec, resp, covered)
        fired = rec.reported != NO_LABEL
        np.add.at(counts, rec.reported[fired], w[fired])
    return np.asarray(np.log(counts / counts.sum(axis=0, keepdims=True)), dtype=np.float64)


def _converged(before: GaussianHMM, after: GaussianHMM) -> bool:
    delta = np.abs(np.nan_to_num(after.means_) - np.nan_to_num(before.means_))
    return bool(delta.max() <= ORACLE_EM_TOL_DB)


def _evidence(recordings: Sequence[_Recording], resps: Sequence[FloatArray | None],
              n_states: int, covered: NDArray[np.bool_] | None = None
              ) -> tuple[LocationEvidence, ...]:
    """Per location, the labelled windows and the oracles' windows holding RSS."""
    labelled = np.zeros(n_states, dtype=np.int64)
    oracle = np.zeros(n_states)
    for rec, resp in zip(recordings, resps, strict=True):
        heard = rec.heard
        if resp is None:
            lab = rec.labels[heard & (rec.labels != NO_LABEL)]
            labelled += np.bincount(lab, minlength=n_states)
        else:
            assert covered is not None
            oracle += (resp[heard] * covered[None, :]).sum(axis=0)
    return tuple(LocationEvidence(int(a), float(b)) for a, b in zip(labelled, oracle,
                                                                    strict=True))
