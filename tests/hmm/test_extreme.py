"""Extreme inputs never give NaN or inf, and the answers stay exact where they can be checked."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc import GaussianHMM

from .test_reference import reference_for


def _line(n: int, stds: float, n_aps: int = 4) -> GaussianHMM:
    """n rooms in a line (moves to neighbours only), APs spread along it."""
    trans = np.zeros((n, n))
    for i in range(n):
        nbrs = [j for j in (i - 1, i, i + 1) if 0 <= j < n]
        trans[i, nbrs] = 1.0 / len(nbrs)
    pos = np.linspace(0.0, 1.0, n)
    aps = np.linspace(0.0, 1.0, n_aps)
    means = -40.0 - 50.0 * np.abs(pos[:, None] - aps[None, :])
    return GaussianHMM.from_params(np.full(n, 1.0 / n), trans, means, np.full((n, n_aps), stds))


def _dense(model: GaussianHMM) -> GaussianHMM:
    n = model.n_states
    trans = 0.9 * model.transmat_ + 0.1 / n
    return GaussianHMM.from_params(model.startprob_, trans, model.means_, model.stds_)


def _check_finite(model: GaussianHMM, X: np.ndarray, ev: np.ndarray | None = None) -> None:
    post = model.predict_proba(X, ev)
    assert np.all(np.isfinite(post)) and post.min() >= 0.0
    np.testing.assert_allclose(post.sum(axis=-1), 1.0, rtol=0, atol=1e-9)
    score = np.asarray(model.score(X, ev))
    assert np.all(np.isfinite(score))
    loglik, post2 = model.score_samples(X, ev)
    np.testing.assert_allclose(loglik, score, rtol=1e-12)
    np.testing.assert_array_equal(post2, post)
    logprob, path = model.decode(X, ev)
    assert np.all(np.isfinite(logprob))
    assert path.min() >= 0 and path.max() < model.n_states
    assert np.all(np.asarray(logprob) <= score + 1e-9 * np.abs(score))  # best path <= all paths
    logb = model.emission_loglik(X, ev)
    assert not np.isnan(logb).any() and not np.isposinf(logb).any()


@pytest.mark.parametrize("rss", [-110.0, -20.0])
@pytest.mark.parametrize("make", [_line, lambda n, s: _dense(_line(n, s))], ids=["sparse", "dense"])
def test_rss_far_outside_the_model_with_tiny_stds(rss: float, make) -> None:  # type: ignore[no-untyped-def]
    model = make(9, 1e-3)
    rng = np.random.default_rng(0)
    X = np.full((200, 4), rss)
    X[rng.random((200, 4)) < 0.2] = np.nan
    _check_finite(model, X)
    # evidence pinning rooms at both ends, far from what the RSS says, reachable in time
    ev = np.zeros((200, 9))
    for t, room in ((20, 0), (60, 8), (100, 0), (199, 8)):
        ev[t] = -np.inf
        ev[t, room] = 0.0
    _check_finite(model, X, ev)
    post = model.predict_proba(X, ev)
    assert post[60, 8] == 1.0 and post[100, 0] == 1.0


def test_mixed_extremes_in_a_batch() -> None:
    model = _line(9, 1e-3)
    rng = np.random.default_rng(1)
    X = rng.choice([-110.0, -20.0, -65.0, np.nan], size=(5, 300, 4))
    ev = np.where(rng.random((5, 300, 9)) < 0.05, rng.uniform(-50, 50, (5, 300, 9)), 0.0)
    _check_finite(model, X, ev)
    _check_finite(_dense(model), X, ev)


def test_long_sequence_with_sparse_transitions_and_pins() -> None:
    model = _line(9, 1e-3)
    rng = np.random.default_rng(2)
    n_steps = 20_000
    X = np.where(rng.random((n_steps, 4)) < 0.5, -110.0, -20.0)
    X[rng.random((n_steps, 4)) < 0.1] = np.nan
    ev = np.zeros((n_steps, 9))
    for t in range(500, n_steps, 1000):  # alternate ends, far apart in time: reachable
        room = 0 if (t // 1000) % 2 else 8
        ev[t] = -np.inf
        ev[t, room] = 0.0
    _check_finite(model, X, ev)
    post = model.predict_proba(X, ev)
    assert post[1500, 0] == 1.0 and post[2500, 8] == 1.0


def test_peaked_emissions_do_not_hide_a_possible_route() -> None:
    """Regression: with scaled probabilities the route 0 -> 1 -> 2 underflowed to zero and a
    possible pin was reported impossible. The exact answer is known."""
    trans = np.array([[0.5, 0.5, 0.0], [0.25, 0.5, 0.25], [0.0, 0.5, 0.5]])
    model = GaussianHMM.from_params(np.full(3, 1 / 3), trans, [[-40.0], [-60.0], [-80.0]],
                                    [[0.3], [0.3], [0.3]])
    X = np.full((6, 1), -40.0)
    ev = np.zeros((6, 3))
    ev[5] = [-np.inf, -np.inf, 0.0]
    post = model.predict_proba(X, ev)
    expected = np.array([[1.0, 0.0, 0.0]] * 4 + [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(post, expected, rtol=0, atol=1e-300)
    ref = reference_for(model, X, ev)
    assert model.score(X, ev) == pytest.approx(ref.loglik, rel=1e-12)
    assert model.decode(X, ev)[0] == pytest.approx(ref.best_logprob, rel=1e-12)
    np.testing.assert_array_equal(model.decode(X, ev)[1], [0, 0, 0, 0, 1, 2])


def test_tiny_but_positive_transitions() -> None:
    """Entries of 1e-300 are neither zero nor dense: the answers still match enumeration."""
    trans = np.array([[1.0 - 1e-300, 1e-300, 0.0], [0.3, 0.4, 0.3], [1e-300, 0.5, 0.5]])
    trans[0, 0] = 1.0
    model = GaussianHMM.from_params([0.98, 0.01, 0.01], trans, [[-40.0], [-60.0], [-80.0]],
                                    [[0.5], [0.5], [0.5]])
    X = np.array([[-40.0], [-40.0], [-80.0], [-80.0]])
    ref = reference_for(model, X)
    np.testing.assert_allclose(model.predict_proba(X), ref.posteriors, rtol=0, atol=1e-12)
    assert model.score(X) == pytest.approx(ref.loglik, rel=1e-12)


def _guarded(model: GaussianHMM, X: np.ndarray, ev: np.ndarray | None = None
             ) -> tuple[int, np.ndarray]:
    """The guarded scaled pass alone: its status and posteriors."""
    from greenloc.hmm import _kernels

    logb = np.ascontiguousarray(model.emission_loglik(X, ev))
    n_steps, n = logb.shape
    post, sb = np.empty((n_steps, n)), np.empty((n_steps, n))
    _, status, _ = _kernels._fb_guarded_one(
        logb, model.startprob_, model.transmat_, np.ascontiguousarray(model.transmat_.T), post,
        sb, np.empty(n_steps), np.empty(n), np.empty(n), np.empty(n))
    return int(status), post


def test_the_guarded_pass_runs_on_sparse_models_and_gives_up_where_it_must() -> None:
    from greenloc.hmm import _kernels

    model = _line(4, 4.0)
    X, _ = model.sample(8, rng=np.random.default_rng(3))
    status, post = _guarded(model, X)
    assert status == _kernels.STATUS_OK
    np.testing.assert_allclose(post, reference_for(model, X).posteriors, rtol=0, atol=1e-12)
    # the route 0 -> 1 -> 2 of the regression above underflows: the pass must give up
    trans = np.array([[0.5, 0.5, 0.0], [0.25, 0.5, 0.25], [0.0, 0.5, 0.5]])
    peaked = GaussianHMM.from_params(np.full(3, 1 / 3), trans, [[-40.0], [-60.0], [-80.0]],
                                     [[0.3], [0.3], [0.3]])
    ev = np.zeros((6, 3))
    ev[5] = [-np.inf, -np.inf, 0.0]
    assert _guarded(peaked, np.full((6, 1), -40.0), ev)[0] == _kernels._STATUS_REDO


def _log_space_posteriors(model: GaussianHMM, X: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """Forward-backward in log space with scipy, independent of the kernels (the
    emission term from scipy's normal log-density)."""
    from scipy.special import logsumexp
    from scipy.stats import norm

    heard = ~np.isnan(X)
    terms = norm.logpdf(X[:, None, :], model.means_[None], model.stds_[None])
    logb = np.where(heard[:, None, :], terms, 0.0).sum(axis=2) + ev
    with np.errstate(divide="ignore"):
        log_a, log_start = np.log(model.transmat_), np.log(model.startprob_)
    n_steps = X.shape[0]
    la = np.empty_like(logb)
    lb = np.zeros_like(logb)
    la[0] = log_start + logb[0]
    for t in range(1, n_steps):
        la[t] = logsumexp(la[t - 1][:, None] + log_a, axis=0) + logb[t]
    for t in range(n_steps - 2, -1, -1):
        lb[t] = logsumexp(log_a + (logb[t + 1] + lb[t + 1])[None, :], axis=1)
    g = la + lb
    g -= g.max(axis=1, keepdims=True)
    p = np.exp(g)
    return np.asarray(p / p.sum(axis=1, keepdims=True))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 12), n_steps=st.integers(1, 300),
       log_std=st.floats(-2.0, 1.0), pins=st.integers(0, 4))
