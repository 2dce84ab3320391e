"""Sufficient statistics of the model, shared by fitting and every update method.

* :class:`GaussianStats`: per state and AP, the (responsibility-weighted) count,
  sum and sum of squares of the RSS readings, NaN readings left out; its
  :meth:`~GaussianStats.moments` are the maximum-likelihood moments; with the
  (weighted) count of steps per state (``windows``) they also give how often each AP
  hears the wearable in each state (:func:`hearing_probabilities`); with the APs
  that heard in the sequence (:func:`listening_aps`) the counts the update methods
  learn the hearing probabilities from (:meth:`~GaussianStats.listened`).
* :func:`shrunk_variances`: the per (state, AP) variances shrunk towards the AP's
  pooled within-state variance.
* :func:`shrunk_mean`: a weighted mean shrunk towards a prior one worth some weight
  (a hearing rate's Beta prior, a mean's pseudo-readings);
  :func:`hearing_probabilities`, the fit's hearing rule.
* :func:`transition_counts`: counts of moves between consecutive labelled steps;
  :func:`one_hot`: hard labels as weights.
* :class:`SufficientStats`: what the M-step (:mod:`greenloc.hmm.em`) reads, the
  weighted state occupancy, emission moments and heard windows (a
  :class:`GaussianStats`, whose :meth:`~GaussianStats.listened` gives the hearing
  counts' other half), the moves and the first steps.
* :func:`sample_gaussians`: the Gaussian of a complete calibration sample (every
  reading present), with the unbiased variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm.kernel_cache import kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

NO_LABEL = -1
"""Label of a step without a state."""

HEAR_EPS = 1e-12
"""Every hearing probability lies in ``[HEAR_EPS, 1 - HEAR_EPS]``: a reading heard or
missed never rules a state out."""


@dataclass(frozen=True, eq=False)
class GaussianStats:
    """Per (state, AP): the weight of the readings, their sum and sum of squares.

    Attributes
    ----------
    mass : ndarray (N, M)
        Total responsibility of the readings (their count for hard labels).
    total : ndarray (N, M)
        Responsibility-weighted sum of the readings (dBm).
    total_sq : ndarray (N, M)
        Responsibility-weighted sum of their squares (dBm^2).
    windows : ndarray (N,)
        Total responsibility of the steps, heard or not (their count for hard
        labels): ``mass[j, k] / windows[j]`` is the share of state j's steps that
        AP k heard.
    """

    mass: FloatArray
    total: FloatArray
    total_sq: FloatArray
    windows: FloatArray

    @classmethod
    def from_responsibilities(cls, x: FloatArray, resp: FloatArray) -> GaussianStats:
        """Statistics of readings ``x`` (T, M) weighted by ``resp`` (T, N); NaN left out."""
        heard = ~np.isnan(x)
        x0 = np.where(heard, x, 0.0)
        return cls(mass=resp.T @ heard.astype(np.float64), total=resp.T @ x0,
                   total_sq=resp.T @ (x0 * x0), windows=resp.sum(axis=0))

    @classmethod
    def from_labels(cls, x: FloatArray, labels: IntArray, n_states: int) -> GaussianStats:
        """Statistics of readings ``x`` (T, M) of labelled steps ``labels`` (T,), each in
        ``[0, n_states)``; NaN readings left out."""
        n_aps = x.shape[1]
        mass = np.zeros((n_states, n_aps))
        total = np.zeros((n_states, n_aps))
        total_sq = np.zeros((n_states, n_aps))
        for k in range(n_aps):
            col = x[:, k]
            heard = ~np.isnan(col)
            s, v = labels[heard], col[heard]
            mass[:, k] = np.bincount(s, minlength=n_states)
            total[:, k] = np.bincount(s, weights=v, minlength=n_states)
            total_sq[:, k] = np.bincount(s, weights=v**2, minlength=n_states)
        windows = np.bincount(labels, minlength=n_states).astype(np.float64)
        return cls(mass, total, total_sq, windows)

    def moments(self) -> tuple[FloatArray, FloatArray]:
        """Weighted mean and (maximum-likelihood) variance per (state, AP), the variance
        >= 0; NaN where the mass is 0."""
        mass, total, total_sq = (np.ascontiguousarray(a, dtype=np.float64)
                                 for a in (self.mass, self.total, self.total_sq))
        mean, var = _moments(mass, total, total_sq)
        return mean, var

    def listened(self, listening: NDArray[np.bool_]) -> FloatArray:
        """Per (state, AP) weight of the steps in which the AP was listening.

        ``listening`` (M,) says which APs were (for one sequence,
        :func:`listening_aps`): the state's ``windows`` for those, 0 for the others.
        With :attr:`mass` (the steps the AP heard) these are the hearing counts of a
        sequence, consistent with the engine, which leaves an AP silent for a whole
        sequence out of it: such a sequence says nothing about how often the AP
        hears.
        """
        listening = np.asarray(listening, dtype=bool)
        if listening.shape != (self.mass.shape[1],):
            raise ValueError(f"listening must be ({self.mass.shape[1]},), got "
                             f"{listening.shape}")
        return np.asarray(np.where(listening[None, :], self.windows[:, None], 0.0),
                          dtype=np.float64)


@kernel()
def _moments(mass, total, total_sq):  # pragma: no cover - compiled
    """:meth:`GaussianStats.moments` pair by pair, each operation as numpy's did (the
    same bits): ``mean = total / mass``, ``var = max(total_sq / mass - mean^2, 0)``."""
    n_states, n_aps = mass.shape
    mean = np.empty((n_states, n_aps))
    var = np.empty((n_states, n_aps))
    for j in range(n_states):
        for k in range(n_aps):
            n = mass[j, k]
            if n > 0:
                mu = total[j, k] / n
                v = total_sq[j, k] / n - mu * mu
                mean[j, k] = mu
                var[j, k] = v if (v >= 0.0 or math.isnan(v)) else 0.0
            else:
                mean[j, k] = np.nan
                var[j, k] = np.nan
    return mean, var


def shrunk_variances(var: FloatArray, mass: FloatArray, own: NDArray[np.bool_],
                     prior: float) -> FloatArray:
    """Per (state, AP) variance shrunk towards the AP's pooled within-state variance.

    ``v[j, k] = (n[j, k] var[j, k] + prior s2[k]) / (n[j, k] + prior)``, with ``var``
    the maximum-likelihood variance and ``n`` the readings' weight (N, M), both of a
    :class:`GaussianStats` (:meth:`~GaussianStats.moments`, :attr:`~GaussianStats.mass`),
    and ``s2[k] = sum_j n[j, k] var[j, k] / sum_j (n[j, k] - 1)`` pooled over the pairs
    ``own`` (N, M) that get their own Gaussian: the variance of a state is its own
    spread, worth its readings, plus ``prior`` readings of the AP's typical spread
    around a state's mean. ``prior = 0`` gives ``var`` itself; an AP with no pair of
    its own keeps it too. Where ``own`` is False the result is ``var`` (NaN where the
    mass is 0).
    """
    if not (prior >= 0 and np.isfinite(prior)):
        raise ValueError(f"prior must be >= 0 and finite, got {prior!r}")
    if prior == 0:
        return var
    n = mass
    spread = (n * np.where(own, var, 0.0)).sum(axis=0)
    dof = np.where(own, n - 1.0, 0.0).sum(axis=0)
    pooled = np.divide(spread, dof, out=np.full(dof.shape, np.nan), where=dof > 0)
    shrunk = (n * var + prior * pooled[None, :]) / (n + prior)
    return np.asarray(np.where(own & (dof > 0)[None, :], shrunk, var), dtype=np.float64)


def listening_aps(x: FloatArray) -> NDArray[np.bool_]:
    """The APs (M,) that heard at least once in the sequence ``x`` (T, M), NaN missing:
    the engine's silent-AP guard (an AP silent for a whole sequence is left out)."""
    return np.asarray(~np.isnan(x).all(axis=0))


