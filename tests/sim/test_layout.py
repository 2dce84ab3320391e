"""Random-walk layouts: connected, distinct cells, the true movement chain."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.errors import GreenlocError
from greenloc.sim import Layout, random_walk_layout


def _bfs_reaches_all(adjacency: np.ndarray) -> bool:
    n = adjacency.shape[0]
    seen = {0}
    queue = deque([0])
    while queue:
        i = queue.popleft()
        for j in range(n):
            if adjacency[i, j] and j not in seen:
                seen.add(j)
                queue.append(j)
    return len(seen) == n


def check_layout(layout: Layout, n: int, self_weight: float = 2.0,
                 neighbour_weight: float = 1.0) -> None:
    cells = layout.cells
    assert cells.shape == (n, 2)
    assert np.issubdtype(cells.dtype, np.integer)
    assert len({tuple(c) for c in cells.tolist()}) == n, "cells must be distinct"
    assert (cells.min(axis=0) == 0).all()
    np.testing.assert_array_equal(layout.centres_m, cells + 0.5)
    # Adjacency: touching cells (8-neighbourhood), never self.
    for i in range(n):
        for j in range(n):
            touching = i != j and max(abs(cells[i] - cells[j])) == 1
            assert layout.adjacency[i, j] == touching
    assert _bfs_reaches_all(layout.adjacency), "layout must be connected"
    assert layout.is_connected()
    t = layout.transmat
    np.testing.assert_allclose(t.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert (t >= 0).all()
    off = ~np.eye(n, dtype=bool)
    assert (t[off & ~layout.adjacency] == 0).all(), "moves only between touching cells"
    deg = layout.adjacency.sum(axis=1)
    total = self_weight + neighbour_weight * deg
    np.testing.assert_allclose(np.diag(t), self_weight / total, rtol=1e-14)
    for i in range(n):
        np.testing.assert_allclose(t[i, layout.adjacency[i]], neighbour_weight / total[i],
                                   rtol=1e-14)


@pytest.mark.parametrize("n", [1, 10, 20, 30])
def test_layouts_over_many_seeds(n: int) -> None:
    for seed in range(60):
        check_layout(random_walk_layout(n, np.random.default_rng(seed)), n)


def test_self_weight_two_neighbour_one_exactly() -> None:
    layout = random_walk_layout(20, np.random.default_rng(1))
    t = layout.transmat
    for i in range(20):
        for j in np.flatnonzero(layout.adjacency[i]):
            assert t[i, i] / t[i, j] == pytest.approx(2.0, rel=1e-14)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 45), seed=st.integers(0, 2**32 - 1),
       self_weight=st.sampled_from([0.5, 2.0, 3.0]), neighbour_weight=st.sampled_from([1.0, 2.5]))
def test_layouts_property(n: int, seed: int, self_weight: float,
                          neighbour_weight: float) -> None:
    layout = random_walk_layout(n, np.random.default_rng(seed), self_weight=self_weight,
                                neighbour_weight=neighbour_weight)
    check_layout(layout, n, self_weight, neighbour_weight)


def test_same_seed_same_layout_and_seeds_differ() -> None:
    a = random_walk_layout(30, np.random.default_rng(7))
    b = random_walk_layout(30, np.random.default_rng(7))
    c = random_walk_layout(30, np.random.default_rng(8))
    np.testing.assert_array_equal(a.cells, b.cells)
    assert not np.array_equal(a.cells, c.cells)


def test_single_cell() -> None:
    layout = random_walk_layout(1, np.random.default_rng(0))
    np.testing.assert_array_equal(layout.cells, [[0, 0]])
    np.testing.assert_array_equal(layout.transmat, [[1.0]])


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_bad_n_cells(n: object) -> None:
    with pytest.raises(GreenlocError):
        random_walk_layout(n, np.random.default_rng(0))  # type: ignore[arg-type]


def test_from_cells_validates() -> None:
    with pytest.raises(GreenlocError):
        Layout.from_cells([[0, 0], [1, 0], [0, 0]])
    with pytest.raises(GreenlocError):
        Layout.from_cells([[0.5, 0.0]])
    with pytest.raises(GreenlocError):
        Layout.from_cells([[0, 0]], self_weight=0.0)
    with pytest.raises(GreenlocError):
        Layout.from_cells([[0, 0], [1, 1]], neighbour_weight=0.0)


def test_from_cells_known_layout() -> None:
    # An L of three cells: (0,0)-(1,0) share an edge, (1,0)-(2,1) a corner, (0,0)-(2,1) nothing.
    layout = Layout.from_cells([[0, 0], [1, 0], [2, 1]])
    expected = np.array([[2 / 3, 1 / 3, 0.0], [1 / 4, 2 / 4, 1 / 4], [0.0, 1 / 3, 2 / 3]])
    np.testing.assert_allclose(layout.transmat, expected, rtol=1e-14)
    lo, hi = layout.extent_m
    np.testing.assert_array_equal(lo, [0.0, 0.0])
    np.testing.assert_array_equal(hi, [3.0, 2.0])