def test_sparse_models_with_peaked_emissions_match_log_space(seed: int, n: int, n_steps: int,
                                                             log_std: float,
                                                             pins: int) -> None:
    """Whichever scheme the engine takes on a sparse model (the guarded scaled pass or
    the log scheme it gives up to), the posteriors are those of log space."""
    rng = np.random.default_rng(seed)
    trans = rng.random((n, n)) * (rng.random((n, n)) < 0.4)
    trans[np.arange(n), np.arange(n)] += 0.2
    trans /= trans.sum(axis=1, keepdims=True)
    n_aps = 3
    model = GaussianHMM.from_params(np.full(n, 1.0 / n), trans,
                                    rng.normal(-65.0, 15.0, (n, n_aps)),
                                    np.full((n, n_aps), 10.0**log_std))
    X, states = model.sample(n_steps, rng=rng)
    X[rng.random(X.shape) < 0.2] = np.nan
    ev = np.zeros((n_steps, n))
    for t in rng.choice(n_steps, size=min(pins, n_steps), replace=False):
        ev[t] = -np.inf
        ev[t, states[t]] = 0.0  # a true label: always possible
    np.testing.assert_allclose(model.predict_proba(X, ev), _log_space_posteriors(model, X, ev),
                               rtol=0, atol=1e-9)
