"""NaN semantics: a missing reading (or an unmodelled AP) is left out, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from greenloc import GaussianHMM

from .test_reference import random_model, reference_for


def _drop_ap(model: GaussianHMM, k: int) -> GaussianHMM:
    keep = [i for i in range(model.n_aps) if i != k]
    return GaussianHMM.from_params(model.startprob_, model.transmat_, model.means_[:, keep],
                                   model.stds_[:, keep])


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
def test_whole_column_nan_equals_model_without_that_ap(sparse: bool) -> None:
    rng = np.random.default_rng(1)
    model = random_model(rng, 5, 3, sparse=sparse)
    X = model.sample(50, rng=2)[0]
    X[:, 1] = np.nan
    reduced = _drop_ap(model, 1)
    Xr = X[:, [0, 2]]
    np.testing.assert_array_equal(model.emission_loglik(X), reduced.emission_loglik(Xr))
    np.testing.assert_allclose(model.predict_proba(X), reduced.predict_proba(Xr),
                               rtol=0, atol=1e-14)
    assert model.score(X) == pytest.approx(reduced.score(Xr), rel=1e-14)
    lp, path = model.decode(X)
    lp_r, path_r = reduced.decode(Xr)
    assert lp == pytest.approx(lp_r, rel=1e-14)
    np.testing.assert_array_equal(path, path_r)


def test_nan_at_some_steps_drops_the_ap_at_those_steps_only() -> None:
    rng = np.random.default_rng(4)
    model = random_model(rng, 4, 3)
    X = model.sample(30, rng=5)[0]
    missing = rng.random(30) < 0.4
    X[missing, 2] = np.nan
    logb = model.emission_loglik(X)
    reduced = _drop_ap(model, 2)
    # the steps where AP 2 is missing: the same emission terms as the model without it
    np.testing.assert_array_equal(logb[missing], reduced.emission_loglik(X[missing][:, :2]))
    # the other steps: the full model's terms
    np.testing.assert_array_equal(logb[~missing], model.emission_loglik(X[~missing]))
    assert not np.array_equal(logb[~missing], reduced.emission_loglik(X[~missing][:, :2]))


def test_mixed_nan_patterns_against_brute_force() -> None:
    rng = np.random.default_rng(6)
    model = random_model(rng, 3, 3, sparse=True)
    X = model.sample(6, rng=7)[0]
    X[[0, 2, 3, 5], [0, 1, 2, 0]] = np.nan
    X[4, :] = np.nan  # a step that no AP heard
    ref = reference_for(model, X)
    np.testing.assert_allclose(model.predict_proba(X), ref.posteriors, rtol=0, atol=1e-12)
    assert model.score(X) == pytest.approx(ref.loglik, abs=1e-10)
    assert model.decode(X)[0] == pytest.approx(ref.best_logprob, abs=1e-10)


def test_a_step_with_every_ap_missing_carries_no_evidence() -> None:
    rng = np.random.default_rng(8)
    model = random_model(rng, 4, 3)
    X = model.sample(20, rng=9)[0]
    np.testing.assert_array_equal(model.emission_loglik(np.full((3, 3), np.nan)), 0.0)

    # alone: the posterior is the start distribution and the likelihood 1
    blank = np.full((1, 3), np.nan)
    np.testing.assert_allclose(model.predict_proba(blank), model.startprob_[None], atol=1e-15)
    assert model.score(blank) == pytest.approx(0.0, abs=1e-15)

    # last step blank: its posterior is the prediction from the step before
    Xl = np.vstack([X, blank])
    post = model.predict_proba(Xl)
    np.testing.assert_allclose(post[:-1], model.predict_proba(X), rtol=0, atol=1e-13)
    np.testing.assert_allclose(post[-1], post[-2] @ model.transmat_, rtol=0, atol=1e-13)
    assert model.score(Xl) == pytest.approx(model.score(X), rel=1e-13)

    # first step blank: as starting one step later from startprob @ transmat
    Xf = np.vstack([blank, X])
    later = GaussianHMM.from_params(model.startprob_ @ model.transmat_, model.transmat_,
                                    model.means_, model.stds_)
    post = model.predict_proba(Xf)
    np.testing.assert_allclose(post[1:], later.predict_proba(X), rtol=0, atol=1e-13)
    assert model.score(Xf) == pytest.approx(later.score(X), rel=1e-13)

    # a blank step in the middle: only the neighbours inform it (checked by enumeration),
    # and it is not just the prediction from the past, since the future informs it too
    short = X[8:13].copy()
    short[2] = np.nan
    ref = reference_for(model, short)
    post = model.predict_proba(short)
    np.testing.assert_allclose(post, ref.posteriors, rtol=0, atol=1e-12)
    prediction = model.predict_proba(short[:2])[-1] @ model.transmat_
    assert np.max(np.abs(post[2] - prediction)) > 1e-3
    assert model.score(short) == pytest.approx(ref.loglik, abs=1e-10)


def test_nan_column_in_means_equals_dropping_the_ap() -> None:
    rng = np.random.default_rng(10)
    model = random_model(rng, 4, 3)
    X = model.sample(40, rng=11)[0]  # AP 0 is heard at every step
    means = model.means_.copy()
    means[:, 0] = np.nan
    unmodelled = GaussianHMM.from_params(model.startprob_, model.transmat_, means, model.stds_)
    reduced = _drop_ap(model, 0)
    np.testing.assert_array_equal(unmodelled.emission_loglik(X),
                                  reduced.emission_loglik(X[:, 1:]))
    np.testing.assert_allclose(unmodelled.predict_proba(X), reduced.predict_proba(X[:, 1:]),
                               rtol=0, atol=1e-14)
    assert unmodelled.score(X) == pytest.approx(reduced.score(X[:, 1:]), rel=1e-14)
    np.testing.assert_array_equal(unmodelled.decode(X)[1], reduced.decode(X[:, 1:])[1])
