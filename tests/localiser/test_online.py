"""The localiser's online estimate follows its model: after a play is learned it is, bit
for bit, a fresh FixedLagSmoother on the new model."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.hmm import FixedLagSmoother, GaussianHMM
from greenloc.localiser import AdaptiveLocaliser, OnlineEstimate
from tests.hmm.test_reference import random_model


def _steps(online: OnlineEstimate, x: np.ndarray, known: list[int | None]
           ) -> list[tuple[int, np.ndarray]]:
    """The stretch ``x`` through ``online`` step by step, then its flush."""
    online.reset()
    out = []
    for t in range(x.shape[0]):
        out += online.step(lambda k: x[k], known[:t + 1])
    return out + online.flush()


def _smoothed(model: GaussianHMM, lag: int, x: np.ndarray, known: list[int | None]
              ) -> list[tuple[int, np.ndarray]]:
    smoother = FixedLagSmoother(model, lag)
    out = []
    for t in range(x.shape[0]):
        out += smoother.step(x[t], known[t])
    return out + smoother.flush()


def _assert_same(a: list[tuple[int, np.ndarray]], b: list[tuple[int, np.ndarray]]) -> None:
    assert [k for k, _ in a] == [k for k, _ in b]
    for (_, p), (_, q) in zip(a, b, strict=True):
        np.testing.assert_array_equal(p, q)


def _case(seed: int, n_states: int, n_steps: int) -> tuple[AdaptiveLocaliser, np.ndarray,
                                                           np.ndarray, list[int | None]]:
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_states, 2)
    loc = AdaptiveLocaliser(model, rng.uniform(0.0, 10.0, (n_states, 2)))
    states = rng.integers(0, n_states, n_steps)
    x = model.means_[states] + rng.normal(0.0, 3.0, (n_steps, 2))
    x[rng.random(x.shape) < 0.2] = np.nan
    known: list[int | None] = [int(s) if rng.random() < 0.2 else None for s in states]
    return loc, x, states, known


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_states=st.integers(2, 5), n_steps=st.integers(1, 12),
       lag=st.integers(0, 4))
def test_after_an_update_it_is_a_fresh_smoother_on_the_new_model(
        seed: int, n_states: int, n_steps: int, lag: int) -> None:
    loc, x, states, known = _case(seed, n_states, n_steps)
    online = OnlineEstimate(loc, lag)
    _assert_same(_steps(online, x, known), _smoothed(loc.model, lag, x, known))
    before = loc.model
    loc.process(x, oracles_on=True, oracle_states=states)  # labelled: the model learns
    assert loc.model is not before
    _assert_same(_steps(online, x, known), _smoothed(loc.model, lag, x, known))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_states=st.integers(2, 5), n_steps=st.integers(2, 12),
       cut=st.integers(1, 11), lag=st.integers(0, 4))
def test_an_update_mid_stretch_folds_the_stretch_again_on_the_new_model(
        seed: int, n_states: int, n_steps: int, cut: int, lag: int) -> None:
    loc, x, states, known = _case(seed, n_states, n_steps)
    cut = min(cut, n_steps - 1)
    online = OnlineEstimate(loc, lag)
    online.reset()
    for t in range(cut):
        online.step(lambda k: x[k], known[:t + 1])
    loc.process(x, oracles_on=True, oracle_states=states)
    out = []
    for t in range(cut, n_steps):
        out += online.step(lambda k: x[k], known[:t + 1])
    out += online.flush()
    fresh = _smoothed(loc.model, lag, x, known)
    _assert_same(out, [(k, p) for k, p in fresh if k >= cut - lag])


def test_a_new_known_state_of_an_earlier_step_folds_the_stretch_again() -> None:
    loc, x, _, _ = _case(7, 3, 6)
    online = OnlineEstimate(loc, 0)
    online.reset()
    unknown: list[int | None] = [None] * 6
    for t in range(3):
        online.step(lambda k: x[k], unknown[:t + 1])
    corrected: list[int | None] = [None, 2, None, None, None, None]
    out = []
    for t in range(3, 6):
        out += online.step(lambda k: x[k], corrected[:t + 1])
    _assert_same(out, _smoothed(loc.model, 0, x, corrected)[3:])
