"""Supervised fit: recovers known parameters; -1 labels, unheard APs, pooled defaults, errors."""

from __future__ import annotations

import numpy as np
import pytest

from greenloc import GaussianHMM, GreenlocError

Z = 5.0  # tolerances are Z standard errors: a false failure has probability < 1e-5 per entry

TRUE_START = np.array([0.5, 0.3, 0.2])
TRUE_TRANS = np.array([[0.80, 0.15, 0.05], [0.10, 0.70, 0.20], [0.25, 0.25, 0.50]])
TRUE_MEANS = np.array([[-45.0, -70.0, -80.0], [-60.0, -55.0, -75.0], [-75.0, -65.0, -50.0]])
TRUE_STDS = np.array([[3.0, 5.0, 4.0], [4.0, 3.5, 6.0], [5.0, 4.0, 3.0]])


def _truth() -> GaussianHMM:
    return GaussianHMM.from_params(TRUE_START, TRUE_TRANS, TRUE_MEANS, TRUE_STDS)


def _sample(n_seq: int, n_steps: int, seed: int, dropout: float = 0.3
            ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    truth = _truth()
    rng = np.random.default_rng(seed)
    seqs, labs = [], []
    for i in range(n_seq):
        X, s = truth.sample(n_steps, rng=seed * 100_003 + i)
        X[rng.random(X.shape) < dropout] = np.nan  # missing at random: no bias
        seqs.append(X)
        labs.append(s)
    return seqs, labs


@pytest.fixture(scope="module")
def big_sample() -> tuple[list[np.ndarray], list[np.ndarray]]:
    return _sample(4000, 50, seed=1)  # 200 000 steps, 4000 starts


def _check_emissions(model: GaussianHMM, seqs: list[np.ndarray], labs: list[np.ndarray]) -> None:
    X = np.concatenate(seqs)
    s = np.concatenate(labs)
    for j in range(3):
        for k in range(3):
            n = np.count_nonzero((s == j) & ~np.isnan(X[:, k]))
            sigma = TRUE_STDS[j, k]
            # sample mean: SE sigma / sqrt(n); sample std: SE ~ sigma / sqrt(2 n), bias O(sigma / n)
            assert abs(model.means_[j, k] - TRUE_MEANS[j, k]) <= Z * sigma / np.sqrt(n)
            assert abs(model.stds_[j, k] - sigma) <= Z * sigma / np.sqrt(2 * n) + sigma / n


def _check_transitions(model: GaussianHMM, labs: list[np.ndarray], smoothing: float) -> None:
    from_counts = np.zeros(3)
    for lab in labs:
        prev, nxt = lab[:-1], lab[1:]
        ok = (prev >= 0) & (nxt >= 0)
        from_counts += np.bincount(prev[ok], minlength=3)
    for i in range(3):
        for j in range(3):
            p = TRUE_TRANS[i, j]
            n = from_counts[i]
            # binomial SE, plus the bias of the pseudo-counts (at most 3 * smoothing / n)
            tol = Z * np.sqrt(p * (1 - p) / n) + 3 * smoothing / n
            assert abs(model.transmat_[i, j] - p) <= tol


def test_fit_recovers_known_parameters(big_sample) -> None:  # type: ignore[no-untyped-def]
    seqs, labs = big_sample
    model = GaussianHMM().fit(seqs, labs)
    assert model.n_states == 3 and model.n_aps == 3
    _check_emissions(model, seqs, labs)
    _check_transitions(model, labs, smoothing=1.0)
    n = len(seqs)
    for j in range(3):
        p = TRUE_START[j]
        assert abs(model.startprob_[j] - p) <= Z * np.sqrt(p * (1 - p) / n) + 3.0 / n
    np.testing.assert_allclose(model.transmat_.sum(axis=1), 1.0, atol=1e-12)
    assert model.startprob_.sum() == pytest.approx(1.0, abs=1e-12)
    # and it localises about as well as the true model on fresh data
    X, states = _truth().sample(3000, rng=99)
    acc_fit = np.mean(model.predict(X) == states)
    acc_true = np.mean(_truth().predict(X) == states)
    assert acc_fit >= acc_true - 0.01


def test_fit_with_unlabelled_steps(big_sample) -> None:  # type: ignore[no-untyped-def]
    seqs, labs = big_sample
    rng = np.random.default_rng(2)
    masked = [np.where(rng.random(lab.shape) < 0.3, -1, lab) for lab in labs]
    model = GaussianHMM().fit(seqs, masked)
    _check_emissions(model, seqs, masked)
    _check_transitions(model, masked, smoothing=1.0)


def test_unlabelled_steps_by_hand() -> None:
    """-1 steps add no reading and break the chain; the start is the first labelled step."""
    a = np.array([[-50.0], [-52.0], [-54.0], [-70.0], [-99.0], [-71.0], [-72.0]])
    la = np.array([0, 0, 0, 1, -1, 1, 1])
    b = np.array([[-30.0], [-51.0]])
    lb = np.array([-1, 0])
    model = GaussianHMM(min_std_db=0.1, smoothing=0.5).fit([a, b], [la, lb])
    r0 = np.array([-50.0, -52.0, -54.0, -51.0])
    r1 = np.array([-70.0, -71.0, -72.0])
    np.testing.assert_allclose(model.means_[:, 0], [r0.mean(), r1.mean()], rtol=1e-14)
    np.testing.assert_allclose(model.stds_[:, 0], [r0.std(), r1.std()], rtol=1e-12)
    # pairs (0,0) (0,0) (0,1) (1,1); (1,-1) (-1,1) (-1,0) are skipped; + 0.5 each
    np.testing.assert_allclose(model.transmat_, [[2.5 / 4, 1.5 / 4], [0.5 / 2, 1.5 / 2]],
                               rtol=1e-14)
    np.testing.assert_allclose(model.startprob_, [2.5 / 3, 0.5 / 3], rtol=1e-14)


def test_min_std_floor_and_smoothing_zero() -> None:
    X = np.array([[-50.0], [-50.2], [-60.0], [-60.0], [-60.0]])
    lab = np.array([0, 0, 1, 1, 1])
    model = GaussianHMM(min_std_db=1.5, smoothing=0.0).fit(X, lab)
    np.testing.assert_array_equal(model.stds_, [[1.5], [1.5]])
    np.testing.assert_allclose(model.means_[:, 0], [-50.1, -60.0], rtol=1e-14)
    # without smoothing: counts only (state 0 -> 0 once, -> 1 once; 1 -> 1 twice)
    np.testing.assert_allclose(model.transmat_, [[0.5, 0.5], [0.0, 1.0]], rtol=1e-14)
    assert model.startprob_[0] == pytest.approx(1.0, abs=1e-11)


def test_fit_smoothing_argument() -> None:
    X = np.array([[-50.0], [-50.2], [-60.0], [-60.0], [-60.0]])
    lab = np.array([0, 0, 1, 1, 1])
    model = GaussianHMM(smoothing=5.0).fit(X, lab, smoothing=1.0)
    # counts [[1, 1], [0, 2]] plus one pseudo-count per move
    np.testing.assert_allclose(model.transmat_, [[0.5, 0.5], [0.25, 0.75]], rtol=1e-14)
    assert model.smoothing == 1.0
    with pytest.raises(GreenlocError, match="smoothing must be >= 0"):
        GaussianHMM().fit(X, lab, smoothing=-1.0)


def test_ap_never_heard_gets_a_nan_column(big_sample) -> None:  # type: ignore[no-untyped-def]
    seqs, labs = big_sample
    seqs, labs = seqs[:200], labs[:200]
    deaf = [np.column_stack([X[:, :2], np.full(X.shape[0], np.nan), X[:, 2:]]) for X in seqs]
    model = GaussianHMM(min_std_db=1.25).fit(deaf, labs)
    assert np.isnan(model.means_[:, 2]).all()
    np.testing.assert_array_equal(model.stds_[:, 2], 1.25)
    without = GaussianHMM(min_std_db=1.25).fit(seqs, labs)
    np.testing.assert_array_equal(model.means_[:, [0, 1, 3]], without.means_)
    np.testing.assert_array_equal(model.stds_[:, [0, 1, 3]], without.stds_)
    # a later reading from that AP is left out, as if missing
    X = seqs[0].copy()
    Xd = np.column_stack([X[:, :2], np.full(X.shape[0], -40.0), X[:, 2:]])
    np.testing.assert_allclose(model.predict_proba(Xd), without.predict_proba(X), atol=1e-14)


def test_rare_state_ap_pairs_get_the_pooled_gaussian() -> None:
    rng = np.random.default_rng(3)
    n = 300
    lab = rng.integers(0, 3, n)
    X = np.column_stack([np.array([-50.0, -60.0, -70.0])[lab] + rng.normal(0, 2, n),
                         np.array([-80.0, -55.0, -65.0])[lab] + rng.normal(0, 3, n)])
    X[(lab == 2), 1] = np.nan
    X[np.flatnonzero(lab == 2)[0], 1] = -66.0  # state 2 hears AP 1 exactly once
    X[lab == 1, 0] = np.nan  # state 1 never hears AP 0
    model = GaussianHMM(min_samples=2).fit(X, lab)
    heard1 = X[:, 1][~np.isnan(X[:, 1])]
    heard0 = X[:, 0][~np.isnan(X[:, 0])]
    assert model.means_[2, 1] == pytest.approx(heard1.mean(), rel=1e-13)
    assert model.stds_[2, 1] == pytest.approx(heard1.std(), rel=1e-10)
    assert model.means_[1, 0] == pytest.approx(heard0.mean(), rel=1e-13)
    assert model.stds_[1, 0] == pytest.approx(heard0.std(), rel=1e-10)
    # the others keep their own Gaussian
    own = X[(lab == 0), 1]
    assert model.means_[0, 1] == pytest.approx(own.mean(), rel=1e-13)
    # with min_samples=1 the single reading is the state's own (std floored)
    one = GaussianHMM(min_samples=1, min_std_db=1.0).fit(X, lab)
    assert one.means_[2, 1] == -66.0 and one.stds_[2, 1] == 1.0
    # states 1 and 2 both use the pooled Gaussian for AP 1? No: only state 2 (state 1
    # heard it often); give state 1 too few readings and AP 1 cannot tell them apart
    X2 = X.copy()
    X2[lab == 1, 1] = np.nan
    both = GaussianHMM(min_samples=2).fit(X2, lab)
    assert both.means_[1, 1] == both.means_[2, 1] and both.stds_[1, 1] == both.stds_[2, 1]
    ll = both.emission_loglik(np.array([[np.nan, -20.0], [np.nan, -70.0]]))
    np.testing.assert_array_equal(ll[:, 1], ll[:, 2])


def test_unseen_states_get_defaults() -> None:
    X = np.array([[-50.0], [-51.0], [-60.0], [-61.0]])
    lab = np.array([0, 0, 1, 1])
    model = GaussianHMM().fit(X, lab, n_states=4)
    assert model.n_states == 4
    pooled = X[:, 0]
    np.testing.assert_allclose(model.means_[2:, 0], pooled.mean(), rtol=1e-14)
    np.testing.assert_allclose(model.transmat_[2:], 0.25, rtol=1e-14)  # smoothing only
    stay = GaussianHMM(smoothing=0.0).fit(X, lab, n_states=3)
    np.testing.assert_array_equal(stay.transmat_[2], [0.0, 0.0, 1.0])  # no data: stay put


FIT_ERRORS = {
    "counts differ": (lambda: ([np.zeros((3, 2))] * 2, [np.zeros(3, int)]),
                      "2 sequences but 1 label arrays"),
    "lengths differ": (lambda: ([np.zeros((3, 2))], [np.zeros(4, int)]),
                       r"RSS must be \(T, M\) and labels \(T,\)"),
    "labels 2-D": (lambda: ([np.zeros((3, 2))], [np.zeros((3, 1), int)]), "labels"),
    "float labels": (lambda: ([np.zeros((3, 2))], [np.array([0.0, 1.0, 1.0])]),
                     "labels must be integers"),
    "no labelled step": (lambda: ([np.zeros((3, 2))], [np.full(3, -1)]), "no labelled step"),
    "label below -1": (lambda: ([np.zeros((3, 2))], [np.array([0, -2, 1])]),
                       "labels must be >= 0, or -1"),
    "inf in RSS": (lambda: ([np.array([[-50.0, np.inf]])], [np.array([0])]), "RSS holds inf"),
    "AP counts differ": (lambda: ([np.zeros((3, 2)), np.zeros((3, 3))], [np.zeros(3, int)] * 2),
                         "sequence 1 has 3 APs, sequence 0 has 2"),
    "no sequence": (lambda: ([], []), "at least one sequence"),
}


@pytest.mark.parametrize("case", list(FIT_ERRORS))
def test_fit_errors(case: str) -> None:
    make, message = FIT_ERRORS[case]
    seqs, labs = make()
    with pytest.raises(GreenlocError, match=message):
        GaussianHMM().fit(seqs, labs)


def test_fit_n_states_too_small() -> None:
    with pytest.raises(GreenlocError, match="n_states=2 is too small"):
        GaussianHMM().fit(np.zeros((3, 1)), np.array([0, 1, 2]), n_states=2)


def test_fit_single_array_and_copy() -> None:
    X, s = _truth().sample(500, rng=4)
    model = GaussianHMM().fit(X, s)
    assert model.n_states == 3
    twin = model.copy()
    twin.means_ = twin.means_ + 1.0
    assert model.means_[0, 0] != twin.means_[0, 0]
    with pytest.raises(ValueError, match="read-only"):  # no edit in place
        twin.means_[0, 0] += 1.0
    assert repr(model) == "GaussianHMM(n_states=3, n_aps=3)"
