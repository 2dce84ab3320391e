"""Hidden Markov model with per-state, per-AP Gaussian RSS emissions and, optionally,
per-state, per-AP hearing probabilities (a missing reading as evidence)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import _kernels
from greenloc.hmm._validation import as_batch, check_evidence, check_hearprob, check_params
from greenloc.hmm.em import MIN_SAMPLES, fitted_gaussians, start_probabilities, transition_rows
from greenloc.hmm.stats import SufficientStats, hearing_probabilities

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MISSING = ("ignore", "hear")
"""What a missing reading (NaN) means: ``"ignore"``, nothing (its term is left out, the
model of hmmlearn and the paper); ``"hear"``, evidence (the state's probability that
the AP misses the wearable, ``1 - hearprob_``)."""


_CHECKED = "_checked_for"
"""Key of the model's ``__dict__``: the ``missing`` its parameters were last checked for,
absent when a parameter changed since."""


class _Parameter:
    """A model parameter (``means_`` ...): stored as a read-only C-contiguous float64
    array, so that every change goes through here and marks the model for a check."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, model: Any, owner: type | None = None) -> Any:
        if model is None:
            return self
        try:
            return model.__dict__[self.name]
        except KeyError:
            raise AttributeError(self.name) from None

    def __set__(self, model: Any, value: ArrayLike) -> None:
        if isinstance(value, np.ndarray) and value.dtype == np.float64 and \
                value.flags.c_contiguous and not value.flags.writeable and value.base is None:
            array = value  # another model's: read-only, so it can be shared
        else:
            try:
                array = np.array(value, dtype=np.float64, order="C")
            except (TypeError, ValueError) as exc:
                raise GreenlocError(f"{self.name} must be a numeric array: {exc}") from None
            array.flags.writeable = False
        model.__dict__[self.name] = array
        model.__dict__.pop(_CHECKED, None)


