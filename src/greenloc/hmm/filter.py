"""Online estimates, one step at a time: filtered ``P(state_t | readings up to t)`` and
smoothed with a fixed lag ``P(state_{t-L} | readings up to t)``.

:meth:`GaussianHMM.predict_proba` smooths a whole stretch at once (forward-backward);
a live service needs the estimate of each window as it ends, before the rest of the
play is known. :class:`ForwardFilter` is the forward half of the same recursion,
with the same emission model (an access point the model leaves out contributes
nothing; a NaN reading contributes nothing with ``missing="ignore"`` and the AP's
miss probability with ``missing="hear"`` once the AP has heard in the stretch),
folded in one step at a time. With hearing, the step at which an AP first hears
in a stretch refolds the stretch so far (its earlier misses become evidence, as
in the batch posterior of the stretch). Its distribution at step
``t`` equals the last row of ``predict_proba`` of the steps ``0..t`` (to rounding;
for probabilities below double precision see :class:`FixedLagSmoother`'s notes).

:class:`FixedLagSmoother` waits ``L`` steps before it gives a step's estimate: after
step ``t`` it gives row ``t - L`` of ``predict_proba`` of the steps ``0..t`` (a
backward pass over the last ``L`` steps on top of the filter), and at the end of
the stretch the rows it still owes, smoothed on the whole stretch.

A step whose location is known (``known_state``, a user's correction) has the
indicator of that state as its likelihood: its estimate is one-hot and the later
steps carry on from it (the batch twin is ``evidence`` of ``-inf`` everywhere but
that state).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm.model import GaussianHMM

FloatArray = NDArray[np.float64]

_UNDERFLOW = 1e-280
"""Below this total mass the step is redone in logs."""


class ForwardFilter:
    """The filtering distribution of one stretch of readings, one step at a time.

    Parameters
    ----------
    model : GaussianHMM
        The model to filter with (its parameters are copied: later changes to the
        model do not reach the filter).

    Attributes
    ----------
    alpha : ndarray (N,) or None
        ``P(state_t | readings 0..t)`` after the last :meth:`step`; None before the
        first step of a stretch.
    """

    def __init__(self, model: GaussianHMM) -> None:
        if not isinstance(model, GaussianHMM):
            raise GreenlocError(f"model must be a GaussianHMM, got {type(model).__name__}")
        model.check()
        means, stds = model.means_, model.stds_
        modelled = ~np.isnan(means)
        self._mu = np.where(modelled, means, 0.0).T.copy()          # (M, N)
        self._inv = np.where(modelled, 1.0 / stds, 0.0).T.copy()
        norm = -np.log(stds) - 0.5 * math.log(2 * math.pi)
        hear = model.hearing
        self._miss: FloatArray | None = None
        if hear is not None:  # a heard reading: log p + log N; a missed one: log(1 - p)
            p = np.where(modelled, hear, 0.5)
            norm = norm + np.log(p)
            self._miss = np.where(modelled, np.log1p(-p), 0.0).T.copy()
        self._norm = np.where(modelled, norm, 0.0).T.copy()
        self._start = model.startprob_.copy()
        self._trans = model.transmat_.copy()
        self._modelled_aps = modelled.any(axis=0)
        self.alpha: FloatArray | None = None
        self._alive = np.zeros(self.n_aps, dtype=bool)
        self._stretch: list[tuple[FloatArray, int | None]] | None = None
        # (alpha, log-likelihood, likelihood over its maximum) of the last steps folded,
        # oldest first, as many as its maxlen (0: none; FixedLagSmoother keeps its lag's)
        self._recent: deque[tuple[FloatArray, FloatArray, FloatArray]] = deque(maxlen=0)
        self.reset()

    @property
    def n_aps(self) -> int:
        """Readings per step the filter takes."""
        return int(self._mu.shape[0])

    @property
    def n_states(self) -> int:
        """States of the model."""
        return int(self._start.shape[0])

    def reset(self) -> None:
        """A new stretch: the next step starts from ``startprob_``."""
        self.alpha = None
        self._alive[:] = False
        self._recent.clear()
        # With hearing, the stretch is kept until every modelled AP has heard in it
        # (until then an AP's first reading refolds it); without, never.
        self._stretch = [] if self._miss is not None and self._modelled_aps.any() else None

    def step(self, rss_dbm: FloatArray, known_state: int | None = None) -> tuple[int, float]:
        """Fold one step's readings (M,) in; the most likely state and its probability.

        ``known_state``: the step's location is known (a user's correction); its
        likelihood is the indicator of that state, so the estimate is one-hot there.
        """
        x = self._check(rss_dbm, known_state)
        if self._stretch is not None:
            heard = ~np.isnan(x)
            self._stretch.append((x.copy(), known_state))
            first = heard & ~self._alive & self._modelled_aps
            self._alive |= heard
            if first.any():  # an AP's first reading: refold the stretch
                self.alpha = None
                self._recent.clear()
                for earlier, known in self._stretch[:-1]:
                    self._fold(earlier, known)
            if self._alive[self._modelled_aps].all():  # no refold can come any more
                self._stretch = None
        return self._fold(x, known_state)

    def _check(self, rss_dbm: FloatArray, known_state: int | None) -> FloatArray:
        x = np.asarray(rss_dbm, dtype=np.float64)
        if x.shape != (self.n_aps,):
            raise GreenlocError(f"a step's readings must have shape ({self.n_aps},), "
                                f"got {x.shape}")
        if known_state is not None and not (isinstance(known_state, (int, np.integer))
                                            and 0 <= known_state < self.n_states):
            raise GreenlocError(f"known_state must be a state index in 0..{self.n_states - 1} "
                                f"or None, got {known_state!r}")
        return x

    def _loglik(self, x: FloatArray, known_state: int | None) -> FloatArray:
        """(N,) the step's log-likelihood per state."""
        if known_state is not None:
            logb = np.full(self.n_states, -np.inf)
            logb[known_state] = 0.0
            return logb
        heard = ~np.isnan(x)
        z = (x[heard, None] - self._mu[heard]) * self._inv[heard]
        logb = (self._norm[heard] - 0.5 * z * z).sum(axis=0)
        if self._miss is not None:
            logb = logb + self._miss[~heard & self._alive].sum(axis=0)
        return np.asarray(logb, dtype=np.float64)

    def _fold(self, x: FloatArray, known_state: int | None) -> tuple[int, float]:
        logb = self._loglik(x, known_state)
        prior = self._start if self.alpha is None else self.alpha @ self._trans
        if known_state is not None:  # one-hot, even where the model says unreachable
            alpha = np.exp(logb)
        else:
            alpha = _posterior(prior, logb)
        self.alpha = alpha
        if self._recent.maxlen:
            self._recent.append((alpha, logb, np.exp(logb - logb.max())))
        best = int(alpha.argmax())
        return best, float(alpha[best])


