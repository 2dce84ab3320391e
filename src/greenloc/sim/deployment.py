"""The simulated deployment of the paper's section 4 and its play source.

A :class:`SimulatedDeployment` is one layout with its APs, the true radio
model, the Underlying and Control HMMs (built by :mod:`greenloc.sim.reference`)
and a random order of oracle cells; :class:`TrueChain` draws its paths. A
:class:`SimulatedSource` hands out its plays deterministically, per index, for
one oracle coverage. See ``docs/simulation.md``.
"""

from __future__ import annotations

import bisect
import math
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.geometry import pairwise_distances_m
from greenloc.hmm import GaussianHMM
from greenloc.hmm.model import MISSING
from greenloc.observations import NO_LABEL, Play
from greenloc.seeding import (
    DEPLOYMENT_STREAM,
    PLAYS_STREAM,
    Seed,
    as_seed_sequence,
    child_rng,
    child_seed,
)
from greenloc.sim.layout import Layout, random_walk_layout
from greenloc.sim.radio import (
    PathLossModel,
    check_sensitivity,
    lose_below,
    place_aps,
)
from greenloc.sim.reference import ReferenceModels

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise GreenlocError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise GreenlocError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _check_coverage(coverage: float) -> float:
    try:
        c = float(coverage)
    except (TypeError, ValueError):
        raise GreenlocError(f"coverage must be a number in (0, 1], got {coverage!r}") from None
    if isinstance(coverage, bool) or not (math.isfinite(c) and 0.0 < c <= 1.0):
        raise GreenlocError(f"coverage must be a number in (0, 1], got {coverage!r}")
    return c


