"""Accuracy against delay of the live estimate: filtered, a fixed lag, the play's smoothed.

Each labelled SPHERE recording is left out in turn (scenario ``L`` of the validation,
:func:`~greenloc.experiments.validation.split_for_run`): the Control model is fitted
on the others as ``greenloc validate`` fits it
(:func:`~greenloc.experiments.validation.fit_train`), and the recording is cut into
plays (:class:`~greenloc.home.stream.SequenceStream`). Every play is one stretch,
as in ``greenloc serve``: the estimate of each window is the most probable location of
:class:`~greenloc.hmm.FixedLagSmoother` at each lag (lag 0 is the filtered estimate the
service publishes), and of the play's smoothed posterior (the Control's decoding of
the play, which ``greenloc validate`` scores as ``acc_control``), all from the RSS
alone. Scored against the labels: room accuracy and mean error in metres (between
the room centroids), per recording and pooled over the labelled windows, with the
mean delay of each estimate (a window's estimate is known ``L`` windows after it
ends, or at the end of the play when that comes first). See ``docs/live.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.validation import (
    LEAVE_ONE_OUT,
    ValidationData,
    fit_train,
    split_for_run,
)
from greenloc.hmm import FixedLagSmoother, GaussianHMM
from greenloc.home.stream import SequenceStream
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import NO_LABEL

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

LAGS = (0, 2, 5, 10)
"""The lags measured by default (windows)."""
SMOOTHED = "smoothed"
"""The estimate of the play's smoothed posterior."""
POOLED = "all"
"""The ``recording`` of the rows pooled over every recording's labelled windows."""
COLUMNS = ("recording", "estimate", "lag_windows", "delay_s", "n_labelled", "accuracy",
           "error_m", "agree_smoothed", "changes_per_h", "label_changes_per_h")
"""The study's columns: ``lag_windows`` is NaN for the smoothed estimate, ``delay_s``
the mean delay over the windows (seconds after each window's end), ``agree_smoothed``
the share of the windows (labelled or not) whose location is the smoothed one,
``changes_per_h`` how often the estimate moves from one window to the next within a
play (per hour of windows) and ``label_changes_per_h`` how often the labels do (two
labelled windows in a row that differ)."""


def estimate_name(lag_windows: int) -> str:
    """The table's name of the estimate at lag ``lag_windows`` (0: ``filtered``)."""
    return "filtered" if lag_windows == 0 else f"lag {lag_windows}"


def lagged_estimate(model: GaussianHMM, rss_dbm: FloatArray, lag_windows: int
                    ) -> tuple[IntArray, IntArray]:
    """The most probable location of each window of one stretch (T, M) at lag
    ``lag_windows``, and the delay of each (windows after its own, when it is known)."""
    smoother = FixedLagSmoother(model, lag_windows)
    n = rss_dbm.shape[0]
    states = np.empty(n, dtype=np.int64)
    delays = np.empty(n, dtype=np.int64)
    for t in range(n):
        for w, posterior in smoother.step(rss_dbm[t]):
            states[w], delays[w] = int(posterior.argmax()), t - w
    for w, posterior in smoother.flush():
        states[w], delays[w] = int(posterior.argmax()), n - 1 - w
    return states, delays


def play_estimates(localiser: AdaptiveLocaliser, rss_dbm: FloatArray,
                   lags: Sequence[int]) -> dict[str, tuple[IntArray, IntArray]]:
    """Every estimate of one play's windows: name -> (locations, delays in windows)."""
    out = {estimate_name(lag): lagged_estimate(localiser.model, rss_dbm, lag) for lag in lags}
    n = rss_dbm.shape[0]
    out[SMOOTHED] = (localiser.localise(rss_dbm)[0], n - 1 - np.arange(n, dtype=np.int64))
    return out


def _sums(predicted: IntArray, delays: IntArray, truth: IntArray, smoothed: IntArray,
          distances_m: FloatArray) -> FloatArray:
    """Labelled windows, right ones, summed error (m), summed delay (windows), windows,
    windows as smoothed, changes of the estimate, changes of the labels."""
    ok = truth != NO_LABEL
    both = ok[1:] & ok[:-1]
    return np.array([ok.sum(), (predicted[ok] == truth[ok]).sum(),
                     distances_m[predicted[ok], truth[ok]].sum(), delays.sum(),
                     predicted.shape[0], (predicted == smoothed).sum(),
                     (predicted[1:] != predicted[:-1]).sum(),
                     (both & (truth[1:] != truth[:-1])).sum()], dtype=np.float64)


