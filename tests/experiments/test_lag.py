"""The accuracy-against-delay study: each estimate as the parts it composes give it."""

from __future__ import annotations

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.evaluation import ReferenceErrors
from greenloc.experiments.lag import (
    POOLED,
    SMOOTHED,
    lag_markdown,
    lag_study,
    lagged_estimate,
)
from greenloc.experiments.validation import ValidationData, fit_train
from greenloc.hmm import ForwardFilter, GaussianHMM
from greenloc.home.stream import SequenceStream, StreamSequence
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import NO_LABEL

COORDS = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
CONFIG = ValidationConfig(play_seconds=20.0)


def _truth() -> GaussianHMM:
    return GaussianHMM.from_params(
        [0.5, 0.3, 0.2], [[0.9, 0.08, 0.02], [0.05, 0.9, 0.05], [0.02, 0.08, 0.9]],
        [[-50.0, -75.0], [-62.0, -62.0], [-75.0, -50.0]], [[6.0, 6.0]] * 3,
        hearprob=[[0.95, 0.5], [0.8, 0.8], [0.5, 0.95]])


def _data() -> ValidationData:
    truth = _truth()
    sequences = []
    for i, n in enumerate((70, 55, 64)):
        rss, states = truth.sample(n, rng=i)
        labels = states.copy()
        labels[::7] = NO_LABEL
        sequences.append(StreamSequence(
            name=f"0000{i + 1}", rss_dbm=rss, labels=labels,
            oracle_states=np.full(n, NO_LABEL), weak_states=np.full(n, NO_LABEL)))
    return ValidationData(sequences=tuple(sequences), coords_m=COORDS,
                          locations=("hall", "kitchen", "study"))


def test_lagged_estimate_is_the_smoother_then_its_flush() -> None:
    model = _truth()
    rss = model.sample(30, rng=5)[0]
    states, delays = lagged_estimate(model, rss, 0)
    filt = ForwardFilter(model)
    np.testing.assert_array_equal(states, [filt.step(x)[0] for x in rss])
    assert (delays == 0).all()
    states, delays = lagged_estimate(model, rss, 4)
    batch = [int(model.predict_proba(rss[: min(t + 4, 29) + 1])[t].argmax()) for t in range(30)]
    np.testing.assert_array_equal(states, batch)
    np.testing.assert_array_equal(delays, np.minimum(4, 29 - np.arange(30)))
    states, delays = lagged_estimate(model, rss, 30)
    np.testing.assert_array_equal(states, model.predict(rss))
    np.testing.assert_array_equal(delays, 29 - np.arange(30))


def test_study_scores_each_recording_left_out_as_validate_fits_and_scores_it() -> None:
    data = _data()
    study = lag_study(data, CONFIG, lags=(0, 3))
    assert list(study["estimate"].unique()) == ["filtered", "lag 3", SMOOTHED]
    assert list(study["recording"].unique()) == ["00001", "00002", "00003", POOLED]
    for seq in data.sequences:  # the smoothed estimate is validate's Control on the plays
        train = [s for s in data.sequences if s is not seq]
        model = fit_train(train, 3, CONFIG).model
        stream = SequenceStream([seq], CONFIG.play_windows, COORDS)
        ref = ReferenceErrors.compute(stream, {"control": model}, stream.n_plays,
                                      accuracy=True)
        weights = [(stream.play(i).true_states != NO_LABEL).sum() for i in range(stream.n_plays)]
        rows = study[study["recording"] == seq.name].set_index("estimate")
        assert rows.loc[SMOOTHED, "accuracy"] == pytest.approx(
            np.average(ref.errors_m["acc_control"], weights=weights))
        assert rows.loc[SMOOTHED, "error_m"] == pytest.approx(
            np.average(ref.errors_m["err_control_m"], weights=weights))
        assert rows.loc[SMOOTHED, "agree_smoothed"] == 1.0
        localiser = AdaptiveLocaliser(model, COORDS)
        filtered = np.concatenate([lagged_estimate(model, stream.play(i).rss_dbm, 0)[0]
                                   for i in range(stream.n_plays)])
        ok = seq.labels != NO_LABEL
        assert rows.loc["filtered", "accuracy"] == pytest.approx(
            np.mean(filtered[ok] == seq.labels[ok]))
        assert rows.loc["filtered", "error_m"] == pytest.approx(
            localiser.distances_m[filtered[ok], seq.labels[ok]].mean())
        assert rows.loc["filtered", "delay_s"] == 0.0
        starts = [stream.infos[i].start for i in range(stream.n_plays)]
        moves = np.flatnonzero(filtered[1:] != filtered[:-1]) + 1
        hours = seq.n_windows * CONFIG.window_seconds / 3600
        assert rows.loc["filtered", "changes_per_h"] == pytest.approx(
            np.isin(moves, starts, invert=True).sum() / hours)  # not across plays
        both = ok[1:] & ok[:-1] & (seq.labels[1:] != seq.labels[:-1])
        label_moves = np.flatnonzero(both) + 1
        assert list(rows["label_changes_per_h"]) == pytest.approx(
            [np.isin(label_moves, starts, invert=True).sum() / hours] * 3)
        # lag 3: 3 windows late but the last windows of each play, known at its end
        lengths = [stream.play(i).rss_dbm.shape[0] for i in range(stream.n_plays)]
        delay = sum(np.minimum(3, n - 1 - np.arange(n)).sum() for n in lengths) / sum(lengths)
        assert rows.loc["lag 3", "delay_s"] == pytest.approx(delay)
        assert rows.loc[SMOOTHED, "delay_s"] == pytest.approx(
            sum((n - 1) * n / 2 for n in lengths) / sum(lengths))
    pooled = study[study["recording"] == POOLED].set_index("estimate")
    each = study[study["recording"] != POOLED]
    for name, group in each.groupby("estimate"):
        n = group["n_labelled"]
        assert pooled.loc[name, "n_labelled"] == n.sum() == (
            sum((s.labels != NO_LABEL).sum() for s in data.sequences))
        assert pooled.loc[name, "accuracy"] == pytest.approx(np.average(group["accuracy"],
                                                                        weights=n))
    text = lag_markdown(study)
    assert "| lag 3 |" in text and "| 00002 |" in text and "| mean of recordings |" in text


@pytest.mark.parametrize("lags", [(), (-1,), (1.5,), (True,)])
def test_bad_lags_are_refused(lags: tuple) -> None:
    with pytest.raises(GreenlocError, match="lags must be integers >= 0"):
        lag_study(_data(), CONFIG, lags=lags)
