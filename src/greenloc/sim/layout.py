"""Simulated floor layouts: connected sets of 1 m x 1 m cells on an integer grid.

See ``docs/simulation.md`` for the growth procedure and the transition weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError

CELL_SIZE_M = 1.0
"""Side of one cell in metres."""

_NEIGHBOUR_OFFSETS: tuple[tuple[int, int], ...] = tuple(
    (dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0))
"""The 8-neighbourhood (diagonals included), in a fixed order."""


_A = TypeVar("_A", bound=np.ndarray[Any, Any])


def _readonly(a: _A) -> _A:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Layout:
    """A set of distinct grid cells, their geometry and the true movement chain.

    Build one with :meth:`from_cells` or :func:`random_walk_layout`; the
    constructor only checks that the given arrays are consistent in shape.

    Attributes
    ----------
    cells : ndarray (N, 2) of int
        Integer grid coordinates of each cell (distinct). Cell ``(i, j)`` covers
        ``[i, i + 1] x [j, j + 1]`` metres.
    centres_m : ndarray (N, 2) of float
        Cell centres in metres, ``cells + 0.5``.
    adjacency : ndarray (N, N) of bool
        True where two distinct cells touch (share an edge or a corner).
    transmat : ndarray (N, N) of float
        Row-stochastic transition matrix: weight ``self_weight`` on staying,
        ``neighbour_weight`` on each touching cell, zero elsewhere, rows
        normalised.
    self_weight, neighbour_weight : float
        The weights used for ``transmat``.
    """

    cells: NDArray[np.int64]
    centres_m: NDArray[np.float64]
    adjacency: NDArray[np.bool_]
    transmat: NDArray[np.float64]
    self_weight: float = 2.0
    neighbour_weight: float = 1.0

    def __post_init__(self) -> None:
        n = self.cells.shape[0] if self.cells.ndim == 2 else -1
        if n < 1 or self.cells.shape != (n, 2):
            raise GreenlocError(f"Layout.cells must be (N, 2) with N >= 1, got {self.cells.shape}")
        for name, shape in (("centres_m", (n, 2)), ("adjacency", (n, n)), ("transmat", (n, n))):
            arr = getattr(self, name)
            if arr.shape != shape:
                raise GreenlocError(f"Layout.{name} must have shape {shape}, got {arr.shape}")

    @classmethod
    def from_cells(cls, cells: ArrayLike, self_weight: float = 2.0,
                   neighbour_weight: float = 1.0) -> Layout:
        """Build a layout from integer cell coordinates (validated).

        Raises :class:`GreenlocError` if the cells are not integer pairs, repeat
        a cell, or the weights are not usable (``self_weight >= 0``,
        ``neighbour_weight > 0``, and a lone cell needs ``self_weight > 0``).
        Connectedness is not required here; :func:`random_walk_layout` always
        produces connected layouts.
        """
        c = np.asarray(cells)
        if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 1:
            raise GreenlocError(f"cells must be an (N, 2) array with N >= 1, got shape {c.shape}")
        if not np.issubdtype(c.dtype, np.integer):
            if not np.all(np.isfinite(c)) or not np.all(c == np.round(c)):
                raise GreenlocError("cells must hold integer grid coordinates")
        c = c.astype(np.int64)
        if np.unique(c, axis=0).shape[0] != c.shape[0]:
            raise GreenlocError("cells must be distinct; a cell appears more than once")
        sw, nw = _check_weights(self_weight, neighbour_weight)
        diff = np.abs(c[:, np.newaxis, :] - c[np.newaxis, :, :])
        adjacency = (diff.max(axis=2) == 1)
        weights = sw * np.eye(c.shape[0]) + nw * adjacency
        rows = weights.sum(axis=1, keepdims=True)
        if (rows <= 0).any():
            raise GreenlocError(
                "a cell with no neighbour needs self_weight > 0 for its transition row")
        transmat = weights / rows
        centres = (c + 0.5) * CELL_SIZE_M
        return cls(cells=_readonly(c), centres_m=_readonly(centres.astype(np.float64)),
                   adjacency=_readonly(adjacency), transmat=_readonly(transmat),
                   self_weight=sw, neighbour_weight=nw)

    @property
    def n_cells(self) -> int:
        """Number of cells N."""
        return int(self.cells.shape[0])

    @property
    def extent_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper corners (x, y) of the cells' bounding box in metres.

        The box covers the cells' full extent (not just their centres).
        """
        lo = self.centres_m.min(axis=0) - CELL_SIZE_M / 2
        hi = self.centres_m.max(axis=0) + CELL_SIZE_M / 2
        return lo, hi

    def is_connected(self) -> bool:
        """Whether every cell can be reached from cell 0 through touching cells."""
        seen = np.zeros(self.n_cells, dtype=bool)
        seen[0] = True
        frontier = [0]
        while frontier:
            i = frontier.pop()
            for j in np.flatnonzero(self.adjacency[i] & ~seen):
                seen[j] = True
                frontier.append(int(j))
        return bool(seen.all())