def lag_study(data: ValidationData, config: ValidationConfig,
              lags: Sequence[int] = LAGS) -> pd.DataFrame:
    """The accuracy of each estimate per recording left out, then pooled (:data:`COLUMNS`).

    ``config`` gives the fit (:attr:`ValidationConfig.fit`) and the plays
    (``play_windows``); its scenario is replaced by leave-one-out.
    """
    if not lags or any(isinstance(lag, bool) or int(lag) != lag or lag < 0 for lag in lags):
        raise GreenlocError(f"lags must be integers >= 0, got {list(lags)!r}")
    loo = replace(config, scenario=LEAVE_ONE_OUT)
    names = sorted(data.names)
    n_states = len(data.locations)
    estimates = [*(estimate_name(int(lag)) for lag in lags), SMOOTHED]
    lag_of = {**{estimate_name(int(lag)): float(lag) for lag in lags}, SMOOTHED: math.nan}
    window_s = config.window_seconds
    totals = {e: np.zeros(8) for e in estimates}  # as _sums
    rows = []
    for run in range(len(names)):
        train_names, test_names = split_for_run(names, loo, run)
        model = fit_train(data.by_name(train_names), n_states, loo).model
        stream = SequenceStream(data.by_name(test_names), loo.play_windows, data.coords_m)
        localiser = AdaptiveLocaliser(model, stream.state_coords_m)
        sums = {e: np.zeros(8) for e in estimates}
        for i in range(stream.n_plays):
            play = stream.play(i)
            estimated = play_estimates(localiser, play.rss_dbm, lags)
            smoothed = estimated[SMOOTHED][0]
            for name, (states, delays) in estimated.items():
                sums[name] += _sums(states, delays, play.true_states, smoothed,
                                    localiser.distances_m)
        for name in estimates:
            rows.append(_row(test_names[0], name, lag_of[name], sums[name], window_s))
            totals[name] += sums[name]
    rows += [_row(POOLED, name, lag_of[name], totals[name], window_s) for name in estimates]
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _row(recording: str, estimate: str, lag: float, sums: FloatArray,
         window_s: float) -> dict[str, object]:
    labelled, right, error_m, delay, windows, agree, changes, label_changes = sums
    per_h = 3600.0 / (windows * window_s)
    return {"recording": recording, "estimate": estimate, "lag_windows": lag,
            "delay_s": delay / windows * window_s, "n_labelled": int(labelled),
            "accuracy": right / labelled if labelled else math.nan,
            "error_m": error_m / labelled if labelled else math.nan,
            "agree_smoothed": agree / windows, "changes_per_h": changes * per_h,
            "label_changes_per_h": label_changes * per_h}


def lag_markdown(study: pd.DataFrame) -> str:
    """The study as two markdown tables: pooled over the windows (delay, accuracy,
    error, agreement with the smoothed estimate and changes of each estimate, and the
    labels' changes), then room accuracy
    per recording, pooled, and the mean of the recordings (how ``greenloc validate``
    averages its runs)."""
    pooled = study[study["recording"] == POOLED]
    lines = ["| estimate | mean delay (s) | room accuracy | mean error (m) | as smoothed "
             "| changes per hour |", "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r.estimate} | {r.delay_s:.1f} | {100 * r.accuracy:.1f} % | "
              f"{r.error_m:.2f} | {100 * r.agree_smoothed:.1f} % | {r.changes_per_h:.0f} |"
              for r in pooled.itertuples()]
    lines.append(f"| (the labels) | | | | | {pooled['label_changes_per_h'].iloc[0]:.0f} |")
    estimates = list(pooled["estimate"])
    lines += ["", "| recording | labelled windows | " + " | ".join(estimates) + " |",
              "|---|---:|" + "---:|" * len(estimates)]
    for recording, group in study.groupby("recording", sort=False):
        acc = dict(zip(group["estimate"], group["accuracy"], strict=True))
        n = int(group["n_labelled"].iloc[0])
        lines.append(f"| {recording} | {n} | "
                     + " | ".join(f"{100 * acc[e]:.1f} %" for e in estimates) + " |")
    each = study[study["recording"] != POOLED].groupby("estimate")["accuracy"].mean()
    lines.append("| mean of recordings | | "
                 + " | ".join(f"{100 * each[e]:.1f} %" for e in estimates) + " |")
    return "\n".join(lines) + "\n"