@dataclass(frozen=True, eq=False)
class SimulatedDeployment:
    """One simulated deployment: layout, APs, true radio model and the two HMMs.

    Build one with :meth:`generate`.

    Attributes
    ----------
    layout : Layout
        The cells and the true movement chain (``layout.transmat``).
    ap_xy_m : ndarray (M, 2)
        AP positions in metres.
    path_loss : PathLossModel
        The true radio model.
    true_means_dbm : ndarray (N, M)
        Path-loss mean RSS at each cell centre from each AP.
    true_std_db : float
        Shadowing standard deviation of the true Gaussians (dB).
    calibration_dbm : ndarray (N, M, D)
        The calibration sample: D rounded draws per cell and AP.
    underlying : GaussianHMM
        Gaussians estimated from the calibration sample, the true transitions,
        a uniform start.
    control : GaussianHMM
        Gaussians re-estimated from the calibration sample plus AWGN, AWGN-noised
        transitions on the true support, a uniform start. Never updated: copy it
        to start a Reinforced model.
    oracle_order : ndarray (N,) of int
        A random permutation of the cells; coverage c makes the first
        ``round(c N)`` of them oracle cells.
    snr_db : float
        SNR of the Control noise.
    control_noise_std_db : float
        Standard deviation (dB) of the AWGN added to the calibration sample.
    transition_noise_std : float
        Standard deviation of the AWGN added to the true transition matrix.
    sensitivity_dbm : float or None
        The receiver sensitivity: readings below it are lost (NaN) in the calibration
        sample and in every play; None (the paper's) loses none.
    """

    layout: Layout
    ap_xy_m: FloatArray
    path_loss: PathLossModel
    true_means_dbm: FloatArray
    true_std_db: float
    calibration_dbm: FloatArray
    underlying: GaussianHMM
    control: GaussianHMM
    oracle_order: IntArray
    snr_db: float = 3.0
    control_noise_std_db: float = field(default=float("nan"))
    transition_noise_std: float = field(default=float("nan"))
    sensitivity_dbm: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensitivity_dbm", check_sensitivity(self.sensitivity_dbm))
        _check_parts(self)

    # ------------------------------------------------------------- building
    @classmethod
    def generate(cls, n_cells: int, n_aps: int, rng: np.random.Generator, *,
                 path_loss: PathLossModel | None = None, calibration_draws: int = 10,
                 snr_db: float = 3.0, margin_m: float = 2.0, self_weight: float = 2.0,
                 neighbour_weight: float = 1.0, min_std_db: float = 0.5,
                 sensitivity_dbm: float | None = None, missing: str = "ignore",
                 hear_prior: float = 2.0) -> SimulatedDeployment:
        """Draw a deployment. Same generator state, same deployment.

        Draws from ``rng`` in this order: the layout
        (:func:`~greenloc.sim.layout.random_walk_layout`), the AP positions
        (:func:`~greenloc.sim.radio.place_aps`), the calibration sample
        (N, M, calibration_draws), the AWGN on the calibration sample, the AWGN
        on the transition matrix, the oracle order (``rng.permutation(N)``).

        Parameters
        ----------
        n_cells, n_aps : int
            Number of cells N (>= 1) and APs M (>= 1).
        rng : numpy.random.Generator
        path_loss : PathLossModel, optional
            The true radio model (default: ``PathLossModel()``).
        calibration_draws : int, default 10
            Rounded draws per cell and AP in the calibration sample (>= 2).
        snr_db : float, default 3.0
            SNR of the Control noise (``awgn(..., 'measured')`` semantics).
        margin_m : float, default 2.0
            Margin around the layout's bounding box for AP placement.
        self_weight, neighbour_weight : float
            Weights of the true transitions (defaults 2 and 1).
        min_std_db : float, default 0.5
            Floor on the estimated emission standard deviations (dB); also the
            models' ``min_std_db``.
        sensitivity_dbm : float, optional
            The receiver sensitivity (dBm, in [-130, 0]): a reading below it is lost
            (NaN), in the calibration sample (before the Control noise) and in every
            play. Then both models are fitted by the engine's supervised fit
            (:meth:`GaussianHMM.fit <greenloc.hmm.GaussianHMM.fit>`, one labelled
            sequence per cell) on the readings heard, with the true (Underlying) or
            noised (Control) transitions and a uniform start. None (the default, the
            paper's) loses no reading and draws exactly as without this option.
        missing : {"ignore", "hear"}, default "ignore"
            The models' emission family (with a sensitivity only): ``"hear"`` fits
            each cell's probability that each AP hears the wearable.
        hear_prior : float, default 2.0
            The hearing probabilities' prior (``GaussianHMM.hear_prior``).
        """
        n_cells, n_aps, draws, pl, sensitivity_dbm = _checked_options(
            n_cells, n_aps, rng, path_loss=path_loss, calibration_draws=calibration_draws,
            snr_db=snr_db, min_std_db=min_std_db, sensitivity_dbm=sensitivity_dbm,
            missing=missing)
        layout = random_walk_layout(n_cells, rng, self_weight=self_weight,
                                    neighbour_weight=neighbour_weight)
        ap_xy = place_aps(layout.centres_m, n_aps, rng, margin_m=margin_m)
        dist = pairwise_distances_m(layout.centres_m, ap_xy)
        true_means = pl.mean_rss_dbm(dist)
        ref = ReferenceModels.draw(layout, dist, pl, draws, rng, snr_db=snr_db,
                                   min_std_db=min_std_db, sensitivity_dbm=sensitivity_dbm,
                                   missing=missing, hear_prior=hear_prior)
        oracle_order = rng.permutation(n_cells).astype(np.int64)
        for arr in (ap_xy, true_means, ref.calibration_dbm, oracle_order):
            arr.setflags(write=False)
        return cls(layout=layout, ap_xy_m=ap_xy, path_loss=pl, true_means_dbm=true_means,
                   true_std_db=float(pl.shadowing_std_db), calibration_dbm=ref.calibration_dbm,
                   underlying=ref.underlying, control=ref.control, oracle_order=oracle_order,
                   snr_db=float(snr_db), control_noise_std_db=ref.control_noise_std_db,
                   transition_noise_std=ref.transition_noise_std,
                   sensitivity_dbm=sensitivity_dbm)

    # ------------------------------------------------------------ geometry
    @property
    def n_cells(self) -> int:
        """Number of cells (HMM states) N."""
        return self.layout.n_cells

    @property
    def n_aps(self) -> int:
        """Number of APs M."""
        return int(self.ap_xy_m.shape[0])

    @property
    def state_coords_m(self) -> FloatArray:
        """Cell centres in metres (N, 2): the coordinates of the HMM states."""
        return self.layout.centres_m

    # -------------------------------------------------------------- oracles
    def n_oracle_cells(self, coverage: float) -> int:
        """``round(coverage * N)`` (halves up), at least 1; coverage must be in (0, 1]."""
        c = _check_coverage(coverage)
        return max(1, math.floor(c * self.n_cells + 0.5 + 1e-9))

    def oracle_cells(self, coverage: float) -> IntArray:
        """The oracle cells at this coverage, sorted: the first ``n_oracle_cells`` of
        ``oracle_order``, so a lower coverage's cells are a subset of a higher one's."""
        k = self.n_oracle_cells(coverage)
        return np.sort(self.oracle_order[:k]).astype(np.int64)

    def oracle_mask(self, coverage: float) -> NDArray[np.bool_]:
        """Boolean (N,): True for the oracle cells at this coverage."""
        mask = np.zeros(self.n_cells, dtype=bool)
        mask[self.oracle_cells(coverage)] = True
        return mask

    # ---------------------------------------------------------------- plays
    def sample_states(self, n_steps: int, rng: np.random.Generator) -> IntArray:
        """A path of the true chain (:meth:`TrueChain.sample_states`)."""
        return self._chain.sample_states(n_steps, rng)

    @cached_property
    def _chain(self) -> TrueChain:
        """The true chain's sampler (built once)."""
        return TrueChain(self.layout.transmat)

    def sample_play(self, n_steps: int, rng: np.random.Generator, coverage: float) -> Play:
        """One play of ``n_steps`` steps at this oracle coverage.

        The states come from :meth:`sample_states`; then one
        ``rng.standard_normal((n_steps, M))`` draw gives the RSS
        ``rint(true_means_dbm[state] + true_std_db * z)`` (whole dBm; with a
        receiver sensitivity, a reading below it is lost, NaN). Coverage is used
        only afterwards, for ``oracle_states`` (the cell where it is an oracle cell,
        ``NO_LABEL`` elsewhere), so the states
        and RSS do not depend on it.
        """
        n_steps = _check_int("n_steps", n_steps, 1)
        mask = self.oracle_mask(coverage)
        states = self.sample_states(n_steps, rng)
        z = rng.standard_normal((n_steps, self.n_aps))
        rss = np.rint(self.true_means_dbm[states] + self.true_std_db * z)
        if self.sensitivity_dbm is not None:
            rss = lose_below(rss, self.sensitivity_dbm)
        oracle = np.where(mask[states], states, NO_LABEL).astype(np.int64)
        return Play(rss_dbm=rss, true_states=states, oracle_states=oracle, weak_loglik=None,
                    step_s=1.0)


