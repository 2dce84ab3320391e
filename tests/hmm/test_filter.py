"""The online forward filter equals the batch posterior of the steps seen so far."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.errors import GreenlocError
from greenloc.hmm import ForwardFilter, GaussianHMM

from .test_reference import random_model


def _filtered(model: GaussianHMM, X: np.ndarray) -> tuple[np.ndarray, list[tuple[int, float]]]:
    filt = ForwardFilter(model)
    steps = [filt.step(x) for x in X]
    return np.asarray(filt.alpha), steps


def _check_window_by_window(model: GaussianHMM, X: np.ndarray) -> None:
    filt = ForwardFilter(model)
    for t in range(X.shape[0]):
        best, prob = filt.step(X[t])
        batch = model.predict_proba(X[: t + 1])[-1]
        np.testing.assert_allclose(filt.alpha, batch, rtol=0, atol=1e-10)
        assert prob == pytest.approx(batch[best], abs=1e-10)
        assert batch[best] == pytest.approx(batch.max(), abs=1e-10)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_states=st.integers(1, 6), n_aps=st.integers(1, 4),
       n_steps=st.integers(1, 25), sparse=st.booleans(), missing=st.floats(0.0, 0.9))
def test_filter_equals_batch_posterior_at_every_step(seed: int, n_states: int, n_aps: int,
                                                      n_steps: int, sparse: bool,
                                                      missing: float) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_states, n_aps, sparse=sparse)
    X = model.sample(n_steps, rng=rng)[0]
    X[rng.random(X.shape) < missing] = np.nan
    _check_window_by_window(model, X)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_states=st.integers(1, 5), n_aps=st.integers(1, 4),
       n_steps=st.integers(1, 20), sparse=st.booleans())
def test_filter_with_hearing_equals_batch_posterior(seed: int, n_states: int, n_aps: int,
                                                    n_steps: int, sparse: bool) -> None:
    rng = np.random.default_rng(seed)
    base = random_model(rng, n_states, n_aps, sparse=sparse)
    model = base.with_params(hearprob=rng.uniform(0.02, 0.98, (n_states, n_aps)))
    X = model.sample(n_steps, rng=rng)[0]
    _check_window_by_window(model, X)
    if n_aps > 1:  # an AP that first hears late: the stretch is refolded
        late = X.copy()
        late[: n_steps // 2, 1] = np.nan
        _check_window_by_window(model, late)
        filt = ForwardFilter(model)
        for x in late:
            filt.step(x)
        filt.reset()
        again = ForwardFilter(model)
        for x in late[:3]:
            filt.step(x)
            again.step(x)
        np.testing.assert_array_equal(filt.alpha, again.alpha)
    if n_aps > 1:  # an unmodelled AP stays out, heard or not
        means = model.means_.copy()
        means[:, 0] = np.nan  # parameters are read-only: a change is a new array
        model.means_ = means
        _check_window_by_window(model, X)


def test_unmodelled_ap_is_left_out_as_in_the_engine() -> None:
    rng = np.random.default_rng(3)
    model = random_model(rng, 4, 3)
    means = model.means_.copy()
    means[:, 2] = np.nan
    model.means_ = means
    X = model.sample(20, rng=4)[0]
    X[:, 2] = rng.uniform(-90, -40, 20)
    _check_window_by_window(model, X)


def test_far_readings_underflow_to_the_log_path_and_still_match() -> None:
    model = GaussianHMM.from_params([0.5, 0.5], [[0.9, 0.1], [0.2, 0.8]],
                                    [[-50.0, -80.0], [-80.0, -50.0]], [[1.0, 1.0], [1.0, 1.0]])
    X = np.array([[-50.0, -80.0], [400.0, -400.0], [-80.0, -50.0]])
    _check_window_by_window(model, X)


def test_reset_starts_a_new_stretch_from_startprob() -> None:
    rng = np.random.default_rng(8)
    model = random_model(rng, 3, 2)
    X = model.sample(10, rng=9)[0]
    filt = ForwardFilter(model)
    for x in X:
        filt.step(x)
    filt.reset()
    assert filt.alpha is None
    again, _ = _filtered(model, X[:4])
    for x in X[:4]:
        filt.step(x)
    np.testing.assert_array_equal(filt.alpha, again)


def test_all_missing_step_is_the_prediction_alone() -> None:
    model = GaussianHMM.from_params([0.25, 0.75], [[0.5, 0.5], [0.1, 0.9]],
                                    [[-50.0], [-70.0]], [[3.0], [3.0]])
    filt = ForwardFilter(model)
    filt.step(np.array([np.nan]))
    np.testing.assert_allclose(filt.alpha, model.startprob_)
    filt.step(np.array([np.nan]))
    np.testing.assert_allclose(filt.alpha, model.startprob_ @ model.transmat_)


def test_wrong_width_is_refused() -> None:
    filt = ForwardFilter(random_model(np.random.default_rng(0), 3, 2))
    with pytest.raises(GreenlocError, match=r"shape \(2,\)"):
        filt.step(np.zeros(3))