class GaussianHMM:
    """HMM over locations with independent Gaussian RSS emissions per access point.

    The estimator follows hmmlearn: parameters are attributes ending in ``_``; they
    are set by :meth:`fit` (supervised, from labelled sequences) or directly (see
    :meth:`from_params`).

    Parameters
    ----------
    min_std_db : float, default 1.0
        Floor on the emission standard deviations estimated by :meth:`fit` (dBm).
    smoothing : float, default 1.0
        Additive (Laplace) pseudo-count per transition used by :meth:`fit`.
    min_samples : int, default 2
        A (state, AP) pair needs at least this many readings in :meth:`fit` to get
        its own Gaussian; otherwise it gets the AP's house-wide Gaussian, which
        favours no state over another.
    missing : {"ignore", "hear"}, default "ignore"
        What a missing reading means (:data:`MISSING`). With ``"hear"`` the emission
        of a step is, per modelled AP, ``hearprob_`` times the Gaussian of its reading
        when it heard, ``1 - hearprob_`` when it did not.
    hear_prior : float, default 2.0
        Windows the AP's house-wide hearing rate is worth in each state's hearing
        probability fitted by :meth:`fit` (``missing="hear"``; see
        :func:`~greenloc.hmm.stats.hearing_probabilities`).
    std_prior : float, default 0.0
        Readings the AP's pooled within-state variance is worth in each state's
        variance fitted by :meth:`fit` (:func:`~greenloc.hmm.stats.shrunk_variances`);
        0, each state's own (hmmlearn's).

    Attributes
    ----------
    startprob_ : ndarray of shape (n_states,)
        Initial state distribution.
    transmat_ : ndarray of shape (n_states, n_states)
        Row-stochastic transition matrix, ``transmat_[i, j] = P(j | i)``.
    means_ : ndarray of shape (n_states, n_aps)
        Emission means in dBm. A column of NaN marks an AP with no model in any
        state: its readings are then left out, as if missing.
    stds_ : ndarray of shape (n_states, n_aps)
        Emission standard deviations in dB (positive).
    hearprob_ : ndarray of shape (n_states, n_aps)
        With ``missing="hear"`` only: the probability that the AP hears the wearable
        in a step spent in the state, in (0, 1) (ignored in the columns that
        ``means_`` leaves out).

    Notes
    -----
    A parameter set directly (``model.transmat_ = ...``) is converted at once to a
    read-only float64 array (a change is a new array, never an edit in place) and the
    parameters are checked together once, before the next use: not on every call.

    ``X`` is one sequence of shape (T, M) or a batch (B, T, M) of equal-length
    sequences; NaN means the AP did not hear that packet and its term is left out
    of the emission likelihood for that step. ``evidence`` adds per-step per-state
    log-likelihoods (same leading shape as the posteriors): ``-inf`` everywhere but
    one state pins a hard oracle label, finite values carry a weak sensor.
    """

    startprob_ = _Parameter()
    transmat_ = _Parameter()
    means_ = _Parameter()
    stds_ = _Parameter()
    hearprob_ = _Parameter()

    def __init__(self, *, min_std_db: float = 1.0, smoothing: float = 1.0,
                 min_samples: int = MIN_SAMPLES, missing: str = "ignore",
                 hear_prior: float = 2.0, std_prior: float = 0.0) -> None:
        if not min_std_db > 0:
            raise GreenlocError(f"min_std_db must be positive, got {min_std_db!r}")
        if not smoothing >= 0:
            raise GreenlocError(f"smoothing must be >= 0, got {smoothing!r}")
        if min_samples < 1:
            raise GreenlocError(f"min_samples must be >= 1, got {min_samples!r}")
        if missing not in MISSING:
            raise GreenlocError(f"missing must be one of {', '.join(MISSING)}, got {missing!r}")
        if not (hear_prior > 0 and np.isfinite(hear_prior)):
            raise GreenlocError(f"hear_prior must be positive and finite, got {hear_prior!r}")
        if not (std_prior >= 0 and np.isfinite(std_prior)):
            raise GreenlocError(f"std_prior must be >= 0 and finite, got {std_prior!r}")
        self.min_std_db = float(min_std_db)
        self.smoothing = float(smoothing)
        self.min_samples = int(min_samples)
        self.missing = str(missing)
        self.hear_prior = float(hear_prior)
        self.std_prior = float(std_prior)

    # ----------------------------------------------------------------- set-up
    @classmethod
    def from_params(cls, startprob: ArrayLike, transmat: ArrayLike, means: ArrayLike,
                    stds: ArrayLike, hearprob: ArrayLike | None = None,
                    **kwargs: Any) -> GaussianHMM:
        """Build a model from its parameters (validated).

        ``hearprob`` (N, M) makes a model with ``missing="hear"`` (unless ``missing``
        says otherwise); the other keywords are the constructor's settings.
        """
        if hearprob is not None:
            kwargs.setdefault("missing", "hear")
        model = cls(**kwargs)
        model.startprob_ = startprob
        model.transmat_ = transmat
        model.means_ = means
        model.stds_ = stds
        if hearprob is not None:
            model.hearprob_ = hearprob
        model.check()
        return model

    def settings(self) -> dict[str, Any]:
        """The constructor's settings (``GaussianHMM(**model.settings())`` fits alike)."""
        return {"min_std_db": self.min_std_db, "smoothing": self.smoothing,
                "min_samples": self.min_samples, "missing": self.missing,
                "hear_prior": self.hear_prior, "std_prior": self.std_prior}

    @property
    def hearing(self) -> FloatArray | None:
        """``hearprob_`` when missing readings are evidence (``missing="hear"``), else None."""
        return self.hearprob_ if self.missing == "hear" else None

    def with_params(self, *, transmat: ArrayLike | None = None, means: ArrayLike | None = None,
                    stds: ArrayLike | None = None, hearprob: ArrayLike | None = None
                    ) -> GaussianHMM:
        """A new model with the same settings and the given parameters replaced (the
        others copied): how an update method builds its result. Giving ``hearprob``
        makes the new model one with ``missing="hear"``."""
        self._require_params()
        hear = hearprob if hearprob is not None else self.hearing
        model = GaussianHMM.__new__(GaussianHMM)
        model.__dict__.update(self.settings())  # validated when this model was made
        if hearprob is not None:
            model.missing = "hear"
        model.startprob_ = self.startprob_
        model.transmat_ = self.transmat_ if transmat is None else transmat
        model.means_ = self.means_ if means is None else means
        model.stds_ = self.stds_ if stds is None else stds
        if hear is not None:
            model.hearprob_ = hear
        model.check()
        return model

    def copy(self) -> GaussianHMM:
        """An independent copy (it shares the read-only parameter arrays: neither model
        can change the other's)."""
        return self.with_params()

    @property
    def n_states(self) -> int:
        """Number of hidden states (locations)."""
        if _CHECKED not in self.__dict__:  # a checked model has every parameter
            self._require_params()
        return int(self.__dict__["startprob_"].shape[0])

    @property
    def n_aps(self) -> int:
        """Number of access points (emission dimensions)."""
        if _CHECKED not in self.__dict__:
            self._require_params()
        return int(self.__dict__["means_"].shape[1])

    def check(self) -> None:
        """Validate the parameters together; raise :class:`GreenlocError` saying what is
        wrong. Inference runs it once after a parameter (or ``missing``) changes."""
        self._require_params()
        if self.missing == "hear" and "hearprob_" not in self.__dict__:
            raise GreenlocError('GaussianHMM(missing="hear") has no hearprob_: call fit() '
                                "or from_params(..., hearprob=...) first")
        check_params(self.startprob_, self.transmat_, self.means_, self.stds_)
        if self.missing == "hear":
            check_hearprob(self.hearprob_, self.means_)
        self.__dict__[_CHECKED] = self.missing

    def _ensure_checked(self) -> None:
        """:meth:`check`, unless nothing changed since the last one passed."""
        if self.__dict__.get(_CHECKED) != self.missing:
            self.check()

    def _require_params(self) -> None:
        if "stds_" in self.__dict__ and "means_" in self.__dict__ and \
                "transmat_" in self.__dict__ and "startprob_" in self.__dict__:
            return
        missing = [a for a in ("startprob_", "transmat_", "means_", "stds_")
                   if not hasattr(self, a)]
        if missing:
            raise GreenlocError(
                f"GaussianHMM has no {', '.join(missing)}: call fit() or from_params() first")

    # -------------------------------------------------------------- inference
    def emission_loglik(self, X: ArrayLike, evidence: ArrayLike | None = None) -> FloatArray:
        """Per-step per-state emission log-likelihood (plus ``evidence``), (T, N) or (B, T, N)."""
        x, single = self._prepare(X)
        logb = self._logb(x, evidence)
        return logb[0] if single else logb

    def score_samples(self, X: ArrayLike,
                      evidence: ArrayLike | None = None) -> tuple[FloatArray | float, FloatArray]:
        """Log-likelihood and posterior marginals, as hmmlearn's ``score_samples``.

        Returns
        -------
        logprob : float or ndarray of shape (B,)
        posteriors : ndarray of shape (T, N) or (B, T, N)
        """
        x, single = self._prepare(X)
        ev = self._evidence(x, evidence)
        n_batch = x.shape[0]
        post = np.empty((n_batch, x.shape[1], self.n_states))
        loglik = np.empty(n_batch)
        status = np.empty(n_batch, dtype=np.int64)
        where = np.empty(n_batch, dtype=np.int64)
        kernel = self._pick(x, _kernels.forward_backward, _kernels.forward_backward_serial)
        hear = self._hear()
        kernel(x, self.means_, self.stds_, hear, ev, self.startprob_, self.transmat_, post,
               loglik, status, where)
        self._raise_on_impossible(status, where)
        if single:
            return float(loglik[0]), post[0]
        return loglik, post

    def predict_proba(self, X: ArrayLike, evidence: ArrayLike | None = None) -> FloatArray:
        """Posterior marginals P(state_t | X, evidence) by forward-backward."""
        return self.score_samples(X, evidence)[1]

    def score(self, X: ArrayLike, evidence: ArrayLike | None = None) -> float | FloatArray:
        """Log-likelihood of ``X`` (one float, or one per sequence of a batch)."""
        x, single = self._prepare(X)
        ev = self._evidence(x, evidence)
        n_batch = x.shape[0]
        loglik = np.empty(n_batch)
        status = np.empty(n_batch, dtype=np.int64)
        where = np.empty(n_batch, dtype=np.int64)
        kernel = self._pick(x, _kernels.forward_loglik, _kernels.forward_loglik_serial)
        hear = self._hear()
        kernel(x, self.means_, self.stds_, hear, ev, self.startprob_, self.transmat_, loglik,
               status, where)
        self._raise_on_impossible(status, where)
        return float(loglik[0]) if single else loglik

    def decode(self, X: ArrayLike, evidence: ArrayLike | None = None
               ) -> tuple[float | FloatArray, IntArray]:
        """Viterbi: log-probability of the best path and the path itself.

        Between paths of equal probability the one with the lowest state indices wins.
        """
        x, single = self._prepare(X)
        ev = self._evidence(x, evidence)
        n_batch = x.shape[0]
        paths = np.empty(x.shape[:2], dtype=np.int64)
        logprob = np.empty(n_batch)
        status = np.empty(n_batch, dtype=np.int64)
        where = np.empty(n_batch, dtype=np.int64)
        with np.errstate(divide="ignore"):
            log_start = np.log(self.startprob_)
            log_trans = np.log(self.transmat_)
        kernel = self._pick(x, _kernels.viterbi, _kernels.viterbi_serial)
        hear = self._hear()
        kernel(x, self.means_, self.stds_, hear, ev, log_start, log_trans, paths, logprob,
               status, where)
        self._raise_on_impossible(status, where)
        if single:
            return float(logprob[0]), paths[0]
        return logprob, paths

    def predict(self, X: ArrayLike, algorithm: Literal["map", "viterbi"] = "map",
                evidence: ArrayLike | None = None) -> IntArray:
        """Most likely states: per-step posterior argmax ("map") or best path ("viterbi")."""
        if algorithm == "map":
            return np.asarray(np.argmax(self.predict_proba(X, evidence), axis=-1), dtype=np.int64)
        if algorithm == "viterbi":
            return self.decode(X, evidence)[1]
        raise GreenlocError(f"algorithm must be 'map' or 'viterbi', got {algorithm!r}")

    # ---------------------------------------------------------------- sampling
    def sample(self, n_steps: int, rng: np.random.Generator | int | None = None
               ) -> tuple[FloatArray, IntArray]:
        """Draw one sequence: RSS (n_steps, M) in dBm and the states (n_steps,)."""
        self._ensure_checked()
        if n_steps < 1:
            raise GreenlocError(f"n_steps must be >= 1, got {n_steps!r}")
        gen = np.random.default_rng(rng)
        states = np.empty(n_steps, dtype=np.int64)
        cum = np.cumsum(self.transmat_, axis=1)
        states[0] = gen.choice(self.n_states, p=self.startprob_)
        u = gen.random(n_steps)
        for t in range(1, n_steps):
            row = cum[states[t - 1]]
            nxt = int(np.searchsorted(row, u[t] * row[-1], side="right"))
            if nxt >= self.n_states:  # u * total rounded up to total: last possible state
                nxt = int(np.flatnonzero(self.transmat_[states[t - 1]] > 0)[-1])
            states[t] = nxt
        noise = gen.standard_normal((n_steps, self.n_aps))
        X = self.means_[states] + self.stds_[states] * noise
        if self.missing == "hear":  # drawn after the readings: "ignore" samples as before
            X[gen.random((n_steps, self.n_aps)) >= self.hearprob_[states]] = np.nan
        return X, states

    # ----------------------------------------------------------------- fitting
    def fit(self, sequences: ArrayLike | Sequence[ArrayLike],
            states: ArrayLike | Sequence[ArrayLike], n_states: int | None = None, *,
            smoothing: float | None = None) -> GaussianHMM:
        """Supervised maximum-likelihood fit from labelled sequences.

        Parameters
        ----------
        sequences : array (T, M) or list of arrays (T_i, M)
            RSS in dBm, NaN where missing.
        states : array (T,) or list of arrays (T_i,)
            State index per step; -1 marks an unlabelled step (ignored for emissions,
            and a break in the chain for transitions).
        n_states : int, optional
            Number of states; default: the largest label + 1.
        smoothing : float, optional
            Additive pseudo-count per transition for this fit; it replaces the
            estimator's ``smoothing`` (kept afterwards, as a set parameter).

        Emissions: per state and AP, the mean and standard deviation (its variance
        shrunk towards the AP's pooled one by ``std_prior``, then floored at
        ``min_std_db``) of the labelled readings; a pair with fewer than
        ``min_samples`` readings gets the AP's house-wide Gaussian; an AP never heard
        gets a NaN column (left out everywhere). Transitions: counts of consecutive
        labelled steps plus ``smoothing``, rows normalised. Start: label counts of
        the first labelled step of each sequence plus ``smoothing``.
        Hearing (``missing="hear"``): per state and AP, the share of the state's
        labelled steps in which the AP heard, shrunk towards the AP's house-wide
        rate by ``hear_prior`` (:func:`~greenloc.hmm.stats.hearing_probabilities`).
        """
        if smoothing is not None:
            if not smoothing >= 0:
                raise GreenlocError(f"smoothing must be >= 0, got {smoothing!r}")
            self.smoothing = float(smoothing)
        seqs, labs = _as_labelled_list(sequences, states)
        max_label = max((int(lab.max()) for lab in labs if lab.size), default=-1)
        if max_label < 0:
            raise GreenlocError("fit() got no labelled step (every label is -1)")
        n = int(n_states) if n_states is not None else max_label + 1
        if n < 1 or max_label >= n:
            raise GreenlocError(
                f"n_states={n} is too small for the labels (largest label {max_label})")
        x_all = np.concatenate(seqs)
        x_lab = x_all[np.concatenate(labs) >= 0]
        if x_lab.shape[0] == 0:
            raise GreenlocError("fit() got no labelled step (every label is -1)")
        stats = SufficientStats.from_labels(seqs, labs, n)
        pooled = _pooled_gaussians(x_lab, n, self.min_std_db)
        self.means_, self.stds_ = fitted_gaussians(
            stats.emissions, lambda *_: pooled, min_samples=self.min_samples,
            std_prior=self.std_prior, min_std_db=self.min_std_db)
        if self.missing == "hear":
            self.hearprob_ = hearing_probabilities(stats.emissions, self.hear_prior)
        self.transmat_ = transition_rows(stats.moves, self.smoothing)
        self.startprob_ = start_probabilities(stats.first, self.smoothing)
        self.check()
        return self

    # ---------------------------------------------------------------- helpers
    def _prepare(self, X: ArrayLike) -> tuple[FloatArray, bool]:
        self._ensure_checked()
        return as_batch(X, self.n_aps)

    def _evidence(self, x: FloatArray, evidence: ArrayLike | None) -> FloatArray:
        """Checked (B, T, N) evidence, or a zero-size array for none."""
        if evidence is None:
            return np.empty((0, 0, 0))
        return check_evidence(evidence, x.shape[0], x.shape[1], self.n_states)

    def _logb(self, x: FloatArray, evidence: ArrayLike | None) -> FloatArray:
        ev = self._evidence(x, evidence)
        logb = np.empty((x.shape[0], x.shape[1], self.n_states))
        _kernels.emission_loglik(x, self.means_, self.stds_, self._hear(), ev, logb)
        return logb

    def _hear(self) -> FloatArray:
        """The kernels' hearing table: ``hearprob_``, or zero-size for ``"ignore"``."""
        return self.hearprob_ if self.missing == "hear" else _NO_HEARING

    def _pick(self, x: FloatArray, parallel: Any, serial: Any) -> Any:
        """The parallel kernel for a batch worth it, else its serial twin."""
        return parallel if _kernels.use_parallel(x.shape[0], x.shape[1], self.n_states) else serial

    @staticmethod
    def _raise_on_impossible(status: IntArray, where: IntArray) -> None:
        if not np.count_nonzero(status):  # STATUS_OK is 0
            return
        bad = np.flatnonzero(status != _kernels.STATUS_OK)
        b = int(bad[0])
        t = int(where[b])
        if status[b] == _kernels.STATUS_NO_STATE:
            why = (f"the evidence is -inf for every state at step {t} (an evidence row must "
                   "leave at least one state possible)")
        else:
            why = (f"no state path reaches step {t}: the evidence up to that step pins or "
                   "allows only states that startprob_/transmat_ zeros make unreachable "
                   "(check the oracle labels around that step against transmat_ and "
                   "startprob_)")
        others = f" (and {bad.size - 1} other sequence(s))" if bad.size > 1 else ""
        raise GreenlocError(
            f"sequence {b}{others} has zero probability under the model: {why}")

    def __repr__(self) -> str:
        if hasattr(self, "means_"):
            return f"GaussianHMM(n_states={self.n_states}, n_aps={self.n_aps})"
        return "GaussianHMM(unfitted)"