def hearing_probabilities(stats: GaussianStats, prior: float) -> FloatArray:
    """Per (state, AP) probability that the AP hears the wearable in a step of the state.

    ``p[j, k] = (heard[j, k] + prior q[k]) / (windows[j] + prior)``, with ``heard`` =
    ``stats.mass`` and ``q[k] = (H_k + 1) / (W + 2)`` the AP's house-wide hearing rate
    (``H_k`` steps heard of ``W``), itself Laplace-smoothed: the state's own rate
    shrunk towards the house's by ``prior`` pseudo-steps (a Beta prior of mean
    ``q[k]`` and weight ``prior``). A state with no step gets ``q[k]``, which favours
    no state over another, and so does every state for an AP that no state heard
    (shrunk by the states' step counts, its tiny rate would favour the states with
    few steps once an update method learns the AP); every probability is strictly
    inside (0, 1), so a reading heard or missed never rules a state out.
    """
    if not (prior > 0 and np.isfinite(prior)):
        raise ValueError(f"prior must be positive and finite, got {prior!r}")
    heard = stats.mass
    windows = stats.windows
    house = house_rate(heard, np.broadcast_to(windows[:, None], heard.shape))
    p = shrunk_mean(heard, windows[:, None], house, prior)
    never = heard.sum(axis=0) == 0
    p[:, never] = house[never]
    return clip_hearing(p)


