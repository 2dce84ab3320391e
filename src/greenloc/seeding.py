"""Seeds: one convention for the whole package.

A seed is an int, a sequence of ints (entropy, for example ``(study_seed,
n_aps, n_cells, layout)``) or a :class:`numpy.random.SeedSequence`. Each use
draws from its own child, the ``k``-th child that ``SeedSequence.spawn`` would
give, derived without advancing any spawn counter: k = 0 for a simulated
deployment, 1 for its plays, 2 for the controller's exploration. Results
therefore depend only on the seed and the task's identity, never on the order
of work or the number of workers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from greenloc.errors import GreenlocError

Seed = int | Sequence[int] | np.random.SeedSequence
"""Anything that seeds an entry point of the package."""

DEPLOYMENT_STREAM = 0
PLAYS_STREAM = 1
AGENT_STREAM = 2


def as_seed_sequence(seed: Seed) -> np.random.SeedSequence:
    """A fresh SeedSequence equal to ``seed`` (never the caller's object: no shared state)."""
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key,
                                      pool_size=seed.pool_size)
    parts = (seed,) if isinstance(seed, int | np.integer) else _as_tuple(seed)
    if not parts or not all(isinstance(p, int | np.integer) and not isinstance(p, bool)
                            and p >= 0 for p in parts):
        raise GreenlocError(
            f"seed must be an int >= 0, a sequence of them or a SeedSequence, got {seed!r}")
    ints = [int(p) for p in parts]  # type: ignore[call-overload]
    return np.random.SeedSequence(ints if len(ints) > 1 else ints[0])


def _as_tuple(seed: object) -> tuple[object, ...]:
    try:
        return tuple(seed)  # type: ignore[arg-type]
    except TypeError:
        raise GreenlocError(
            f"seed must be an int, a sequence of ints or a SeedSequence, got {seed!r}") from None


def child_seed(seed: Seed, key: int) -> np.random.SeedSequence:
    """Child ``key`` of ``seed``: ``SeedSequence(entropy, spawn_key=spawn_key + (key,))``."""
    ss = as_seed_sequence(seed)
    return np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, int(key)),
                                  pool_size=ss.pool_size)


def child_rng(seed: Seed, key: int) -> np.random.Generator:
    """A Generator on child ``key`` of ``seed``."""
    return np.random.default_rng(child_seed(seed, key))
