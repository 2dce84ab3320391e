"""The one distance metric: pairwise matrices and mean errors over labelled steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.errors import GreenlocError
from greenloc.geometry import (
    NO_LABEL,
    distance_matrix_m,
    mean_distance_m,
    mean_distances_m,
    pairwise_distances_m,
)


def test_pairwise_distances_match_math_dist() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(7, 2)), rng.normal(size=(4, 2))
    d = pairwise_distances_m(a, b)
    assert d.shape == (7, 4)
    for i in range(7):
        for j in range(4):
            assert d[i, j] == pytest.approx(math.dist(a[i], b[j]), rel=1e-12)
    with pytest.raises(GreenlocError, match=r"\(A, D\)"):
        pairwise_distances_m(a, rng.normal(size=(4, 3)))


def test_distance_matrix_symmetric_with_zero_diagonal() -> None:
    coords = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 2.0]])
    d = distance_matrix_m(coords)
    np.testing.assert_array_equal(np.diag(d), 0.0)
    np.testing.assert_allclose(d, d.T)
    assert d[0, 1] == 5.0 and d[0, 2] == 2.0


def test_mean_distance_skips_unlabelled_steps() -> None:
    d = distance_matrix_m(np.array([[0.0, 0.0], [1.0, 0.0], [4.0, 0.0]]))
    predicted = np.array([0, 2, 1, 1])
    reference = np.array([0, 0, NO_LABEL, 2])
    assert mean_distance_m(d, predicted, reference) == pytest.approx((0 + 4 + 3) / 3)
    assert math.isnan(mean_distance_m(d, predicted, np.full(4, NO_LABEL)))


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(1, 140), st.integers(0, 2**32 - 1), st.booleans())
def test_mean_distances_equal_mean_distance_bit_for_bit(n_pairs: int, n_steps: int, seed: int,
                                                        some_unlabelled: bool) -> None:
    rng = np.random.default_rng(seed)
    distances = distance_matrix_m(rng.uniform(0, 20, (7, 2)))
    predicted = [rng.integers(0, 7, n_steps) for _ in range(n_pairs)]
    reference = [rng.integers(0, 7, n_steps) for _ in range(n_pairs)]
    if some_unlabelled:
        reference[0][rng.random(n_steps) < 0.5] = NO_LABEL
    batched = mean_distances_m(distances, predicted, reference)
    one_by_one = [mean_distance_m(distances, p, r) for p, r in zip(predicted, reference,
                                                                       strict=True)]
    np.testing.assert_array_equal(batched, one_by_one)  # NaN where none is labelled
    ragged = mean_distances_m(distances, [*predicted, predicted[0][:1]],
                              [*reference, reference[0][:1]])
    np.testing.assert_array_equal(ragged[:-1], one_by_one)