def _check_parts(dep: SimulatedDeployment) -> None:
    """A deployment's arrays and models agree on its cells and APs."""
    n, m = dep.layout.n_cells, dep.ap_xy_m.shape[0]
    if dep.ap_xy_m.shape != (m, 2) or m < 1:
        raise GreenlocError(f"ap_xy_m must be (M, 2) with M >= 1, got {dep.ap_xy_m.shape}")
    if dep.true_means_dbm.shape != (n, m):
        raise GreenlocError(
            f"true_means_dbm must be ({n}, {m}), got {dep.true_means_dbm.shape}")
    if sorted(np.asarray(dep.oracle_order).tolist()) != list(range(n)):
        raise GreenlocError(f"oracle_order must be a permutation of the {n} cells")
    for name, model in (("underlying", dep.underlying), ("control", dep.control)):
        if model.n_states != n or model.n_aps != m:
            raise GreenlocError(
                f"{name} has {model.n_states} states and {model.n_aps} APs; "
                f"the deployment has {n} cells and {m} APs")


def _checked_options(n_cells: int, n_aps: int, rng: np.random.Generator, *,
                     path_loss: PathLossModel | None, calibration_draws: int, snr_db: float,
                     min_std_db: float, sensitivity_dbm: float | None, missing: str
                     ) -> tuple[int, int, int, PathLossModel, float | None]:
    """:meth:`SimulatedDeployment.generate`'s options checked: the counts, the radio
    model (the default one for None) and the sensitivity."""
    if not isinstance(rng, np.random.Generator):
        raise GreenlocError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    n_cells = _check_int("n_cells", n_cells, 1)
    n_aps = _check_int("n_aps", n_aps, 1)
    draws = _check_int("calibration_draws", calibration_draws, 2)
    if not math.isfinite(snr_db):
        raise GreenlocError(f"snr_db must be finite, got {snr_db!r}")
    if not (math.isfinite(min_std_db) and min_std_db > 0):
        raise GreenlocError(f"min_std_db must be positive, got {min_std_db!r}")
    pl = PathLossModel() if path_loss is None else path_loss
    sensitivity_dbm = check_sensitivity(sensitivity_dbm)
    if missing not in MISSING:
        raise GreenlocError(f"missing must be one of {', '.join(MISSING)}, got {missing!r}")
    if missing != "ignore" and sensitivity_dbm is None:
        raise GreenlocError(f"missing={missing!r} needs a receiver sensitivity "
                            "(sensitivity_dbm): without one every reading is heard")
    return n_cells, n_aps, draws, pl, sensitivity_dbm


