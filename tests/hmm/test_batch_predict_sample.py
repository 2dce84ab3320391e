"""Batches equal per-sequence results; predict's two algorithms; sampling."""

from __future__ import annotations

import numpy as np
import pytest

from greenloc import GaussianHMM, GreenlocError

from .test_reference import random_model


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
def test_batch_equals_per_sequence(sparse: bool) -> None:
    rng = np.random.default_rng(0)
    model = random_model(rng, 7, 4, sparse=sparse)
    X = np.stack([model.sample(80, rng=10 + i)[0] for i in range(6)])
    X[rng.random(X.shape) < 0.2] = np.nan
    states = np.stack([model.sample(80, rng=10 + i)[1] for i in range(6)])
    ev = np.where(rng.random((6, 80, 7)) < 0.1, rng.uniform(-4, 4, (6, 80, 7)), 0.0)
    ev[np.arange(6), 40] = -np.inf  # pin step 40 of each sequence to its true state
    ev[np.arange(6), 40, states[:, 40]] = 0.0
    for evidence in (None, ev):
        post = model.predict_proba(X, evidence)
        score = model.score(X, evidence)
        loglik, post_s = model.score_samples(X, evidence)
        logprob, paths = model.decode(X, evidence)
        logb = model.emission_loglik(X, evidence)
        assert post.shape == (6, 80, 7) and paths.shape == (6, 80) and logb.shape == (6, 80, 7)
        for b in range(6):
            e_b = None if evidence is None else evidence[b]
            np.testing.assert_allclose(post[b], model.predict_proba(X[b], e_b), rtol=0,
                                       atol=1e-12)
            np.testing.assert_allclose(score[b], model.score(X[b], e_b), rtol=1e-12)  # type: ignore[index]
            ll_b, post_b = model.score_samples(X[b], e_b)
            np.testing.assert_allclose(loglik[b], ll_b, rtol=1e-12)  # type: ignore[index]
            np.testing.assert_allclose(post_s[b], post_b, rtol=0, atol=1e-12)
            lp_b, path_b = model.decode(X[b], e_b)
            np.testing.assert_allclose(logprob[b], lp_b, rtol=1e-12)  # type: ignore[index]
            np.testing.assert_array_equal(paths[b], path_b)
            np.testing.assert_allclose(logb[b], model.emission_loglik(X[b], e_b), rtol=0,
                                       atol=1e-12)
        # a batch of one equals the single sequence, with the batch axis kept
        one = model.predict_proba(X[:1], None if evidence is None else evidence[:1])
        assert one.shape == (1, 80, 7)
        np.testing.assert_allclose(one[0], post[0], rtol=0, atol=1e-12)


def test_single_sequence_returns_floats_and_2d() -> None:
    model = random_model(np.random.default_rng(1), 3, 2)
    X = model.sample(10, rng=0)[0]
    assert isinstance(model.score(X), float)
    lp, path = model.decode(X)
    assert isinstance(lp, float) and path.shape == (10,)
    assert model.predict_proba(X).shape == (10, 3)
    assert model.predict_proba(X.tolist()).shape == (10, 3)  # nested lists accepted


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
def test_predict_map_and_viterbi(sparse: bool) -> None:
    model = random_model(np.random.default_rng(2), 6, 3, sparse=sparse)
    X = np.stack([model.sample(120, rng=i)[0] for i in range(3)])
    post = model.predict_proba(X)
    np.testing.assert_array_equal(model.predict(X), post.argmax(axis=-1))
    np.testing.assert_array_equal(model.predict(X, algorithm="map"), post.argmax(axis=-1))
    np.testing.assert_array_equal(model.predict(X, algorithm="viterbi"), model.decode(X)[1])
    np.testing.assert_array_equal(model.predict(X[0], "viterbi"), model.decode(X[0])[1])
    assert model.predict(X).dtype == np.int64
    with pytest.raises(GreenlocError, match="algorithm must be 'map' or 'viterbi'"):
        model.predict(X, algorithm="forward")  # type: ignore[arg-type]


