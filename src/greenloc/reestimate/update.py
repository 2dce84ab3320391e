"""The paper's weighted single-step re-estimation (one EM iteration).

Each state's Gaussian per AP is blended with the Gaussian of the samples assigned
to it by moment matching::

    mu'  = (1 - w) mu + w m
    var' = (1 - w)(var + mu^2) + w (s2 + m^2) - mu'^2

with ``w`` the oracle weight and ``m``, ``s2`` the (responsibility-weighted) mean
and variance of the samples, NaN readings left out.

Transition rows with labelled consecutive steps are blended with the normalised
counts of those moves, ``row' = (1 - w_i) row + w_i counts_i / n_i``, where
``w_i = w n_i / (n_i + kappa)``: the play's ``n_i`` moves out of state ``i`` are
weighed against ``kappa`` pseudo-counts standing for the old row. ``kappa = 0``
gives the plain blend by ``w``; the default ``kappa = 10`` keeps a row from being
overwritten by the handful of moves that one play holds for it (see
``docs/reestimation.md``).

A model with hearing probabilities (``missing="hear"``) blends them the same way
with the play's hearing rate: per state and AP, ``r = heard / listened`` over the
play's (responsibility-weighted) windows in which the AP was listening (it heard
at least once in the play), ``p' = (1 - w_h) p + w_h r`` with ``w_h = w L / (L +
kappa_h)``, ``L`` the listened windows and ``kappa_h = hear_pseudocounts`` the
windows the old probability is worth (``math.inf``: hearing kept). An AP the
update brings into the model (a NaN column of the means learned) starts, in every
state, from the play's house-wide hearing rate of the AP (Laplace-smoothed, as the
fit's: one play that always heard it must not make a miss impossible), as its
Gaussian starts from the play's house-wide Gaussian, so that it favours no state
without samples.
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import blend, gaussian_update, transition_rows
from greenloc.hmm.kernel_cache import kernel
from greenloc.hmm.stats import (
    GaussianStats,
    clip_hearing,
    house_rate,
    listening_aps,
    one_hot,
)
from greenloc.observations import NO_LABEL
from greenloc.reestimate.rules import Bounded
from greenloc.settings import Flag, Key, settings

FloatArray = NDArray[np.float64]

HEAR_PSEUDOCOUNTS = math.inf
"""Default of ``hear_pseudocounts`` (chosen by cross-validation:
``docs/adaptation.md`` section 11)."""


_POSITIVE = Bounded(0.0, math.inf, low_open=True, words="positive")
_NON_NEGATIVE = Bounded(0.0, math.inf, words=">= 0")


@settings
class ReestimationConfig:
    """Parameters of the weighted update: each field's :class:`~greenloc.settings.Key`
    gives its range and what it is (the paper's options' table of
    ``docs/reestimation.md`` is made from them), checked when one is built.

    ``weight`` is the paper's oracle weight ``w``. The pseudo-counts weigh the old
    model against the play's evidence: a transition row with ``n`` labelled moves in
    the play is blended with weight ``weight * n / (n + kappa)``, a (state, AP) pair
    whose samples carry responsibility ``n`` with ``weight * n / (n + kappa_e)`` (0, the
    default, blends every updated pair with ``weight``, as the paper's update does), and
    a pair's hearing probability likewise against the play's hearing rate once its
    listened windows carry at least ``min_mass`` (``math.inf``: hearing kept; 0 blends
    with ``weight``). With ``keep_zero_transitions`` a zero of ``transmat_`` stays zero
    (a count there, from a faulty label, is dropped).
    """

    weight: Annotated[float, Key(float, Bounded(0.0, 1.0, label="oracle weight"), "oracle "
                                 "weight w: how much of the new samples' Gaussian enters "
                                 "the model (the paper's value)")] = 0.7
    var_floor_db2: Annotated[float, Key(float, _POSITIVE, "floor on the updated emission "
                                        "variances (dB^2)")] = 1.0
    min_mass: Annotated[float, Key(float, _POSITIVE, "responsibility a (state, AP) pair's "
                                   "samples need to be updated (1: one hard-labelled "
                                   "reading)")] = 1.0
    update_transitions: Annotated[bool, Key(bool, Flag(), "blend transition rows with the "
                                            "labelled consecutive steps")] = True
    keep_zero_transitions: Annotated[bool, Key(bool, Flag(), "never give probability to a "
                                               "move the model holds impossible")] = True
    transition_pseudocounts: Annotated[float, Key(float, _NON_NEGATIVE, "kappa: moves the "
                                                  "old transition row is worth (0: every "
                                                  "row blended with weight)")] = 10.0
    emission_pseudocounts: Annotated[float, Key(float, _NON_NEGATIVE, "kappa_e: readings "
                                                "the old Gaussian of a (state, AP) pair is "
                                                "worth (0: blended with weight)")] = 0.0
    hear_pseudocounts: Annotated[float, Key(float, Bounded(
        0.0, math.inf, words=">= 0 (inf: hearing kept)"), "windows the old hearing "
        "probability of a (state, AP) pair is worth (missing = \"hear\"; inf: hearing "
        "kept)")] = HEAR_PSEUDOCOUNTS


def weighted_update(model: GaussianHMM, rss_dbm: FloatArray, *,
                    labels: NDArray[np.int64] | None = None,
                    responsibilities: FloatArray | None = None,
                    transition_labels: NDArray[np.int64] | None = None,
                    config: ReestimationConfig | None = None) -> GaussianHMM:
    """Return a new model: ``model`` re-estimated from one play's samples.

    Parameters
    ----------
    model : GaussianHMM
        The model before the update (left unchanged).
    rss_dbm : ndarray (T, M)
        The play's RSS, NaN where missing.
    labels : ndarray (T,), optional
        Hard labels (``NO_LABEL`` where none): emissions and transitions.
    responsibilities : ndarray (T, N), optional
        Soft labels instead of ``labels``: per-step state weights in [0, 1] (for
        example the oracle-fused posterior of the play). Emissions only, unless
        ``transition_labels`` are given.
    transition_labels : ndarray (T,), optional
        Hard labels for the transition update when ``responsibilities`` are used
        (default: ``labels``).
    config : ReestimationConfig, optional
        Weight, variance floor and options.
    """
    cfg = config or ReestimationConfig()
    x = np.asarray(rss_dbm, dtype=np.float64)
    n_states, n_aps = model.n_states, model.n_aps
    if x.ndim != 2 or x.shape[1] != n_aps:
        raise GreenlocError(f"rss_dbm must be (T, {n_aps}), got shape {x.shape}")
    if (labels is None) == (responsibilities is None):
        raise GreenlocError("pass exactly one of labels= (hard) or responsibilities= (soft)")
    if labels is not None:
        labels = np.asarray(labels)
        resp = one_hot(labels, n_states)  # checks the labels
        if transition_labels is None:
            transition_labels = labels
    else:
        resp = np.asarray(responsibilities, dtype=np.float64)
        if resp.shape != (x.shape[0], n_states):
            raise GreenlocError(
                f"responsibilities must be ({x.shape[0]}, {n_states}), got {resp.shape}")
        if not np.all(np.isfinite(resp)) or (resp < 0).any():
            raise GreenlocError("responsibilities must be finite and non-negative")
    if resp.shape[0] != x.shape[0]:
        raise GreenlocError(f"{resp.shape[0]} labels for {x.shape[0]} RSS steps")
    if transition_labels is not None and transition_labels is not labels:
        transition_labels = np.asarray(transition_labels)
        if transition_labels.shape[0] and ((transition_labels < NO_LABEL)
                                           | (transition_labels >= n_states)).any():
            raise GreenlocError(f"transition labels must be in [0, {n_states}) or "
                                f"{NO_LABEL} for none")

    stats = GaussianStats.from_responsibilities(x, resp)
    means, stds = _blend_emissions(model.means_, model.stds_, x, stats, cfg)
    transmat = (_blend_transitions(model.transmat_, transition_labels, cfg)
                if cfg.update_transitions and transition_labels is not None
                else model.transmat_)
    hearprob = None
    if model.hearing is not None and math.isfinite(cfg.hear_pseudocounts):
        new_aps = np.asarray(np.isnan(model.means_).all(axis=0) & ~np.isnan(means).all(axis=0))
        hearprob = _blend_hearing(model.hearing, stats, listening_aps(x), new_aps, cfg)
    return model.with_params(transmat=transmat, means=means, stds=stds, hearprob=hearprob)


def _blend_hearing(hearprob: FloatArray, stats: GaussianStats, listening: NDArray[np.bool_],
                   new_aps: NDArray[np.bool_], cfg: ReestimationConfig) -> FloatArray:
    """The hearing probabilities blended with the play's hearing rates (module notes);
    an AP the update brings into the model (``new_aps``) starts from the play's
    house-wide hearing rate in every state, as its Gaussian does."""
    listened = stats.listened(listening)
    update = listened >= cfg.min_mass
    rate = np.divide(stats.mass, listened, out=np.zeros_like(listened), where=update)
    if new_aps.any():
        hearprob = hearprob.copy()
        hearprob[:, new_aps] = house_rate(stats.mass[:, new_aps], listened[:, new_aps])
    kappa = cfg.hear_pseudocounts
    w = cfg.weight * listened / (listened + kappa) if kappa > 0 else \
        np.full_like(listened, cfg.weight)
    return clip_hearing(blend(hearprob, rate, np.where(update, w, 0.0)))


def _blend_emissions(means: FloatArray, stds: FloatArray, x: FloatArray,
                     stats: GaussianStats,
                     cfg: ReestimationConfig) -> tuple[FloatArray, FloatArray]:
    """The engine's Gaussian M-step (:func:`~greenloc.hmm.em.gaussian_update`) with the
    paper's weights: the old Gaussian of a known pair is the prior, blended with weight
    ``w`` (module notes); an AP modelled nowhere so far has the play's house-wide
    Gaussian as the prior of every state, blended with the states' samples with their
    evidence weight (with emission pseudo-counts) or replaced by them (without)."""
    m, s2 = stats.moments()
    weight, learn = _pair_weights(np.ascontiguousarray(stats.mass, dtype=np.float64), means,
                                  cfg.min_mass, cfg.weight, cfg.emission_pseudocounts)
    prior_mu, prior_var = means, stds**2
    if learn.any():
        prior_mu, prior_var = prior_mu.copy(), prior_var.copy()
        heard = ~np.isnan(x)
        for k in np.flatnonzero(learn.any(axis=0)):
            col = x[heard[:, k], k]
            prior_mu[:, k] = float(col.mean())
            prior_var[:, k] = max(float(col.var()), cfg.var_floor_db2)
    return gaussian_update(m, s2, weight, prior_mu, prior_var, cfg.var_floor_db2)


@kernel()
def _pair_weights(mass, means, min_mass, weight, kappa):  # pragma: no cover - compiled
    """The blend weight of each (state, AP) pair and whether the play teaches the pair's
    AP to the model (``learn``: samples of an AP the model leaves out).

    A pair whose samples carry ``mass >= min_mass`` is updated with ``w = weight mass /
    (mass + kappa)`` (``weight`` when ``kappa`` is 0); one of an AP modelled nowhere
    (NaN mean) with ``w`` too under pseudo-counts, else replaced by its samples (1);
    every other pair keeps its Gaussian (0)."""
    n_states, n_aps = mass.shape
    out = np.zeros((n_states, n_aps))
    learn = np.zeros((n_states, n_aps), dtype=np.bool_)
    for j in range(n_states):
        for k in range(n_aps):
            n = mass[j, k]
            if not n >= min_mass:
                continue
            w = weight * n / (n + kappa) if kappa > 0 else weight
            if math.isnan(means[j, k]):
                learn[j, k] = True
                out[j, k] = w if kappa > 0 else 1.0
            else:
                out[j, k] = w
    return out, learn


def _blend_transitions(transmat: FloatArray, labels: NDArray[np.int64],
                       cfg: ReestimationConfig) -> FloatArray:
    """The engine's transition estimator (:func:`~greenloc.hmm.em.transition_rows`)
    with the paper's blend: each row with moves in the play is blended with their
    shares by ``w_i = w n_i / (n_i + kappa)`` (module notes). ``labels`` are checked."""
    counts, prior, share = _blend_terms(np.ascontiguousarray(transmat, dtype=np.float64),
                                        np.ascontiguousarray(labels, dtype=np.int64),
                                        cfg.weight, cfg.transition_pseudocounts,
                                        cfg.keep_zero_transitions)
    return transition_rows(counts, prior, blend=share)


@kernel()
def _blend_terms(transmat, labels, weight, kappa, keep_zero):  # pragma: no cover - compiled
    """The play's move counts (the impossible moves dropped if ``keep_zero``), the rows'
    prior ``(1 - w_i) T_i`` and their shares ``w_i`` (module notes), in one pass; the
    counts are whole numbers, so their row sums are exact in any order."""
    n = transmat.shape[0]
    counts = np.zeros((n, n))
    for t in range(labels.shape[0] - 1):
        i, j = labels[t], labels[t + 1]
        if i != NO_LABEL and j != NO_LABEL and not (keep_zero and transmat[i, j] == 0.0):
            counts[i, j] += 1.0
    share = np.zeros(n)
    prior = np.empty((n, n))
    for i in range(n):
        moves = 0.0
        for j in range(n):
            moves += counts[i, j]
        if moves > 0:
            share[i] = weight * moves / (moves + kappa)
        for j in range(n):
            prior[i, j] = (1 - share[i]) * transmat[i, j]
    return counts, prior, share