@dataclass(frozen=True, eq=False)
class TrueChain:
    """Paths of the true movement chain: a uniform start, then the transition rows."""

    transmat: FloatArray

    def sample_states(self, n_steps: int, rng: np.random.Generator) -> IntArray:
        """A path of ``n_steps`` states.

        Draws ``rng.integers(N)`` then ``rng.random(n_steps - 1)`` (inverse CDF).
        """
        n = self.transmat.shape[0]
        cum, last_possible = self._inverse_cdf
        states = np.empty(n_steps, dtype=np.int64)
        states[0] = int(rng.integers(n))
        u = rng.random(n_steps - 1)
        cum_rows = cum.tolist()
        prev = int(states[0])
        for t in range(1, n_steps):
            row = cum_rows[prev]
            j = bisect.bisect_right(row, u[t - 1] * row[-1])
            prev = j if j < n else int(last_possible[prev])
            states[t] = prev
        return states

    @cached_property
    def _inverse_cdf(self) -> tuple[FloatArray, IntArray]:
        """Cumulative transition rows and each row's last possible move (computed once)."""
        trans = self.transmat
        last_possible = np.array([int(np.flatnonzero(row > 0)[-1]) for row in trans])
        return np.cumsum(trans, axis=1), last_possible


PLAY_CACHE_SIZE = 1024
"""Plays (states and RSS) a source keeps for reuse."""