def _check_weights(self_weight: float, neighbour_weight: float) -> tuple[float, float]:
    sw, nw = float(self_weight), float(neighbour_weight)
    if not (math.isfinite(sw) and sw >= 0):
        raise GreenlocError(f"self_weight must be finite and >= 0, got {self_weight!r}")
    if not (math.isfinite(nw) and nw > 0):
        raise GreenlocError(f"neighbour_weight must be finite and > 0, got {neighbour_weight!r}")
    return sw, nw


def random_walk_layout(n_cells: int, rng: np.random.Generator, self_weight: float = 2.0,
                       neighbour_weight: float = 1.0) -> Layout:
    """Grow a connected layout of ``n_cells`` cells as a self-avoiding random walk.

    Procedure (exactly ``n_cells - 1`` growth steps, so it always terminates):

    1. Start with the single cell ``(0, 0)``; it is the walker's position.
    2. Collect the walker's *free* 8-neighbours (touching, diagonals included,
       not yet in the layout), in the fixed order of ``_NEIGHBOUR_OFFSETS``.
    3. If there is none (the walker is boxed in), move the walker to an
       existing cell chosen uniformly among those that have a free neighbour
       (one always exists: the layout is finite, the grid is not), and collect
       its free neighbours.
    4. Step onto one of them chosen uniformly; it joins the layout and becomes
       the walker's position. Repeat from 2 until there are ``n_cells`` cells.

    The cells are finally shifted so that the bounding box starts at the
    origin (smallest x and y are 0). Every new cell touches the one it was
    reached from, so the layout is connected.
    """
    if isinstance(n_cells, bool) or not isinstance(n_cells, int | np.integer):
        raise GreenlocError(f"n_cells must be an integer, got {n_cells!r}")
    if n_cells < 1:
        raise GreenlocError(f"n_cells must be >= 1, got {n_cells}")
    _check_weights(self_weight, neighbour_weight)
    used: set[tuple[int, int]] = {(0, 0)}
    order: list[tuple[int, int]] = [(0, 0)]
    pos = (0, 0)

    def free_of(cell: tuple[int, int]) -> list[tuple[int, int]]:
        return [(cell[0] + dx, cell[1] + dy) for dx, dy in _NEIGHBOUR_OFFSETS
                if (cell[0] + dx, cell[1] + dy) not in used]

    while len(order) < n_cells:
        free = free_of(pos)
        if not free:
            open_cells = [c for c in order if free_of(c)]
            pos = open_cells[int(rng.integers(len(open_cells)))]
            free = free_of(pos)
        pos = free[int(rng.integers(len(free)))]
        used.add(pos)
        order.append(pos)
    cells = np.array(order, dtype=np.int64)
    cells -= cells.min(axis=0)
    return Layout.from_cells(cells, self_weight=self_weight, neighbour_weight=neighbour_weight)
