"""The fixed-lag smoother equals the batch posterior of the steps seen so far, ``L`` steps
back; a known state (a correction) is the batch posterior with that state pinned."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.errors import GreenlocError
from greenloc.hmm import FixedLagSmoother, ForwardFilter, GaussianHMM

from .test_hmmlearn import _hmmlearn_twin
from .test_reference import random_model

ATOL = 1e-10


def _case(seed: int, n_states: int, n_aps: int, n_steps: int, sparse: bool, hearing: bool,
          missing: float, n_known: int) -> tuple[GaussianHMM, np.ndarray, list[int | None]]:
    """A model, readings (NaN where missing, an AP that first hears late) and the known
    states of a few steps (the sampled truth, so always possible)."""
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_states, n_aps, sparse=sparse)
    if hearing:
        model = model.with_params(hearprob=rng.uniform(0.02, 0.98, (n_states, n_aps)))
    X, states = model.sample(n_steps, rng=rng)
    X[rng.random(X.shape) < missing] = np.nan
    if n_aps > 1:
        X[: n_steps // 2, -1] = np.nan  # refolds with hearing
    known: list[int | None] = [None] * n_steps
    for t in rng.choice(n_steps, size=min(n_known, n_steps), replace=False):
        known[int(t)] = int(states[t])
    return model, X, known


def _evidence(known: list[int | None], n_states: int) -> np.ndarray:
    ev = np.zeros((len(known), n_states))
    for t, k in enumerate(known):
        if k is not None:
            ev[t] = -np.inf
            ev[t, k] = 0.0
    return ev


cases = st.fixed_dictionaries({
    "seed": st.integers(0, 2**32 - 1), "n_states": st.integers(1, 5),
    "n_aps": st.integers(1, 4), "n_steps": st.integers(1, 18), "sparse": st.booleans(),
    "hearing": st.booleans(), "missing": st.floats(0.0, 0.8), "n_known": st.integers(0, 3)})


@settings(max_examples=60, deadline=None)
@given(case=cases, lag=st.integers(0, 6))
def test_each_step_gives_the_batch_posterior_lag_steps_back(case: dict, lag: int) -> None:
    model, X, known = _case(**case)
    ev = _evidence(known, model.n_states)
    smoother = FixedLagSmoother(model, lag)
    got: dict[int, np.ndarray] = {}
    for t in range(X.shape[0]):
        out = smoother.step(X[t], known_state=known[t])
        if t < lag:
            assert out == []
            continue
        assert [i for i, _ in out] == [t - lag]
        batch = model.predict_proba(X[: t + 1], evidence=ev[: t + 1])
        np.testing.assert_allclose(out[0][1], batch[t - lag], rtol=0, atol=ATOL)
        got[t - lag] = out[0][1]
    rest = smoother.flush()
    n = X.shape[0]
    assert [i for i, _ in rest] == list(range(max(n - lag, 0), n))
    whole = model.predict_proba(X, evidence=ev)
    for i, row in rest:
        np.testing.assert_allclose(row, whole[i], rtol=0, atol=ATOL)
    for t, k in enumerate(known):
        if k is not None:
            row = got.get(t, dict(rest).get(t))
            np.testing.assert_array_equal(row, np.eye(model.n_states)[k])


@settings(max_examples=40, deadline=None)
@given(case=cases)
def test_lag_zero_is_the_forward_filter_exactly(case: dict) -> None:
    model, X, known = _case(**case)
    smoother = FixedLagSmoother(model, 0)
    filt = ForwardFilter(model)
    for t in range(X.shape[0]):
        filt.step(X[t], known_state=known[t])
        [(i, row)] = smoother.step(X[t], known_state=known[t])
        assert i == t
        np.testing.assert_array_equal(row, filt.alpha)
    assert smoother.flush() == []


@settings(max_examples=40, deadline=None)
@given(case=cases, extra=st.integers(0, 5))
def test_a_lag_past_the_stretch_flushes_the_batch_smoothed_posteriors(case: dict,
                                                                      extra: int) -> None:
    model, X, known = _case(**case)
    smoother = FixedLagSmoother(model, X.shape[0] + extra)
    for t in range(X.shape[0]):
        assert smoother.step(X[t], known_state=known[t]) == []
    rest = smoother.flush()
    assert [i for i, _ in rest] == list(range(X.shape[0]))
    whole = model.predict_proba(X, evidence=_evidence(known, model.n_states))
    np.testing.assert_allclose(np.array([row for _, row in rest]), whole, rtol=0, atol=ATOL)


@settings(max_examples=30, deadline=None)
@given(case=cases)
def test_forward_filter_with_known_states_is_the_pinned_batch_posterior(case: dict) -> None:
    model, X, known = _case(**case)
    ev = _evidence(known, model.n_states)
    filt = ForwardFilter(model)
    for t in range(X.shape[0]):
        best, prob = filt.step(X[t], known_state=known[t])
        batch = model.predict_proba(X[: t + 1], evidence=ev[: t + 1])[-1]
        np.testing.assert_allclose(filt.alpha, batch, rtol=0, atol=ATOL)
        if known[t] is not None:
            assert (best, prob) == (known[t], 1.0)


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
def test_whole_stretch_matches_hmmlearn(sparse: bool) -> None:
    rng = np.random.default_rng(11)
    model = random_model(rng, 6, 3, sparse=sparse)
    X = model.sample(60, rng=12)[0]
    smoother = FixedLagSmoother(model, 60)
    for x in X:
        smoother.step(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # hmmlearn's log(0) on sparse rows
        ref = _hmmlearn_twin(model).predict_proba(X)
    got = np.array([row for _, row in smoother.flush()])
    assert np.max(np.abs(got - ref)) <= 1e-8


def test_lag_rows_match_hmmlearn_on_each_prefix() -> None:
    rng = np.random.default_rng(21)
    model = random_model(rng, 4, 3)
    X = model.sample(25, rng=22)[0]
    twin = _hmmlearn_twin(model)
    smoother = FixedLagSmoother(model, 3)
    for t, x in enumerate(X):
        for i, row in smoother.step(x):
            assert np.max(np.abs(row - twin.predict_proba(X[: t + 1])[i])) <= 1e-8


def test_flush_starts_a_new_stretch_and_reset_drops_what_was_owed() -> None:
    rng = np.random.default_rng(4)
    model = random_model(rng, 3, 2)
    X = model.sample(12, rng=5)[0]
    smoother = FixedLagSmoother(model, 2)
    for x in X[:7]:
        smoother.step(x)
    assert [i for i, _ in smoother.flush()] == [5, 6]
    assert smoother.steps == 0
    for x in X[7:9]:
        smoother.step(x)
    smoother.reset()
    assert smoother.flush() == []
    out = [smoother.step(x) for x in X[:3]]
    assert out[:2] == [[], []]
    np.testing.assert_allclose(out[2][0][1], model.predict_proba(X[:3])[0], rtol=0, atol=ATOL)


def test_a_known_state_the_model_rules_out_is_still_one_hot() -> None:
    model = GaussianHMM.from_params([1.0, 0.0], [[1.0, 0.0], [0.0, 1.0]],
                                    [[-50.0], [-70.0]], [[3.0], [3.0]])
    X = np.array([[-50.0], [-52.0], [-70.0], [-68.0]])
    smoother = FixedLagSmoother(model, 1)
    out = [smoother.step(X[0]), smoother.step(X[1], known_state=1), smoother.step(X[2]),
           smoother.step(X[3])]
    rows = dict(pair for step in out for pair in step) | dict(smoother.flush())
    np.testing.assert_array_equal(rows[0], [1.0, 0.0])  # the impossible future is left out
    np.testing.assert_array_equal(rows[1], [0.0, 1.0])
    np.testing.assert_allclose(rows[2], [0.0, 1.0])
    np.testing.assert_allclose(rows[3], [0.0, 1.0])
    filt = ForwardFilter(model)
    filt.step(X[0])
    assert filt.step(X[1], known_state=1) == (1, 1.0)


def test_the_stretch_is_let_go_once_every_modelled_ap_has_heard() -> None:
    rng = np.random.default_rng(6)
    model = random_model(rng, 3, 3)
    model = model.with_params(hearprob=rng.uniform(0.1, 0.9, (3, 3)))
    means = model.means_.copy()
    means[:, 2] = np.nan  # unmodelled: never awaited
    model.means_ = means
    smoother = FixedLagSmoother(model, 2)
    X = model.sample(40, rng=7)[0]
    X[:10, 1] = np.nan
    X[:, 2] = np.nan
    X[0, 0] = X[10, 1] = -60.0  # every modelled AP has heard at step 10
    for t, x in enumerate(X):
        smoother.step(x)
        assert (smoother._filter._stretch is None) == (t >= 10)
    assert smoother.steps == 40
    np.testing.assert_allclose(np.array([r for _, r in smoother.flush()]),
                               model.predict_proba(X)[-2:], rtol=0, atol=ATOL)


@pytest.mark.parametrize("lag", [-1, 1.5, True, "2"])
def test_bad_lag_is_refused(lag: object) -> None:
    model = random_model(np.random.default_rng(0), 3, 2)
    with pytest.raises(GreenlocError, match="lag_windows must be an integer >= 0"):
        FixedLagSmoother(model, lag)  # type: ignore[arg-type]


@pytest.mark.parametrize("known", [-1, 3, 1.0])
def test_bad_known_state_is_refused(known: object) -> None:
    model = random_model(np.random.default_rng(0), 3, 2)
    for target in (FixedLagSmoother(model, 1), ForwardFilter(model)):
        with pytest.raises(GreenlocError, match=r"known_state must be a state index in 0\.\.2"):
            target.step(np.zeros(2), known_state=known)  # type: ignore[arg-type]


def test_far_readings_match_the_batch_posterior_scaled_and_in_logs() -> None:
    dense = GaussianHMM.from_params([0.5, 0.5], [[0.9, 0.1], [0.2, 0.8]],
                                    [[-50.0, -80.0], [-80.0, -50.0]], [[1.0, 1.0], [1.0, 1.0]])
    X = np.array([[-50.0, -80.0], [400.0, -400.0], [-80.0, -50.0], [-50.0, -80.0]])
    for lag in range(4):
        smoother = FixedLagSmoother(dense, lag)
        for t, x in enumerate(X):
            for i, row in smoother.step(x):
                np.testing.assert_allclose(row, dense.predict_proba(X[: t + 1])[i], atol=ATOL)
    # identity transitions: the first step leaves the third state e^-696 and the second
    # rules out the other two, so the scaled pass finds too little mass; in logs it
    # finds the third state
    stay = GaussianHMM.from_params(np.full(3, 1 / 3), np.eye(3), [[-60.0], [-61.0], [-20.0]],
                                   np.ones((3, 1)))
    X = np.array([[-57.4], [-20.0], [-20.0]])
    smoother = FixedLagSmoother(stay, 1)
    assert smoother.step(X[0]) == []
    [(i, row)] = smoother.step(X[1])
    assert smoother._scaled_pass() is None
    np.testing.assert_allclose(row, stay.predict_proba(X[:2])[0], rtol=0, atol=ATOL)
    assert row[2] == pytest.approx(1.0)  # the filtered estimate was the first state
    rows = dict(smoother.step(X[2]) + smoother.flush())
    for i in (1, 2):
        np.testing.assert_allclose(rows[i], stay.predict_proba(X)[i], rtol=0, atol=ATOL)
