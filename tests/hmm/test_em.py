"""Property tests of the re-estimation seam (greenloc.hmm.em): the M-step's estimators
reproduce the formulas they replaced bit for bit, weights of one are the fit from
labels, zero weights leave the model, and the E-step weighs only the windows an
oracle speaks about."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import (
    e_step,
    fitted_gaussians,
    gaussian_update,
    start_probabilities,
    transition_rows,
)
from greenloc.hmm.stats import (
    NO_LABEL,
    GaussianStats,
    SufficientStats,
    one_hot,
    transition_counts,
)

FLOATS = st.floats(-100.0, -20.0, allow_nan=False)
SIZES = st.integers(1, 5)


@st.composite
def labelled(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, int]:
    """RSS (T, M) with NaN, labels (T,) with NO_LABEL, and the number of states."""
    n, m, t = draw(SIZES), draw(SIZES), draw(st.integers(2, 40))
    x = draw(arrays(np.float64, (t, m), elements=FLOATS))
    lost = draw(arrays(np.bool_, (t, m)))
    x[lost] = np.nan
    labels = draw(arrays(np.int64, (t,), elements=st.integers(NO_LABEL, n - 1)))
    return x, labels, n


@st.composite
def stochastic(draw: st.DrawFn, n: int) -> np.ndarray:
    rows = draw(arrays(np.float64, (n, n), elements=st.floats(0.0, 1.0)))
    rows[np.arange(n), np.arange(n)] += 0.1
    return rows / rows.sum(axis=1, keepdims=True)


def _old_fit_transitions(counts: np.ndarray, smoothing: float) -> np.ndarray:
    """GaussianHMM.fit's transitions before the seam."""
    n = counts.shape[0]
    counts = counts + smoothing
    rows = counts.sum(axis=1, keepdims=True)
    empty = rows[:, 0] == 0
    counts[empty] = np.eye(n)[empty]
    return counts / counts.sum(axis=1, keepdims=True)


def _old_paper_transitions(transmat: np.ndarray, counts: np.ndarray, weight: float,
                           kappa: float) -> np.ndarray:
    """The paper update's transition blend before the seam."""
    counts = counts.copy()
    counts[transmat == 0.0] = 0.0
    row_sum = counts.sum(axis=1, keepdims=True)
    rows = row_sum[:, 0] > 0
    out = transmat.copy()
    n = row_sum[rows]
    w = weight * n / (n + kappa)
    out[rows] = (1 - w) * transmat[rows] + w * counts[rows] / n
    return out / out.sum(axis=1, keepdims=True)


def _old_adaptive_rows(reference: np.ndarray, moves: np.ndarray, prior: float) -> np.ndarray:
    """The adaptive update's MAP rows before the seam."""
    counts = np.where(reference == 0.0, 0.0, moves)
    n = counts.sum(axis=1, keepdims=True)
    seen = n[:, 0] > 0
    out = reference.copy()
    out[seen] = (prior * reference[seen] + counts[seen]) / (prior + n[seen])
    return out / out.sum(axis=1, keepdims=True)


@settings(max_examples=60, deadline=None)
@given(labelled(), st.sampled_from([0.0, 0.1, 1.0, 2.5]))
def test_transition_rows_are_the_fits_formula_bit_for_bit(data: tuple, smoothing: float) -> None:
    _, labels, n = data
    counts = transition_counts(labels, n)
    np.testing.assert_array_equal(transition_rows(counts, smoothing),
                                  _old_fit_transitions(counts, smoothing))


@settings(max_examples=60, deadline=None)
@given(st.data(), st.sampled_from([0.0, 0.7, 1.0]), st.sampled_from([0.0, 10.0]))
def test_the_blend_is_the_papers_formula_bit_for_bit(data: st.DataObject, weight: float,
                                                      kappa: float) -> None:
    _, labels, n = data.draw(labelled())
    transmat = data.draw(stochastic(n))
    counts = transition_counts(labels, n)
    counts[transmat == 0.0] = 0.0
    moves = counts.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(moves > 0, weight * moves / (moves + kappa), 0.0)
    new = transition_rows(counts, (1 - share)[:, None] * transmat, blend=share)
    np.testing.assert_array_equal(new, _old_paper_transitions(transmat, counts, weight, kappa))


