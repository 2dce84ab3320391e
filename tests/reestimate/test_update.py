"""Tests of the weighted single-step re-estimation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc import GaussianHMM, GreenlocError
from greenloc.observations import NO_LABEL
from greenloc.reestimate import ReestimationConfig, one_hot, transition_counts, weighted_update


def _model() -> GaussianHMM:
    return GaussianHMM.from_params(
        [0.5, 0.5], [[0.9, 0.1], [0.2, 0.8]],
        [[-60.0, -70.0], [-80.0, -50.0]], [[3.0, 3.0], [3.0, 3.0]])


def test_hand_computed_blend() -> None:
    model = _model()
    x = np.array([[-62.0, -71.0], [-64.0, np.nan], [-80.0, -50.0]])
    new = weighted_update(model, x, labels=np.array([0, 0, 1]),
                          config=ReestimationConfig(transition_pseudocounts=0.0))
    w = 0.7
    # state 0, AP 0: samples -62, -64 -> m = -63, s2 = 1
    mu = (1 - w) * -60 + w * -63
    var = (1 - w) * (9 + 60**2) + w * (1 + 63**2) - mu**2
    assert new.means_[0, 0] == pytest.approx(mu, abs=1e-12)
    assert new.stds_[0, 0] == pytest.approx(np.sqrt(var), abs=1e-12)
    # state 0, AP 1: one sample -71 (NaN ignored), s2 = 0
    mu1 = (1 - w) * -70 + w * -71
    var1 = (1 - w) * (9 + 70**2) + w * (71**2) - mu1**2
    assert new.means_[0, 1] == pytest.approx(mu1, abs=1e-12)
    assert new.stds_[0, 1] == pytest.approx(np.sqrt(var1), abs=1e-12)
    # state 1: one sample exactly at the mean: variance shrinks to (1 - w) var, floored
    assert new.means_[1, 0] == pytest.approx(-80.0)
    assert new.stds_[1, 0] == pytest.approx(np.sqrt(0.3 * 9.0))
    # transitions: row 0 saw 0->0 and 0->1 once each; row 1 saw no labelled move from 1
    np.testing.assert_allclose(new.transmat_[0], 0.3 * np.array([0.9, 0.1]) + 0.7 * 0.5)
    np.testing.assert_allclose(new.transmat_[1], [0.2, 0.8])
    # the input model is left unchanged
    np.testing.assert_array_equal(model.means_, [[-60.0, -70.0], [-80.0, -50.0]])


def test_unlabelled_states_and_weight_extremes() -> None:
    model = _model()
    x = np.array([[-50.0, -60.0], [-52.0, -58.0]])
    labels = np.array([0, -1])
    same = weighted_update(model, x, labels=labels, config=ReestimationConfig(weight=0.0))
    np.testing.assert_allclose(same.means_, model.means_)
    np.testing.assert_allclose(same.stds_, model.stds_)
    full = weighted_update(model, x, labels=np.array([0, 0]),
                           config=ReestimationConfig(weight=1.0, var_floor_db2=1e-6))
    np.testing.assert_allclose(full.means_[0], [-51.0, -59.0])
    np.testing.assert_allclose(full.stds_[0], [1.0, 1.0])
    np.testing.assert_allclose(full.means_[1], model.means_[1])  # no sample for state 1


def test_variance_floor() -> None:
    model = _model()
    x = np.full((5, 2), -60.0)
    new = weighted_update(model, x, labels=np.zeros(5, dtype=np.int64),
                          config=ReestimationConfig(weight=1.0, var_floor_db2=2.0))
    np.testing.assert_allclose(new.stds_[0], np.sqrt(2.0))


def test_zero_transitions_stay_zero() -> None:
    model = GaussianHMM.from_params(
        [1 / 3] * 3, [[0.5, 0.5, 0.0], [0.25, 0.5, 0.25], [0.0, 0.5, 0.5]],
        np.zeros((3, 1)) - 60.0, np.ones((3, 1)))
    # a faulty label sequence claims the impossible move 0 -> 2
    new = weighted_update(model, np.full((3, 1), -60.0), labels=np.array([0, 2, 2]))
    assert new.transmat_[0, 2] == 0.0 and new.transmat_[2, 0] == 0.0
    np.testing.assert_allclose(new.transmat_.sum(axis=1), 1.0)
    off = weighted_update(model, np.full((3, 1), -60.0), labels=np.array([0, 2, 2]),
                          config=ReestimationConfig(keep_zero_transitions=False,
                                                    transition_pseudocounts=0.0))
    assert off.transmat_[0, 2] == pytest.approx(0.7)


def test_transition_pseudocounts_weigh_the_evidence() -> None:
    model = _model()
    # row 0 sees 4 moves 0 -> 1 and one 0 -> 0: counts / n = [0.2, 0.8], n = 5
    labels = np.array([0, 0, 1, 0, 1, 0, 1, 0, 1])
    x = np.full((labels.size, 2), -60.0)
    new = weighted_update(model, x, labels=labels,
                          config=ReestimationConfig(transition_pseudocounts=10.0))
    w0 = 0.7 * 5 / (5 + 10)
    np.testing.assert_allclose(new.transmat_[0], (1 - w0) * np.array([0.9, 0.1])
                               + w0 * np.array([0.2, 0.8]))
    # row 1 sees 3 moves 1 -> 0
    w1 = 0.7 * 3 / (3 + 10)
    np.testing.assert_allclose(new.transmat_[1], (1 - w1) * np.array([0.2, 0.8])
                               + w1 * np.array([1.0, 0.0]))
    with pytest.raises(GreenlocError, match="transition_pseudocounts"):
        ReestimationConfig(transition_pseudocounts=-1.0)


def test_soft_equals_hard_for_one_hot() -> None:
    model = _model()
    rng = np.random.default_rng(3)
    x = rng.normal(-65, 5, (20, 2))
    x[rng.random((20, 2)) < 0.2] = np.nan
    labels = rng.integers(-1, 2, 20)
    hard = weighted_update(model, x, labels=labels)
    soft = weighted_update(model, x, responsibilities=one_hot(labels, 2),
                           transition_labels=labels)
    np.testing.assert_allclose(soft.means_, hard.means_, atol=1e-12)
    np.testing.assert_allclose(soft.stds_, hard.stds_, atol=1e-12)
    np.testing.assert_allclose(soft.transmat_, hard.transmat_, atol=1e-12)


def test_soft_weights_matter() -> None:
    model = _model()
    x = np.array([[-40.0, -50.0], [-90.0, -50.0]])
    resp = np.array([[1.0, 0.0], [0.5, 0.5]])
    new = weighted_update(model, x, responsibilities=resp, config=ReestimationConfig(
        min_mass=0.5))
    m0 = (1.0 * -40 + 0.5 * -90) / 1.5
    assert new.means_[0, 0] == pytest.approx(0.3 * -60 + 0.7 * m0)
    assert new.means_[1, 0] == pytest.approx(0.3 * -80 + 0.7 * -90)
    # below min_mass a state is left alone
    strict = weighted_update(model, x, responsibilities=resp,
                             config=ReestimationConfig(min_mass=0.6))
    np.testing.assert_allclose(strict.means_[1], model.means_[1])


def test_new_ap_learned_without_bias() -> None:
    model = GaussianHMM.from_params(
        [0.5, 0.5], [[0.5, 0.5], [0.5, 0.5]], [[-60.0, np.nan], [-70.0, np.nan]],
        [[3.0, 1.0], [3.0, 1.0]])
    x = np.array([[-60.0, -55.0], [-61.0, -57.0], [-70.0, -80.0]])
    new = weighted_update(model, x, labels=np.array([0, 0, -1]))
    assert new.means_[0, 1] == pytest.approx(-56.0)   # learned from its samples
    assert new.means_[1, 1] == pytest.approx(np.mean([-55.0, -57.0, -80.0]))  # house-wide
    assert np.isfinite(new.means_).all()


def test_transition_counts() -> None:
    counts = transition_counts(np.array([0, 1, -1, 1, 1, 0]), 2)
    np.testing.assert_array_equal(counts, [[0, 1], [1, 1]])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0))
def test_update_keeps_a_valid_model(seed: int, weight: float) -> None:
    rng = np.random.default_rng(seed)
    n, m, t = 4, 3, 15
    a = rng.random((n, n)) * (rng.random((n, n)) < 0.7) + np.eye(n)
    model = GaussianHMM.from_params(np.full(n, 1 / n), a / a.sum(1, keepdims=True),
                                    rng.normal(-70, 10, (n, m)), rng.uniform(1, 6, (n, m)))
    x = np.round(rng.normal(-70, 15, (t, m)))
    x[rng.random((t, m)) < 0.3] = np.nan
    new = weighted_update(model, x, labels=rng.integers(-1, n, t),
                          config=ReestimationConfig(weight=weight))
    new.check()
    assert (new.stds_ >= 1.0 - 1e-12).all()
    assert ((new.transmat_ == 0) == (model.transmat_ == 0)).all()


def test_bad_input() -> None:
    model = _model()
    x = np.zeros((3, 2)) - 60
    with pytest.raises(GreenlocError, match="exactly one"):
        weighted_update(model, x)
    with pytest.raises(GreenlocError, match="labels must be in"):
        weighted_update(model, x, labels=np.array([0, 5, 0]))
    with pytest.raises(GreenlocError, match=r"rss_dbm must be \(T, 2\)"):
        weighted_update(model, np.zeros((3, 3)), labels=np.array([0, 0, 0]))
    with pytest.raises(GreenlocError, match="responsibilities must be"):
        weighted_update(model, x, responsibilities=np.ones((2, 2)))
    with pytest.raises(GreenlocError, match="oracle weight"):
        ReestimationConfig(weight=1.5)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.integers(1, 5), st.floats(0.0, 1.0), st.floats(0.1, 3.0),
       st.sampled_from([0.0, 2.0, 10.0]), st.integers(0, 2**32 - 1))
def test_the_compiled_pair_weights_are_the_papers_rule(n: int, m: int, weight: float,
                                                       min_mass: float, kappa: float,
                                                       seed: int) -> None:
    """The compiled weights: ``w n / (n + kappa)`` on the pairs with enough mass, the
    play's samples alone (1) for an AP the model leaves out without pseudo-counts."""
    from greenloc.reestimate.update import _pair_weights

    rng = np.random.default_rng(seed)
    mass = rng.choice([0.0, 0.5, 1.0, 2.0, 5.0], (n, m))
    means = rng.normal(-60.0, 5.0, (n, m))
    means[:, rng.random(m) < 0.3] = np.nan
    got, learn = _pair_weights(mass, means, min_mass, weight, kappa)
    update = mass >= min_mass
    known = ~np.isnan(means)
    w = weight * mass / (mass + kappa) if kappa > 0 else np.full_like(mass, weight)
    expected = np.where(update & known, w, 0.0)
    expected = np.where(update & ~known, w if kappa > 0 else 1.0, expected)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(learn, update & ~known)