@dataclass(frozen=True, eq=False)
class SimulatedSource:
    """A :class:`~greenloc.observations.PlaySource` over a simulated deployment.

    Play ``i`` is ``deployment.sample_play(n_steps, rng_i, coverage)`` with
    ``rng_i = numpy.random.default_rng(numpy.random.SeedSequence(seed, spawn_key=(i,)))``
    for an int seed (the same stream as the ``i``-th child of
    ``SeedSequence(seed).spawn``; for a SeedSequence seed, its ``i``-th child,
    see :func:`child_seed`), so it is the same for every controller, and its
    states and RSS are the same for every coverage. Use a seed dedicated to the
    plays (not the one that drew the deployment) so that the two streams stay
    independent; :func:`make_source` does this.

    Parameters
    ----------
    deployment : SimulatedDeployment
    coverage : float
        Oracle coverage in (0, 1].
    n_steps : int, default 100
        Steps per play (T).
    seed : int, sequence of ints or SeedSequence, default 0
        The plays' seed (an int or sequence of ints is the SeedSequence entropy).
    """

    deployment: SimulatedDeployment
    coverage: float
    n_steps: int = 100
    seed: Seed = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "coverage", _check_coverage(self.coverage))
        object.__setattr__(self, "n_steps", _check_int("n_steps", self.n_steps, 1))
        object.__setattr__(self, "_seed_seq", as_seed_sequence(self.seed))
        object.__setattr__(self, "_mask", self.deployment.oracle_mask(self.coverage))
        object.__setattr__(self, "_paths", OrderedDict())
        object.__setattr__(self, "_plays", OrderedDict())

    @property
    def state_coords_m(self) -> FloatArray:
        """Cell centres in metres (N, 2)."""
        return self.deployment.state_coords_m

    @property
    def n_plays(self) -> int | None:
        """None: as many plays as asked for."""
        return None

    @property
    def oracle_cells(self) -> IntArray:
        """The oracle cells at this source's coverage (sorted)."""
        return self.deployment.oracle_cells(self.coverage)

    def with_coverage(self, coverage: float) -> SimulatedSource:
        """The same deployment, play length and seed at another oracle coverage.

        Its plays have the same states and RSS as this source's; only
        ``oracle_states`` differ (common random numbers across coverages).
        """
        other = replace(self, coverage=coverage)
        object.__setattr__(other, "_paths", self._paths)  # type: ignore[attr-defined]
        return other

    def rng_for(self, index: int) -> np.random.Generator:
        """The generator that draws play ``index``."""
        i = _check_int("play index", index, 0)
        ss: np.random.SeedSequence = self._seed_seq  # type: ignore[attr-defined]
        return np.random.default_rng(child_seed(ss, i))

    def play(self, index: int) -> Play:
        """Play number ``index`` (0-based), deterministic.

        The states and RSS of the most recent plays are kept (shared with the
        sources made by :meth:`with_coverage`), so runs over the same plays at
        several coverages or with several controllers draw each play once; so are
        the plays with this coverage's labels, which every controller then shares.
        """
        plays: OrderedDict[int, Play] = self._plays  # type: ignore[attr-defined]
        play = plays.get(index)
        if play is None:
            play = plays[index] = self._labelled(self._path(index))
            if len(plays) > PLAY_CACHE_SIZE:
                plays.popitem(last=False)
        return play

    def _path(self, index: int) -> Play:
        """Play ``index`` with every oracle on (its states and RSS), drawn once."""
        paths: OrderedDict[int, Play] = self._paths  # type: ignore[attr-defined]
        base = paths.get(index)
        if base is None:
            base = self.deployment.sample_play(self.n_steps, self.rng_for(index), 1.0)
            paths[index] = base
            if len(paths) > PLAY_CACHE_SIZE:
                paths.popitem(last=False)
        return base

    def _labelled(self, base: Play) -> Play:
        """``base`` with the oracle labels of this source's coverage."""
        mask: NDArray[np.bool_] = self._mask  # type: ignore[attr-defined]
        oracle = np.where(mask[base.true_states], base.true_states, NO_LABEL).astype(np.int64)
        return replace(base, oracle_states=oracle)


def make_source(*, n_cells: int = 20, n_aps: int = 6, coverage: float = 0.5,
                n_steps: int = 100, seed: Seed = 0, **deployment_options: Any
                ) -> SimulatedSource:
    """A simulated deployment and its play source from one seed.

    The deployment is drawn by ``default_rng(child_seed(seed, 0))`` and the plays
    use ``child_seed(seed, 1)`` as their seed: two independent streams, neither
    depending on ``coverage``, so the same seed gives the same layout, models and
    plays at every coverage and for every controller (common random numbers).
    ``seed`` may be an int, a sequence of ints or a SeedSequence (never mutated).

    Defaults (20 cells, 6 APs, coverage 0.5, 100 steps) sit inside the paper's
    ranges (10-30 cells, 5-8 APs, 10-100 % coverage, T = 100).
    ``deployment_options`` go to :meth:`SimulatedDeployment.generate`
    (``path_loss``, ``calibration_draws``, ``snr_db``, ``margin_m``,
    ``self_weight``, ``neighbour_weight``, ``min_std_db``).
    """
    deployment = SimulatedDeployment.generate(
        n_cells, n_aps, child_rng(seed, DEPLOYMENT_STREAM), **deployment_options)
    return SimulatedSource(deployment, coverage, n_steps=n_steps,
                           seed=child_seed(seed, PLAYS_STREAM))
