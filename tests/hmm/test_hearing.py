"""Missing readings as evidence (``missing="hear"``): the fit of the hearing
probabilities, their prior, the emission term, and ``"ignore"`` left exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from greenloc import GaussianHMM, GreenlocError
from greenloc.hmm.stats import GaussianStats, hearing_probabilities

from .test_reference import brute_force, random_model

NAN = float("nan")


def _two_rooms() -> GaussianHMM:
    return GaussianHMM.from_params([0.5, 0.5], [[0.9, 0.1], [0.1, 0.9]],
                                   [[-50.0, -80.0], [-80.0, -50.0]], [[4.0, 4.0], [4.0, 4.0]],
                                   hearprob=[[0.9, 0.1], [0.2, 0.95]])


def test_emission_is_hearing_probability_times_gaussian() -> None:
    model = _two_rooms()
    X = np.array([[-55.0, NAN], [NAN, NAN], [-60.0, -62.0]])  # both APs hear at some step
    logb = model.emission_loglik(X)
    p = model.hearprob_
    expected = np.empty((3, 2))
    for j in range(2):
        expected[0, j] = (np.log(p[j, 0]) + norm.logpdf(-55.0, model.means_[j, 0], 4.0)
                          + np.log(1 - p[j, 1]))
        expected[1, j] = np.log(1 - p[j, 0]) + np.log(1 - p[j, 1])
        expected[2, j] = (np.log(p[j, 0]) + norm.logpdf(-60.0, model.means_[j, 0], 4.0)
                          + np.log(p[j, 1]) + norm.logpdf(-62.0, model.means_[j, 1], 4.0))
    np.testing.assert_allclose(logb, expected, rtol=1e-13)
    # a silent step now says something: AP 1 not hearing points to room 0
    post = model.predict_proba(np.array([[NAN, NAN], [NAN, -60.0]]))
    assert post[0, 0] > 0.5


def test_an_ap_silent_for_the_whole_sequence_is_left_out() -> None:
    model = _two_rooms()
    X = np.array([[-55.0, NAN], [-70.0, NAN], [-60.0, NAN]])
    without_ap1 = GaussianHMM.from_params(
        model.startprob_, model.transmat_, model.means_[:, :1], model.stds_[:, :1],
        hearprob=model.hearprob_[:, :1])
    np.testing.assert_allclose(model.emission_loglik(X), without_ap1.emission_loglik(X[:, :1]),
                               rtol=1e-14)
    np.testing.assert_allclose(model.predict_proba(X), without_ap1.predict_proba(X[:, :1]),
                               atol=1e-14)
    # in a batch, each sequence on its own
    Y = np.array([[-55.0, NAN], [-70.0, -50.0], [-60.0, NAN]])
    both = model.predict_proba(np.stack([X, Y]))
    np.testing.assert_allclose(both[0], model.predict_proba(X), atol=1e-14)
    np.testing.assert_allclose(both[1], model.predict_proba(Y), atol=1e-14)
    assert not np.allclose(both[0], both[1])


def test_ignore_is_bit_for_bit_the_model_without_hearing() -> None:
    rng = np.random.default_rng(0)
    base = random_model(rng, 4, 3)
    X = base.sample(60, rng=1)[0]
    X[rng.random(X.shape) < 0.4] = NAN
    ignoring = base.with_params(hearprob=rng.uniform(0.1, 0.9, (4, 3)))
    ignoring.missing = "ignore"
    assert ignoring.hearing is None
    for method in ("predict_proba", "score", "emission_loglik"):
        np.testing.assert_array_equal(getattr(ignoring, method)(X), getattr(base, method)(X))
    np.testing.assert_array_equal(ignoring.decode(X)[1], base.decode(X)[1])


def test_hearing_matches_brute_force_on_a_batch_and_viterbi() -> None:
    rng = np.random.default_rng(5)
    model = random_model(rng, 3, 2, sparse=True).with_params(
        hearprob=rng.uniform(0.05, 0.95, (3, 2)))
    X = np.stack([model.sample(5, rng=s)[0] for s in range(4)])
    post = model.predict_proba(X)
    score = model.score(X)
    logprob, paths = model.decode(X)
    for b in range(4):
        ref = brute_force(model.startprob_, model.transmat_, model.means_, model.stds_, X[b],
                          hearprob=model.hearprob_)
        np.testing.assert_allclose(post[b], ref.posteriors, atol=1e-10)
        assert score[b] == pytest.approx(ref.loglik, abs=1e-9)
        assert logprob[b] == pytest.approx(ref.best_logprob, abs=1e-9)
        assert tuple(paths[b].tolist()) in ref.best_paths


def test_fit_counts_hearing_with_the_documented_prior() -> None:
    # state 0: AP 0 heard 3 of 4 steps, AP 1 never; state 1: AP 1 heard 2 of 2, AP 0 never
    X = np.array([[-50.0, NAN], [-51.0, NAN], [NAN, NAN], [-52.0, NAN],
                  [NAN, -60.0], [NAN, -61.0]])
    labels = np.array([0, 0, 0, 0, 1, 1])
    model = GaussianHMM(missing="hear", hear_prior=2.0).fit(X, labels)
    house = np.array([(3 + 1) / (6 + 2), (2 + 1) / (6 + 2)])
    expected = np.array([[(3 + 2 * house[0]) / (4 + 2), (0 + 2 * house[1]) / (4 + 2)],
                         [(0 + 2 * house[0]) / (2 + 2), (2 + 2 * house[1]) / (2 + 2)]])
    np.testing.assert_allclose(model.hearprob_, expected, rtol=1e-14)
    # the Gaussians are those of the model without hearing
    plain = GaussianHMM().fit(X, labels)
    np.testing.assert_array_equal(model.means_, plain.means_)
    np.testing.assert_array_equal(model.stds_, plain.stds_)
    assert not hasattr(plain, "hearprob_")


def test_a_state_without_labels_gets_the_house_rate() -> None:
    stats = GaussianStats.from_labels(np.array([[-50.0], [NAN], [-52.0]]), np.array([0, 0, 0]),
                                      3)
    p = hearing_probabilities(stats, 5.0)
    house = (2 + 1) / (3 + 2)
    assert p[1, 0] == pytest.approx(house) and p[2, 0] == pytest.approx(house)
    assert 0 < p.min() and p.max() < 1


def test_always_heard_stays_strictly_inside_zero_one() -> None:
    X = np.full((50, 1), -60.0)
    model = GaussianHMM(missing="hear", hear_prior=0.5).fit(X, np.zeros(50, dtype=np.int64))
    assert 0 < model.hearprob_[0, 0] < 1
    assert np.isfinite(model.emission_loglik(np.array([[NAN]]))).all()


def test_responsibility_statistics_count_windows() -> None:
    x = np.array([[-50.0], [NAN]])
    resp = np.array([[0.25, 0.75], [1.0, 0.0]])
    stats = GaussianStats.from_responsibilities(x, resp)
    np.testing.assert_allclose(stats.windows, [1.25, 0.75])
    np.testing.assert_allclose(stats.mass[:, 0], [0.25, 0.75])


def test_sample_misses_readings_at_one_minus_the_hearing_probability() -> None:
    model = _two_rooms()
    model.transmat_ = np.eye(2)
    model.startprob_ = np.array([1.0, 0.0])
    X, states = model.sample(20_000, rng=3)
    assert (states == 0).all()
    heard = ~np.isnan(X)
    assert heard[:, 0].mean() == pytest.approx(0.9, abs=0.01)
    assert heard[:, 1].mean() == pytest.approx(0.1, abs=0.01)
    # "ignore" draws exactly what it drew before: no reading lost
    plain = GaussianHMM.from_params(model.startprob_, model.transmat_, model.means_, model.stds_)
    assert not np.isnan(plain.sample(100, rng=3)[0]).any()


def test_copy_with_params_and_settings_carry_the_hearing() -> None:
    model = _two_rooms()
    twin = model.copy()
    assert twin.missing == "hear"
    np.testing.assert_array_equal(twin.hearprob_, model.hearprob_)
    assert not twin.hearprob_.flags.writeable  # read-only, so sharing it is safe
    moved = model.with_params(means=model.means_ + 1.0)
    np.testing.assert_array_equal(moved.hearprob_, model.hearprob_)
    assert GaussianHMM(**model.settings()).missing == "hear"


@pytest.mark.parametrize("bad, match", [
    ([[0.0, 0.5], [0.5, 0.5]], "strictly between 0 and 1"),
    ([[1.0, 0.5], [0.5, 0.5]], "strictly between 0 and 1"),
    ([[NAN, 0.5], [0.5, 0.5]], "strictly between 0 and 1"),
    ([[0.5, 0.5]], "shape of means_"),
])
def test_invalid_hearing_probabilities_are_rejected(bad: list[list[float]], match: str) -> None:
    with pytest.raises(GreenlocError, match=match):
        GaussianHMM.from_params([0.5, 0.5], [[0.5, 0.5], [0.5, 0.5]], [[-50.0, -60.0]] * 2,
                                [[3.0, 3.0]] * 2, hearprob=bad)


def test_unmodelled_column_of_hearing_is_not_read() -> None:
    model = GaussianHMM.from_params([0.5, 0.5], [[0.5, 0.5], [0.5, 0.5]],
                                    [[-50.0, NAN], [-60.0, NAN]], [[3.0, 1.0]] * 2,
                                    hearprob=[[0.5, NAN], [0.7, NAN]])
    X = np.array([[-55.0, NAN], [-55.0, -40.0]])
    logb = model.emission_loglik(X)
    np.testing.assert_array_equal(logb[0], logb[1])


def test_settings_are_checked() -> None:
    with pytest.raises(GreenlocError, match="missing must be one of"):
        GaussianHMM(missing="impute")
    with pytest.raises(GreenlocError, match="hear_prior"):
        GaussianHMM(hear_prior=0.0)
    with pytest.raises(GreenlocError, match="no hearprob_"):
        GaussianHMM.from_params([1.0], [[1.0]], [[-50.0]], [[3.0]], missing="hear")
