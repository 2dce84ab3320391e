"""The reference models a simulated deployment builds: the calibration sample, the
Underlying and Control HMMs fitted on it (``docs/simulation.md``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.hmm.stats import sample_gaussians
from greenloc.sim.layout import Layout
from greenloc.sim.radio import PathLossModel, awgn, awgn_noise_variance, lose_below

FloatArray = NDArray[np.float64]

MIN_TRANSITION_PROB = 1e-6
"""Floor on a possible move's noised transition weight (before rows are renormalised)."""


@dataclass(frozen=True, eq=False)
class ReferenceModels:
    """The calibration sample and the two HMMs fitted on it.

    Attributes
    ----------
    calibration_dbm : ndarray (N, M, D)
        D rounded draws per cell and AP (NaN a reading lost below the sensitivity).
    underlying, control : GaussianHMM
        The Gaussians of the sample with the true transitions, and of the sample plus
        AWGN with AWGN-noised transitions on the true support; a uniform start.
    control_noise_std_db : float
        Standard deviation (dB) of the AWGN added to the calibration sample.
    transition_noise_std : float
        Standard deviation of the AWGN added to the true transition matrix.
    """

    calibration_dbm: FloatArray
    underlying: GaussianHMM
    control: GaussianHMM
    control_noise_std_db: float
    transition_noise_std: float

    @classmethod
    def draw(cls, layout: Layout, distance_m: FloatArray, path_loss: PathLossModel,
             draws: int, rng: np.random.Generator, *, snr_db: float, min_std_db: float,
             sensitivity_dbm: float | None, missing: str, hear_prior: float
             ) -> ReferenceModels:
        """Draw the calibration sample (cells x APs x ``draws``), then its Control noise
        and the transitions' (see :meth:`SimulatedDeployment.generate
        <greenloc.sim.SimulatedDeployment.generate>`)."""
        n_cells, n_aps = distance_m.shape
        calib = path_loss.sample_rss_dbm(np.broadcast_to(distance_m[:, :, np.newaxis],
                                                         (n_cells, n_aps, draws)), rng)
        start = np.full(n_cells, 1.0 / n_cells)
        if sensitivity_dbm is None:
            u_means, u_stds = sample_gaussians(calib, min_std_db)
            noise_std = math.sqrt(awgn_noise_variance(calib, snr_db))
            noisy_calib = awgn(calib, snr_db, rng)
            c_means, c_stds = sample_gaussians(noisy_calib, min_std_db)
            trans_noise_std = math.sqrt(awgn_noise_variance(layout.transmat, snr_db))
            c_trans = noisy_transmat(layout.transmat, snr_db, rng)
            underlying = GaussianHMM.from_params(start, layout.transmat, u_means, u_stds,
                                                 min_std_db=min_std_db)
            control = GaussianHMM.from_params(start, c_trans, c_means, c_stds,
                                              min_std_db=min_std_db)
        else:
            calib = lose_below(calib, sensitivity_dbm)
            heard = np.isfinite(calib)
            if not heard.any():
                raise GreenlocError(
                    f"no calibration reading is above the sensitivity {sensitivity_dbm:g} dBm "
                    "(every AP too far from every cell): lower sensitivity_dbm")
            # the Control noise on the readings heard (its power measured on them): the
            # same draws as awgn, a lost reading stays lost
            noise_std = math.sqrt(awgn_noise_variance(calib[heard], snr_db))
            noisy_calib = calib + noise_std * rng.standard_normal(calib.shape)
            trans_noise_std = math.sqrt(awgn_noise_variance(layout.transmat, snr_db))
            c_trans = noisy_transmat(layout.transmat, snr_db, rng)
            settings = {"min_std_db": min_std_db, "missing": missing, "hear_prior": hear_prior}
            underlying = fit_on_calibration(calib, start, layout.transmat, settings)
            control = fit_on_calibration(noisy_calib, start, c_trans, settings)
        return cls(calib, underlying, control, noise_std, trans_noise_std)


def noisy_transmat(transmat: FloatArray, snr_db: float, rng: np.random.Generator,
                   min_prob: float = MIN_TRANSITION_PROB) -> FloatArray:
    """The Control transitions: ``awgn`` of the true matrix, support kept, rows renormalised.

    The noise is :func:`greenloc.sim.radio.awgn` applied to the whole matrix
    (power measured over all its entries, zeros included). Then impossible
    moves (true probability 0) are set back to exactly 0; possible moves take
    the absolute value of their noised weight (a negative is reflected), floored
    at ``min_prob`` so they stay strictly positive; rows are renormalised.
    """
    t = np.asarray(transmat, dtype=np.float64)
    noised = awgn(t, snr_db, rng)
    allowed = t > 0
    out = np.where(allowed, np.maximum(np.abs(noised), min_prob), 0.0)
    return np.asarray(out / out.sum(axis=1, keepdims=True), dtype=np.float64)


def fit_on_calibration(samples: FloatArray, startprob: FloatArray, transmat: FloatArray,
                       settings: dict[str, Any]) -> GaussianHMM:
    """The emissions of a calibration sample (N, M, D; NaN a lost reading) fitted by
    :meth:`GaussianHMM.fit <greenloc.hmm.GaussianHMM.fit>` (each cell's D draws a
    labelled sequence; ``settings`` its constructor's), with ``startprob`` and
    ``transmat``: a (cell, AP) heard fewer than twice gets the AP's house-wide Gaussian,
    an AP never heard a NaN column, and with ``missing="hear"`` each cell's hearing
    probability is the share of its draws heard, shrunk towards the AP's rate."""
    n, _, d = samples.shape
    fitted = GaussianHMM(**settings).fit(
        [np.ascontiguousarray(samples[j].T) for j in range(n)],
        [np.full(d, j, dtype=np.int64) for j in range(n)], n)
    return GaussianHMM.from_params(startprob, transmat, fitted.means_, fitted.stds_,
                                   hearprob=fitted.hearing, **fitted.settings())
