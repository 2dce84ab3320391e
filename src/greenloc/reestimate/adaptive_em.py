"""The adaptive update's EM: the model its statistics give (MAP adaptation of the
reference, :func:`adapted_model`) and the EM of one play (:func:`em_play`); the method
and its notes: :mod:`greenloc.reestimate.adaptive`."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from greenloc.geometry import NO_LABEL
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import e_step, numpy_sum, transition_rows
from greenloc.hmm.kernel_cache import kernel
from greenloc.hmm.stats import (
    GaussianStats,
    clip_hearing,
    house_rate,
    listening_aps,
    shrunk_mean,
    transition_counts,
)
from greenloc.observations import hard_evidence
from greenloc.reestimate.adaptive_settings import AdaptiveSettings
from greenloc.reestimate.evidence import PlayEvidence

FloatArray = NDArray[np.float64]


def em_play(settings: AdaptiveSettings, reference: GaussianHMM,
            accumulated: Mapping[str, FloatArray], model: GaussianHMM, x: FloatArray,
            evidence: PlayEvidence, weak_weight: float
            ) -> tuple[GaussianHMM, dict[str, FloatArray]]:
    """EM on one play, from ``model``: the adapted model and the statistics it was built
    from (``accumulated`` scaled by ``forget``, plus the play's)."""
    current = model
    kept = {k: v * settings.forget for k, v in accumulated.items()}
    stats = kept
    moves = (transition_counts(np.asarray(evidence.oracle_states), model.n_states)
             if settings.transition_prior is not None else None)
    for _ in range(settings.em_iterations):
        resp = responsibilities(current, evidence, weak_weight)
        play = play_stats(x, resp, settings.play_mass_cap, hearing="heard" in accumulated)
        stats = {k: kept[k] + v for k, v in play.items()}
        stats["moves"] = kept["moves"] + (moves if moves is not None else 0.0)
        current = adapted_model(settings, reference, stats)
    return current, stats


def adapted_model(settings: AdaptiveSettings, reference: GaussianHMM,
                  stats: Mapping[str, FloatArray]) -> GaussianHMM:
    """The model the statistics give: the reference's means, a new AP's Gaussians once
    it is due, transitions and hearing adapted by MAP; the reference's stds."""
    ref = reference
    means = _means(settings, ref, stats)
    stds = ref.stds_.copy()
    new_aps = np.zeros(ref.n_aps, dtype=bool)
    for k in np.flatnonzero(np.isnan(ref.means_[0])):
        if (stats["mass"][:, k] >= settings.new_ap_readings).sum() < settings.new_ap_rooms:
            continue
        learned = _new_ap(stats["mass"][:, k], stats["sum"][:, k], stats["sumsq"][:, k],
                          settings.new_ap_prior, ref.min_std_db)
        if learned is not None:
            means[:, k], stds[:, k] = learned
            new_aps[k] = True
    transmat = ref.transmat_
    if settings.transition_prior is not None:
        transmat = _blend_rows(ref.transmat_, stats["moves"], settings.transition_prior)
    hearprob = None
    if ref.hearing is not None and math.isfinite(settings.hear_room_prior):
        hearprob = _map_hearing(ref.hearing, stats["heard"], stats["listened"],
                                settings.hear_room_prior, new_aps)
    return ref.with_params(transmat=transmat, means=means, stds=stds, hearprob=hearprob)


def _means(settings: AdaptiveSettings, ref: GaussianHMM,
           stats: Mapping[str, FloatArray]) -> FloatArray:
    """MAP means of the known APs (room deviations, plus the offset if asked for)."""
    offset_prior = settings.offset_prior
    means: FloatArray = _map_means(
        np.ascontiguousarray(ref.means_), np.ascontiguousarray(ref.stds_),
        np.ascontiguousarray(stats["mass"], dtype=np.float64),
        np.ascontiguousarray(stats["sum"], dtype=np.float64), float(settings.room_prior),
        offset_prior is not None, 0.0 if offset_prior is None else float(offset_prior),
        float(settings.offset_min_dbm))
    return means


@kernel()
def _map_means(mu0, stds, n, total, kappa, use_offset, offset_prior,
               offset_min_dbm):  # pragma: no cover - compiled
    """:func:`_means` in one pass, each operation as numpy's array expressions of it
    did for C arrays (their column sums as numpy's, :func:`_column_sum`): per
    (room, AP) the residual ``r = total / n - mu0`` (0 without readings, 0 for mu0 where
    NaN); per AP the offset ``sum_j p r / (sum_j p + offset_prior / mean_j var0)``, ``p
    = (n kappa / (n + kappa)) / var0`` where ``mu0 > offset_min_dbm`` (0 elsewhere and
    for an AP left out); then ``mu0 + offset + n (r - offset) / (n + kappa)``."""
    n_rooms, n_aps = mu0.shape
    resid = np.empty((n_rooms, n_aps))
    for j in range(n_rooms):
        for k in range(n_aps):
            m = mu0[j, k]
            known = 0.0 if math.isnan(m) else m
            resid[j, k] = total[j, k] / n[j, k] - known if n[j, k] > 0 else 0.0
    offset = np.zeros(n_aps)
    if use_offset:
        var0 = np.empty(n_rooms)
        p = np.empty(n_rooms)
        pr = np.empty(n_rooms)
        for k in range(n_aps):
            for j in range(n_rooms):
                var0[j] = stds[j, k] * stds[j, k]
                p[j] = (n[j, k] * kappa / (n[j, k] + kappa)) / var0[j] \
                    if mu0[j, k] > offset_min_dbm else 0.0
                pr[j] = p[j] * resid[j, k]
            typical = 1.0 / (_column_sum(var0, n_aps) / n_rooms)
            off = _column_sum(pr, n_aps) / (_column_sum(p, n_aps) + offset_prior * typical)
            offset[k] = 0.0 if math.isnan(mu0[0, k]) else off
    out = np.empty((n_rooms, n_aps))
    for j in range(n_rooms):
        for k in range(n_aps):
            delta = n[j, k] * (resid[j, k] - offset[k]) / (n[j, k] + kappa)
            out[j, k] = mu0[j, k] + offset[k] + delta
    return out


@kernel()
def _column_sum(column, n_columns):  # pragma: no cover - compiled
    """numpy's sum over the first axis of a C array of ``n_columns`` columns, for one
    column: in row order, or pairwise when it is the only one (then contiguous)."""
    if n_columns == 1:
        return numpy_sum(column)
    total = column[0]
    for j in range(1, column.shape[0]):
        total += column[j]
    return total


def weak_windows(evidence: PlayEvidence) -> NDArray[np.bool_]:
    """Windows where a weak sensor says something (a non-zero log-likelihood row)."""
    if evidence.weak_loglik is None:
        return np.zeros(evidence.rss_dbm.shape[0], dtype=bool)
    return np.asarray((np.asarray(evidence.weak_loglik) != 0).any(axis=1))


def responsibilities(model: GaussianHMM, evidence: PlayEvidence,
                     weak_weight: float) -> FloatArray:
    """Posterior of the play with the cameras pinned and the weak evidence fused; zero
    rows for windows that no sensor speaks about (and for weak windows at weight 0): the
    engine's :func:`~greenloc.hmm.em.e_step` on the fused evidence."""
    hard = evidence.oracle_states != NO_LABEL
    fused = hard_evidence(evidence.oracle_states, model.n_states)
    use = hard.copy()
    if evidence.weak_loglik is not None and weak_weight > 0:
        fused = fused + weak_weight * np.asarray(evidence.weak_loglik, dtype=np.float64)
        use |= weak_windows(evidence)
    return e_step(model, evidence.rss_dbm, fused, use)


def play_stats(x: FloatArray, resp: FloatArray, cap: float,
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