def shrunk_mean(total: FloatArray, weight: FloatArray, prior_mean: FloatArray | float,
                prior_weight: float) -> FloatArray:
    """``(total + kappa m0) / (weight + kappa)``: the mean of data of sum ``total`` and
    weight ``weight`` with a prior mean ``m0`` worth ``kappa = prior_weight`` of it (the
    conjugate MAP: a hearing rate's Beta prior, heard over listened windows, in the fit
    and the adaptive update; a new AP's mean in the adaptive update)."""
    return np.asarray((total + prior_weight * prior_mean) / (weight + prior_weight),
                      dtype=np.float64)


def house_rate(heard: FloatArray, listened: FloatArray) -> FloatArray:
    """Per AP, the Laplace-smoothed house-wide hearing rate ``(H + 1) / (W + 2)`` of
    the heard (``H``) and listened (``W``) windows (N, M) summed over the states:
    strictly inside (0, 1), the prior of a state that has no window of its own."""
    return np.asarray((heard.sum(axis=0) + 1.0) / (listened.sum(axis=0) + 2.0),
                      dtype=np.float64)


def clip_hearing(p: FloatArray) -> FloatArray:
    """Hearing probabilities clipped into ``[HEAR_EPS, 1 - HEAR_EPS]``."""
    return np.asarray(np.clip(p, HEAR_EPS, 1.0 - HEAR_EPS), dtype=np.float64)


def transition_counts(labels: IntArray, n_states: int) -> FloatArray:
    """Counts (N, N) of moves i -> j between consecutive labelled steps of ``labels``."""
    prev, nxt = labels[:-1], labels[1:]
    ok = (prev != NO_LABEL) & (nxt != NO_LABEL)
    moves = np.bincount(prev[ok] * n_states + nxt[ok], minlength=n_states * n_states)
    return np.asarray(moves.reshape(n_states, n_states), dtype=np.float64)


def one_hot(labels: IntArray, n_states: int) -> FloatArray:
    """Hard labels (T,) as weights (T, N): a one in the labelled state, a row of zeros
    where unlabelled (:data:`NO_LABEL`); a label outside ``[0, n_states)`` is refused."""
    labels = np.asarray(labels)
    if labels.ndim != 1:
        raise GreenlocError(f"labels must be a vector (T,), got shape {labels.shape}")
    if labels.dtype.kind not in "iu":
        raise GreenlocError(f"labels must be integers, got {labels.dtype}")
    out, in_range = _one_hot(labels.astype(np.int64, copy=False), n_states)
    if not in_range:
        raise GreenlocError(f"labels must be in [0, {n_states}) or {NO_LABEL} for none")
    return out


