"""The bootstrap's prior: an HMM from the deployment's geometry, the weak sensors and the
oracles, filtered one window at a time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from greenloc.localiser.prior import ORACLE, PRIOR, STAY_SECONDS, PriorFilter, move_matrix
from greenloc.observations import NO_LABEL, symmetric_weak_table

COORDS = np.array([[0.0, 0.0, 1.0], [4.0, 0.0, 1.0], [8.0, 0.0, 1.0], [0.0, 0.0, 4.0]])
APS = [(0.0, 0.0, 2.0), (8.0, 0.0, 2.0), None]

coords = arrays(np.float64, st.tuples(st.integers(1, 6), st.just(3)),
                elements=st.floats(-20.0, 20.0))


@given(coords, st.floats(0.1, 30.0))
def test_moves_are_a_stochastic_matrix(xyz: np.ndarray, window_s: float) -> None:
    moves = move_matrix(xyz, window_s)
    assert np.all(moves >= 0.0)
    np.testing.assert_allclose(moves.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    if len(xyz) > 1:
        np.testing.assert_allclose(np.diag(moves), math.exp(-window_s / STAY_SECONDS))


def test_a_nearer_location_is_the_likelier_move() -> None:
    moves = move_matrix(COORDS, 1.0)
    assert moves[0, 1] > moves[0, 2]


@given(arrays(np.float64, 3, elements=st.one_of(st.floats(-100.0, -30.0), st.just(np.nan))),
       st.integers(-1, 3), st.integers(-1, 3))
def test_each_step_is_a_distribution(rss: np.ndarray, weak: int, known: int) -> None:
    prior = PriorFilter(COORDS, APS, 1.0, symmetric_weak_table(4, 0.8))
    loc, p, dist, source = prior.step(rss, weak, known)
    np.testing.assert_allclose(dist.sum(), 1.0, rtol=0, atol=1e-9)
    assert dist[loc] == p == dist.max()
    if known != NO_LABEL:
        assert (loc, p, source) == (known, 1.0, ORACLE)
    else:
        assert source == PRIOR


def test_the_path_loss_points_to_the_nearer_ap_and_the_oracle_restarts_it() -> None:
    prior = PriorFilter(COORDS, APS, 1.0)
    near_first = np.array([-50.0, -75.0, -60.0])  # the third AP has no position
    assert prior.step(near_first, NO_LABEL, NO_LABEL)[0] in (0, 3)
    prior.reset()
    assert prior.step(np.array([-75.0, -50.0, -60.0]), NO_LABEL, NO_LABEL)[0] == 2
    # one AP heard says nothing: the estimate carries on from an oracle's location
    prior.step(np.full(3, np.nan), NO_LABEL, 1)
    loc, p, _, source = prior.step(np.array([-60.0, np.nan, np.nan]), NO_LABEL, NO_LABEL)
    assert (loc, source) == (1, PRIOR) and p > 0.9


def test_a_weak_sensor_moves_the_estimate() -> None:
    prior = PriorFilter(COORDS, [None, None, None], 1.0, symmetric_weak_table(4, 0.8))
    loc = NO_LABEL
    for _ in range(3):
        loc, _, _, _ = prior.step(np.full(3, np.nan), 2, NO_LABEL)
    assert loc == 2
    without = PriorFilter(COORDS, [None, None, None], 1.0)
    _, p, _, _ = without.step(np.full(3, np.nan), 2, NO_LABEL)
    assert p == pytest.approx(0.25, abs=0.01)  # no position, no weak table: no clue