def _posterior(prior: FloatArray, logb: FloatArray) -> FloatArray:
    """``prior * exp(logb)`` normalised (in logs where it underflows; the prior alone
    where no state is possible)."""
    top = logb.max()
    v = prior * np.exp(logb - top)
    c = v.sum()
    if c > _UNDERFLOW:
        return np.asarray(v / c, dtype=np.float64)
    with np.errstate(divide="ignore"):
        logv = np.log(prior) + logb
    m = logv.max()
    if not np.isfinite(m):
        return prior
    w = np.exp(logv - m)
    return np.asarray(w / w.sum(), dtype=np.float64)


class FixedLagSmoother:
    """Each step's estimate ``lag_windows`` steps late, smoothed on what came after it.

    Parameters
    ----------
    model : GaussianHMM
        The model (its parameters are copied, as by :class:`ForwardFilter`).
    lag_windows : int
        ``L >= 0``: after step ``t`` the estimate of step ``t - L`` given the steps
        ``0..t`` becomes final. 0 gives the filtered estimates.

    Notes
    -----
    Each step costs the filter's step plus a backward pass over the last ``L`` steps,
    ``O(L N^2)``; the smoother keeps ``L + 1`` steps (and, with hearing, the stretch
    until every modelled AP has heard in it, for the filter's refold). A step the
    backward pass finds impossible (a known state that the model's transitions rule
    out) keeps its filtered estimate. As in the filter, a filtered probability below
    double precision (about 1e-308) stays zero: with every transition probability at
    least ``DENSE_MIN`` (1e-30, so every fitted model) the batch posterior computes
    the same way; with sparser transitions it works in logs and can keep such a state.
    """

    def __init__(self, model: GaussianHMM, lag_windows: int) -> None:
        if isinstance(lag_windows, bool) or not isinstance(lag_windows, (int, np.integer)) \
                or lag_windows < 0:
            raise GreenlocError(f"lag_windows must be an integer >= 0, got {lag_windows!r}")
        self.lag_windows = int(lag_windows)
        self._filter = ForwardFilter(model)
        self._filter._recent = deque(maxlen=self.lag_windows + 1)
        with np.errstate(divide="ignore"):
            self._log_trans = np.log(self._filter._trans)
        self._steps = 0

    @property
    def n_aps(self) -> int:
        """Readings per step the smoother takes."""
        return self._filter.n_aps

    @property
    def n_states(self) -> int:
        """States of the model."""
        return self._filter.n_states

    @property
    def steps(self) -> int:
        """Steps folded in since the stretch began."""
        return self._steps

    def reset(self) -> None:
        """A new stretch (a play): what was not flushed is dropped."""
        self._filter.reset()
        self._steps = 0

    def step(self, rss_dbm: FloatArray, known_state: int | None = None
             ) -> list[tuple[int, FloatArray]]:
        """Fold one step's readings (M,) in.

        Returns
        -------
        list of (int, ndarray (N,))
            The steps whose estimate became final: ``(t - L, P(state_{t-L} | 0..t))``
            once ``t >= L``, none before.
        """
        self._filter.step(rss_dbm, known_state)
        self._steps += 1
        t = self._steps - 1
        if t < self.lag_windows:
            return []
        return [(t - self.lag_windows, self._smoothed(oldest=True)[0])]

    def flush(self) -> list[tuple[int, FloatArray]]:
        """The stretch is over: the steps not yet returned, smoothed on the whole
        stretch, oldest first. The next :meth:`step` starts a new stretch."""
        kept = len(self._filter._recent)
        owed = min(self.lag_windows, self._steps)
        rows = self._smoothed()[kept - owed:] if owed else []
        first = self._steps - owed
        out = [(first + i, row) for i, row in enumerate(rows)]
        self.reset()
        return out

    def _smoothed(self, oldest: bool = False) -> list[FloatArray]:
        """The kept steps' posteriors given every step folded so far, oldest first (the
        backward pass scaled, redone in logs where it underflows); ``oldest``: only the
        oldest kept step's (the one a step makes final)."""
        recent = self._filter._recent
        if len(recent) == 1:
            return [recent[-1][0].copy()]  # filtered
        rows = self._scaled_pass(oldest) or self._log_pass()
        return rows[:1] if oldest else [*rows, recent[-1][0].copy()]

    def _scaled_pass(self, oldest: bool = False) -> list[FloatArray] | None:
        """The kept steps' posteriors but the newest (``oldest``: the oldest's alone), or
        None on underflow."""
        recent = self._filter._recent
        trans = self._filter._trans
        beta = np.ones(self.n_states)
        rows: list[FloatArray] = []
        for i in range(len(recent) - 2, -1, -1):
            beta = trans @ (recent[i + 1][2] * beta)
            top = beta.max()
            if not top > _UNDERFLOW:
                return None
            beta /= top
            if oldest and i:
                continue
            v = recent[i][0] * beta
            c = v.sum()
            if not c > _UNDERFLOW:
                return None
            rows.append(v / c)
        rows.reverse()
        return rows

    def _log_pass(self) -> list[FloatArray]:
        """:meth:`_scaled_pass` in logs (a step found impossible keeps its filtered
        estimate)."""
        recent = self._filter._recent
        log_beta = np.zeros(self.n_states)
        rows: list[FloatArray] = []
        for i in range(len(recent) - 2, -1, -1):
            log_beta = _backward(self._log_trans, recent[i + 1][1] + log_beta)
            rows.append(_combine(recent[i][0], log_beta))
        rows.reverse()
        return rows


def _backward(log_trans: FloatArray, log_w: FloatArray) -> FloatArray:
    """``log sum_j trans[i, j] exp(log_w[j])`` per ``i``, shifted to a maximum of 0."""
    v = log_trans + log_w[None, :]
    m = v.max(axis=1)
    finite = np.isfinite(m)
    shift = np.where(finite, m, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.exp(v - shift[:, None]).sum(axis=1)) + shift
    top = out.max()
    return out - top if np.isfinite(top) else out


def _combine(alpha: FloatArray, log_beta: FloatArray) -> FloatArray:
    """``alpha * exp(log_beta)`` normalised; ``alpha`` where it is zero everywhere."""
    with np.errstate(divide="ignore"):
        logv = np.log(alpha) + log_beta
    m = logv.max()
    if not np.isfinite(m):
        return alpha.copy()
    w = np.exp(logv - m)
    return np.asarray(w / w.sum(), dtype=np.float64)