@kernel()
def _one_hot(labels, n_states):  # pragma: no cover - compiled
    """:func:`one_hot`'s table, and False (the table unfinished) at a label out of range."""
    out = np.zeros((labels.shape[0], n_states))
    for t in range(labels.shape[0]):
        s = labels[t]
        if s < NO_LABEL or s >= n_states:
            return out, False
        if s != NO_LABEL:
            out[t, s] = 1.0
    return out, True


@dataclass(frozen=True, eq=False)
class SufficientStats:
    """The weighted sufficient statistics of sequences that the M-step reads.

    Attributes
    ----------
    emissions : GaussianStats
        The state occupancy (``windows``) and, per (state, AP), the weight of the
        readings (``mass``: the hearing counts' heard windows), their sum and sum of
        squares.
    moves : ndarray (N, N)
        Weighted moves ``i -> j`` between consecutive steps.
    first : ndarray (N,)
        Weight of each state at the first weighted step of each sequence.
    """

    emissions: GaussianStats
    moves: FloatArray
    first: FloatArray

    @classmethod
    def empty(cls, n_states: int, n_aps: int) -> SufficientStats:
        """Zero statistics: what sequences are added to."""
        zeros = np.zeros((n_states, n_aps))
        return cls(GaussianStats(zeros, zeros, zeros, np.zeros(n_states)),
                   np.zeros((n_states, n_states)), np.zeros(n_states))

    @classmethod
    def from_labels(cls, sequences: list[FloatArray], labels: list[IntArray],
                    n_states: int) -> SufficientStats:
        """Statistics of labelled sequences (RSS (T_i, M), labels (T_i,), ``NO_LABEL``
        unlabelled): the emissions of the labelled steps of every sequence together
        (:meth:`GaussianStats.from_labels`), the moves between consecutive labelled
        steps (:func:`transition_counts`) and each sequence's first labelled step."""
        x_all, s_all = np.concatenate(sequences), np.concatenate(labels)
        keep = s_all != NO_LABEL
        moves = np.zeros((n_states, n_states))
        first = np.zeros(n_states)
        for lab in labels:
            moves += transition_counts(lab, n_states)
            valid = lab[lab != NO_LABEL]
            if valid.size:
                first[valid[0]] += 1.0
        return cls(GaussianStats.from_labels(x_all[keep], s_all[keep], n_states), moves,
                   first)

    @classmethod
    def from_weights(cls, x: FloatArray, weights: FloatArray) -> SufficientStats:
        """Statistics of one sequence ``x`` (T, M) weighted by ``weights`` (T, N): the
        moves are the products of consecutive steps' weights (for hard labels, as
        :func:`one_hot`, the counts of :func:`transition_counts`), the first step is the
        first with some weight."""
        on = np.flatnonzero(weights.sum(axis=1) > 0)
        first = weights[on[0]] if on.size else np.zeros(weights.shape[1])
        return cls(GaussianStats.from_responsibilities(x, weights),
                   weights[:-1].T @ weights[1:], first)

    def __add__(self, other: SufficientStats) -> SufficientStats:
        a, b = self.emissions, other.emissions
        return SufficientStats(GaussianStats(a.mass + b.mass, a.total + b.total,
                                             a.total_sq + b.total_sq, a.windows + b.windows),
                               self.moves + other.moves, self.first + other.first)


def sample_gaussians(samples: FloatArray, min_std: float) -> tuple[FloatArray, FloatArray]:
    """Per (state, AP) Gaussian (mean, std) of a complete sample (N, M, D) of D readings.

    The standard deviation uses the unbiased variance (``ddof=1``, as MATLAB's
    ``std``) and is floored at ``min_std``.
    """
    means = samples.mean(axis=2)
    stds = np.maximum(samples.std(axis=2, ddof=1), min_std)
    return np.asarray(means, dtype=np.float64), np.asarray(stds, dtype=np.float64)