_NO_HEARING = np.empty((0, 0))


def _as_labelled_list(sequences: ArrayLike | Sequence[ArrayLike],
                      states: ArrayLike | Sequence[ArrayLike]
                      ) -> tuple[list[FloatArray], list[IntArray]]:
    if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
        seq_list: list[ArrayLike] = [sequences]
        lab_list: list[ArrayLike] = [states]  # type: ignore[list-item]
    else:
        seq_list = list(sequences)  # type: ignore[arg-type]
        lab_list = list(states)  # type: ignore[arg-type]
    if not seq_list:
        raise GreenlocError("fit() needs at least one sequence")
    if len(seq_list) != len(lab_list):
        raise GreenlocError(
            f"fit() got {len(seq_list)} sequences but {len(lab_list)} label arrays")
    seqs: list[FloatArray] = []
    labs: list[IntArray] = []
    for i, (s, lab) in enumerate(zip(seq_list, lab_list, strict=True)):
        xs = np.asarray(s, dtype=np.float64)
        ls = np.asarray(lab)
        if xs.ndim != 2 or ls.ndim != 1 or xs.shape[0] != ls.shape[0]:
            raise GreenlocError(
                f"sequence {i}: RSS must be (T, M) and labels (T,), got {xs.shape} and {ls.shape}")
        if not np.issubdtype(ls.dtype, np.integer):
            raise GreenlocError(f"sequence {i}: labels must be integers, got {ls.dtype}")
        if np.isinf(xs).any():
            raise GreenlocError(f"sequence {i}: RSS holds inf; use NaN for a missing reading")
        if seqs and xs.shape[1] != seqs[0].shape[1]:
            raise GreenlocError(
                f"sequence {i} has {xs.shape[1]} APs, sequence 0 has {seqs[0].shape[1]}")
        if (ls < -1).any():
            raise GreenlocError(f"sequence {i}: labels must be >= 0, or -1 for unlabelled")
        seqs.append(xs)
        labs.append(ls.astype(np.int64))
    return seqs, labs


def _pooled_gaussians(x: FloatArray, n_states: int, min_std: float
                      ) -> tuple[FloatArray, FloatArray]:
    """The fit's prior of a pair with too few readings: per AP, the (maximum-likelihood)
    Gaussian of all its readings ``x`` (T, M), the standard deviation floored at
    ``min_std``, in every state; NaN means (and ``min_std``) for an AP never heard."""
    n_aps = x.shape[1]
    means = np.full((n_states, n_aps), np.nan)
    stds = np.full((n_states, n_aps), min_std)
    for k in range(n_aps):
        col = x[:, k]
        heard = col[~np.isnan(col)]
        if heard.size:
            means[:, k] = float(heard.mean())
            stds[:, k] = max(float(heard.std()), min_std)
    return means, stds