def test_map_and_viterbi_can_differ() -> None:
    """Per-step argmax and best path answer different questions (hand-computed example)."""
    trans = np.zeros((7, 7))
    trans[0, [1, 2, 3]] = [0.40, 0.32, 0.28]
    trans[[2, 3], 4] = 1.0
    trans[1, [5, 6]] = 0.5
    trans[[4, 5, 6], [4, 5, 6]] = 1.0
    trans[0, 0] = 0.0
    model = GaussianHMM.from_params(np.eye(7)[0], trans, np.full((7, 1), -60.0),
                                    np.full((7, 1), 4.0))  # uninformative emissions
    X = np.full((3, 1), -60.0)
    np.testing.assert_allclose(model.predict_proba(X)[2], [0, 0, 0, 0, 0.6, 0.2, 0.2],
                               atol=1e-15)
    np.testing.assert_array_equal(model.predict(X, "map"), [0, 1, 4])  # not even a path
    np.testing.assert_array_equal(model.predict(X, "viterbi"), [0, 2, 4])  # P = 0.32


def test_sample_is_reproducible() -> None:
    model = random_model(np.random.default_rng(3), 5, 3)
    X1, s1 = model.sample(200, rng=42)
    X2, s2 = model.sample(200, rng=42)
    np.testing.assert_array_equal(X1, X2)
    np.testing.assert_array_equal(s1, s2)
    X3, s3 = model.sample(200, rng=np.random.default_rng(42))
    np.testing.assert_array_equal(s3, s1)
    np.testing.assert_array_equal(X3, X1)
    X4, s4 = model.sample(200, rng=43)
    assert not np.array_equal(s1, s4) and not np.array_equal(X1, X4)
    assert X1.shape == (200, 3) and s1.shape == (200,) and s1.dtype == np.int64
    with pytest.raises(GreenlocError, match="n_steps must be >= 1"):
        model.sample(0)


def test_sample_respects_zero_transitions_and_start() -> None:
    trans = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.5, 0.5, 0.0], [0.3, 0.0, 0.0, 0.7],
                      [0.0, 0.0, 0.0, 1.0]])
    trans[3] = [0.5, 0.0, 0.5, 0.0]
    model = GaussianHMM.from_params([0.0, 0.6, 0.0, 0.4], trans, np.full((4, 2), -60.0),
                                    np.full((4, 2), 3.0))
    starts = set()
    for seed in range(200):
        _, s = model.sample(60, rng=seed)
        starts.add(int(s[0]))
        assert np.all(trans[s[:-1], s[1:]] > 0), f"seed {seed} took a zero transition"
    assert starts == {1, 3}
    # the empirical transition frequencies follow transmat_ (Z = 5 binomial tolerance)
    _, s = model.sample(40_000, rng=7)
    counts = np.zeros((4, 4))
    np.add.at(counts, (s[:-1], s[1:]), 1.0)
    n = counts.sum(axis=1, keepdims=True)
    tol = 5 * np.sqrt(trans * (1 - trans) / n) + 1e-12
    assert np.all(np.abs(counts / n - trans) <= tol)


def test_sample_emissions_and_unmodelled_ap() -> None:
    means = np.array([[-50.0, np.nan], [-70.0, np.nan]])
    model = GaussianHMM.from_params([0.5, 0.5], [[0.9, 0.1], [0.1, 0.9]], means,
                                    [[2.0, 1.0], [4.0, 1.0]])
    X, s = model.sample(20_000, rng=5)
    assert np.isnan(X[:, 1]).all()  # an AP modelled nowhere is never heard
    for j, (mu, sd) in enumerate([(-50.0, 2.0), (-70.0, 4.0)]):
        x = X[s == j, 0]
        assert abs(x.mean() - mu) <= 5 * sd / np.sqrt(x.size)
        assert abs(x.std() - sd) <= 5 * sd / np.sqrt(2 * x.size) + sd / x.size


def test_a_batch_runs_serially_on_one_numba_thread() -> None:
    """A study's worker runs numba on one thread: a big batch then takes the serial
    kernel (a parallel region would cost its start and, cold, its compile)."""
    import numba

    from greenloc.hmm import _kernels

    threads = numba.get_num_threads()
    try:
        if threads > 1:
            assert _kernels.use_parallel(100, 100, 30)
        numba.set_num_threads(1)
        assert not _kernels.use_parallel(100, 100, 30)
    finally:
        numba.set_num_threads(threads)
    assert not _kernels.use_parallel(1, 10**6, 30)      # one sequence: serial
    assert not _kernels.use_parallel(2, 100, 10)        # too little work: serial