@settings(max_examples=60, deadline=None)
@given(st.data(), st.sampled_from([0.0, 1.0, 30.0]))
def test_the_dirichlet_rows_match_the_adaptive_formula_to_rounding(
        data: st.DataObject, prior: float) -> None:
    """One normalisation instead of two: equal in exact arithmetic, within a few ulps."""
    _, labels, n = data.draw(labelled())
    reference = data.draw(stochastic(n))
    moves = transition_counts(labels, n)
    new = transition_rows(moves, prior * reference, zeros_of=reference, otherwise=reference)
    np.testing.assert_allclose(new, _old_adaptive_rows(reference, moves, prior),
                               rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(new[reference == 0.0], 0.0)


def test_a_row_without_moves_or_prior_keeps_otherwise_or_stays_put() -> None:
    reference = np.array([[0.5, 0.5], [0.2, 0.8]])
    moves = np.array([[3.0, 1.0], [0.0, 0.0]])
    kept = transition_rows(moves, 0.0 * reference, otherwise=reference)
    np.testing.assert_array_equal(kept, [[0.75, 0.25], [0.2, 0.8]])
    np.testing.assert_array_equal(transition_rows(moves, 0.0), [[0.75, 0.25], [0.0, 1.0]])


@settings(max_examples=100, deadline=None)
@given(st.floats(1e-150, 1e150))
def test_sqrt_of_a_square_is_exact(std: float) -> None:
    """Why flooring the variance at ``min_std**2`` is flooring the std at ``min_std``,
    bit for bit (fitted_gaussians against the fit's old ``max(sqrt(v), min_std)``)."""
    assert np.sqrt(std * std) == std


@settings(max_examples=60, deadline=None)
@given(labelled())
def test_weights_of_one_are_the_fit_from_labels(data: tuple) -> None:
    x, labels, n = data
    hard = SufficientStats.from_labels([x], [labels], n)
    soft = SufficientStats.from_weights(x, one_hot(labels, n))
    np.testing.assert_array_equal(soft.moves, hard.moves)
    np.testing.assert_array_equal(soft.first, hard.first)
    for name in ("mass", "windows"):
        np.testing.assert_array_equal(getattr(soft.emissions, name),
                                      getattr(hard.emissions, name))
    np.testing.assert_allclose(soft.emissions.total, hard.emissions.total, rtol=1e-12)
    if (labels == NO_LABEL).all():
        return
    model = GaussianHMM(smoothing=0.5, std_prior=3.0).fit([x], [labels], n_states=n)
    # the fit itself: its M-step on the statistics of weights of one
    pooled_heard = [x[labels != NO_LABEL, k] for k in range(x.shape[1])]
    means = np.array([[np.nanmean(c) if (~np.isnan(c)).any() else np.nan
                       for c in pooled_heard]] * n)
    stds = np.array([[max(float(np.nanstd(c)), 1.0) if (~np.isnan(c)).any() else 1.0
                      for c in pooled_heard]] * n)
    got_means, got_stds = fitted_gaussians(soft.emissions, lambda *_: (means, stds),
                                           min_samples=2, std_prior=3.0, min_std_db=1.0)
    np.testing.assert_allclose(got_means, model.means_, rtol=1e-9, equal_nan=True)
    np.testing.assert_allclose(got_stds, model.stds_, rtol=1e-6)
    np.testing.assert_allclose(transition_rows(soft.moves, 0.5), model.transmat_, rtol=1e-12)
    np.testing.assert_allclose(start_probabilities(soft.first, 0.5), model.startprob_,
                               rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(labelled(), st.floats(0.5, 5.0))
def test_zero_weights_leave_the_prior(data: tuple, floor: float) -> None:
    x, labels, n = data
    stats = GaussianStats.from_labels(x[labels != NO_LABEL], labels[labels != NO_LABEL], n)
    mean, var = stats.moments()
    prior_mean = np.full(mean.shape, -55.0)
    prior_std = np.full(mean.shape, 3.0)
    prior_mean[:, 0] = np.nan  # an AP left out keeps its std
    got_mean, got_std = gaussian_update(mean, var, np.zeros(mean.shape), prior_mean,
                                        prior_std**2, floor)
    np.testing.assert_array_equal(got_mean, prior_mean)
    np.testing.assert_array_equal(got_std[:, 1:], np.sqrt(np.maximum(9.0, floor)))
    np.testing.assert_array_equal(got_std[:, 0], 3.0)


@settings(max_examples=60, deadline=None)
@given(labelled(), st.floats(0.0, 1.0))
def test_the_gaussian_update_is_the_papers_moment_matching(data: tuple, w: float) -> None:
    x, labels, n = data
    stats = GaussianStats.from_labels(x[labels != NO_LABEL], labels[labels != NO_LABEL], n)
    mean, var = stats.moments()
    some = stats.mass > 0
    mu0, var0 = np.full(mean.shape, -60.0), np.full(mean.shape, 16.0)
    weight = np.where(some, w, 0.0)
    got_mean, got_std = gaussian_update(mean, var, weight, mu0, var0, 1.0)
    blend = some & (w > 0)
    expect_mean = np.where(blend, (1 - w) * mu0 + w * mean, mu0)
    expect_var = np.where(blend, (1 - w) * var0 + w * var + w * (1 - w) * (mu0 - mean) ** 2,
                          var0)
    np.testing.assert_array_equal(got_mean, expect_mean)
    np.testing.assert_array_equal(got_std, np.sqrt(np.maximum(expect_var, 1.0)))


def test_e_step_weighs_only_the_windows_an_oracle_speaks_about() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(-60.0, 5.0, (30, 2))
    model = GaussianHMM().fit(x, np.repeat([0, 1, 2], 10))
    evidence = np.zeros((30, 3))
    speaks = np.zeros(30, dtype=bool)
    speaks[[2, 17]] = True
    post = model.predict_proba(x, evidence)
    got = e_step(model, x, evidence, speaks)
    np.testing.assert_array_equal(got[speaks], post[speaks])
    np.testing.assert_array_equal(got[~speaks], 0.0)
    np.testing.assert_array_equal(e_step(model, x, evidence, np.zeros(30, dtype=bool)), 0.0)
    np.testing.assert_array_equal(e_step(model, x, evidence), post)


def test_one_hot_refuses_a_label_out_of_range() -> None:
    np.testing.assert_array_equal(one_hot(np.array([1, NO_LABEL, 0]), 2),
                                  [[0, 1], [0, 0], [1, 0]])
    with pytest.raises(GreenlocError, match=r"labels must be in \[0, 2\)"):
        one_hot(np.array([2]), 2)


def _numpy_gaussian_update(mean, var, w, mu0, var0, floor):  # type: ignore[no-untyped-def]
    """The M-step as numpy array expressions (what the compiled pass must give)."""
    new_mean = np.where(w > 0, (1 - w) * mu0 + w * mean, mu0)
    new_var = np.where(w > 0, (1 - w) * var0 + w * var + w * (1 - w) * (mu0 - mean) ** 2,
                       var0)
    return new_mean, np.where(np.isnan(new_mean), np.sqrt(var0),
                              np.sqrt(np.maximum(new_var, floor)))


PAIRS = st.tuples(st.integers(1, 6), st.integers(1, 5))
ANY_WEIGHT = st.one_of(st.just(0.0), st.just(-0.0), st.just(1.0), st.just(np.nan),
                       st.floats(-0.5, 1.0))


@settings(max_examples=200, deadline=None)
@given(PAIRS.flatmap(lambda shape: st.tuples(
    arrays(np.float64, shape, elements=st.one_of(st.just(np.nan), FLOATS)),
    arrays(np.float64, shape, elements=st.one_of(st.just(np.nan), st.floats(0.0, 50.0))),
    arrays(np.float64, shape, elements=ANY_WEIGHT),
    arrays(np.float64, shape, elements=st.one_of(st.just(np.nan), FLOATS)),
    arrays(np.float64, shape, elements=st.floats(1e-3, 50.0)))), st.floats(0.1, 20.0))
def test_the_compiled_gaussian_update_is_numpys_expression_bit_for_bit(arrays_: tuple,
                                                                      floor: float) -> None:
    got = gaussian_update(*arrays_, floor)
    with np.errstate(invalid="ignore"):
        expected = _numpy_gaussian_update(*arrays_, floor)
    for g, e in zip(got, expected, strict=True):
        np.testing.assert_array_equal(g, e)
        np.testing.assert_array_equal(np.signbit(g), np.signbit(e))


@settings(max_examples=200, deadline=None)
@given(PAIRS.flatmap(lambda shape: st.tuples(
    arrays(np.float64, shape, elements=st.sampled_from([0.0, 0.25, 1.0, 2.0, 3.0, 7.5])),
    arrays(np.float64, shape, elements=FLOATS),
    arrays(np.float64, shape, elements=st.sampled_from([1.0, 1 - 2**-52, 1 + 2**-52])))))
def test_the_compiled_moments_are_numpys_expression_bit_for_bit(data: tuple) -> None:
    mass, x, jitter = data
    stats = GaussianStats(mass, mass * x, mass * x * x * jitter, mass.sum(axis=1))
    some = mass > 0
    mean = np.divide(stats.total, mass, out=np.full(mass.shape, np.nan), where=some)
    mean_sq = np.divide(stats.total_sq, mass, out=np.full(mass.shape, np.nan), where=some)
    var = np.maximum(mean_sq - mean * mean, 0.0, out=mean_sq, where=some)
    got_mean, got_var = stats.moments()
    np.testing.assert_array_equal(got_mean, mean)
    np.testing.assert_array_equal(got_var, var)
    assert (got_var[some] >= 0).all()


def _numpy_transition_rows(moves, prior, blend=None, zeros_of=None,  # type: ignore[no-untyped-def]
                           otherwise=None):
    """transition_rows as numpy array expressions (what the compiled pass must give)."""
    counts = moves if zeros_of is None else np.where(zeros_of == 0.0, 0.0, moves)
    if blend is None:
        rows = counts + prior
    else:
        n = counts.sum(axis=1, keepdims=True)
        shares = np.divide(blend[:, None] * counts, n, out=np.zeros_like(counts), where=n > 0)
        rows = prior + shares
    total = rows.sum(axis=1, keepdims=True)
    empty = total[:, 0] == 0
    if empty.any():
        rows = np.array(rows, dtype=np.float64)
        rows[empty] = (np.eye(rows.shape[0]) if otherwise is None else otherwise)[empty]
        total = rows.sum(axis=1, keepdims=True)
    return rows / total


@settings(max_examples=150, deadline=None)
@given(st.sampled_from([1, 2, 7, 8, 9, 16, 17, 31, 64, 129, 300]), st.integers(0, 2**32 - 1),
       st.booleans(), st.booleans(), st.booleans())
def test_the_compiled_transition_rows_are_numpys_bit_for_bit(n: int, seed: int, blended: bool,
                                                             zeros: bool, other: bool) -> None:
    """Rows of up to 300 cells (numpy sums a row pairwise, in blocks of up to 128),
    weighted moves, empty rows, impossible moves and a row to fall back on."""
    rng = np.random.default_rng(seed)
    moves = rng.random((n, n)) ** 4 * rng.choice([0.0, 1.0, 3.0], (n, n))
    moves[rng.random(n) < 0.3] = 0.0
    reference = rng.random((n, n)) * (rng.random((n, n)) < 0.7)
    reference[reference.sum(axis=1) == 0, 0] = 1.0
    reference /= reference.sum(axis=1, keepdims=True)
    share = np.where(moves.sum(axis=1) > 0, rng.random(n), 0.0)
    prior = (1 - share)[:, None] * reference if blended else rng.choice([0.0, 0.5]) * reference
    kwargs = {"blend": share if blended else None, "zeros_of": reference if zeros else None,
              "otherwise": reference if other else None}
    np.testing.assert_array_equal(transition_rows(moves, prior, **kwargs),
                                  _numpy_transition_rows(moves, prior, **kwargs))