def _numpy_blended_rows(transmat: np.ndarray, labels: np.ndarray,
                        cfg: ReestimationConfig) -> np.ndarray:
    """The paper's transition blend as numpy array expressions (what the compiled pass
    must give, bit for bit)."""
    from greenloc.hmm.em import transition_rows

    counts = transition_counts(labels, transmat.shape[0])
    if cfg.keep_zero_transitions:
        counts[transmat == 0.0] = 0.0
    moves = counts.sum(axis=1)
    share = np.divide(cfg.weight * moves, moves + cfg.transition_pseudocounts,
                      out=np.zeros_like(moves), where=moves > 0)
    return transition_rows(counts, (1 - share)[:, None] * transmat, blend=share)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), steps=st.integers(1, 80),
       weight=st.floats(0.01, 1.0), kappa=st.sampled_from([0.0, 0.5, 10.0, 1e3]),
       keep_zero=st.booleans())
def test_the_transition_blend_is_numpys_bit_for_bit(seed: int, n: int, steps: int,
                                                    weight: float, kappa: float,
                                                    keep_zero: bool) -> None:
    rng = np.random.default_rng(seed)
    transmat = rng.random((n, n)) * (rng.random((n, n)) < 0.6)
    transmat[np.arange(n), np.arange(n)] += 0.1
    transmat /= transmat.sum(axis=1, keepdims=True)
    labels = np.where(rng.random(steps) < 0.7, rng.integers(0, n, steps), NO_LABEL)
    cfg = ReestimationConfig(weight=weight, transition_pseudocounts=kappa,
                             keep_zero_transitions=keep_zero)
    model = GaussianHMM.from_params(np.full(n, 1 / n), transmat, np.full((n, 1), -60.0),
                                    np.full((n, 1), 4.0))
    got = weighted_update(model, np.full((steps, 1), -61.0), labels=labels, config=cfg)
    want = _numpy_blended_rows(transmat, labels, cfg)
    assert got.transmat_.tobytes() == want.tobytes()


def test_one_hot_is_numpys_table_and_refuses_labels_that_are_not_integers() -> None:
    labels = np.array([2, NO_LABEL, 0, 2, 1], dtype=np.int32)
    want = np.zeros((5, 3))
    ok = labels != NO_LABEL
    want[np.flatnonzero(ok), labels[ok]] = 1.0
    assert one_hot(labels, 3).tobytes() == want.tobytes()
    with pytest.raises(GreenlocError, match="labels must be integers"):
        one_hot(np.array([0.0, 1.0]), 2)
