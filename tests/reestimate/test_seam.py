"""The update methods on the engine's re-estimation seam (greenloc.hmm.em): zero
weights leave the model, a row without moves keeps the reference, and the new method
of docs/reestimation.md runs as written."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.hmm import GaussianHMM
from greenloc.reestimate import (
    UPDATE_METHODS,
    AdaptiveUpdate,
    PlayEvidence,
    ReestimationConfig,
    make_update_method,
    weighted_update,
)

DOC = Path(__file__).resolve().parents[2] / "docs" / "reestimation.md"


def _model(seed: int, n_states: int = 3, missing: str = "ignore") -> GaussianHMM:
    rng = np.random.default_rng(seed)
    x = rng.normal(-60.0, 6.0, (30 * n_states, 3)).round()
    x[rng.random(x.shape) < 0.2] = np.nan
    return GaussianHMM(missing=missing).fit(x, np.repeat(np.arange(n_states), 30))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["ignore", "hear"]),
       st.sampled_from([0.0, 5.0]))
def test_zero_weights_leave_the_model(seed: int, missing: str, kappa: float) -> None:
    model = _model(seed, missing=missing)
    x = np.random.default_rng(seed + 1).normal(-60.0, 6.0, (20, 3))
    config = ReestimationConfig(emission_pseudocounts=kappa, hear_pseudocounts=10.0)
    new = weighted_update(model, x, responsibilities=np.zeros((20, 3)), config=config)
    for name in ("startprob_", "transmat_", "means_", "stds_"):
        np.testing.assert_array_equal(getattr(new, name), getattr(model, name))
    if missing == "hear":
        np.testing.assert_array_equal(new.hearprob_, model.hearprob_)


def test_a_row_without_moves_keeps_the_reference_at_transition_prior_zero() -> None:
    model = _model(4)
    labels = np.full(40, -1)
    labels[:20] = 0  # moves out of state 0 only
    rng = np.random.default_rng(5)
    evidence = PlayEvidence(rss_dbm=rng.normal(-60.0, 6.0, (40, 3)), oracle_states=labels,
                            weak_loglik=None)
    new = AdaptiveUpdate(transition_prior=0.0).update(model, evidence)
    np.testing.assert_array_equal(new.transmat_[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(new.transmat_[1:], model.transmat_[1:], rtol=1e-15)


def test_the_new_method_of_the_docs_runs_as_written() -> None:
    code = re.search(r"## A new update method.*?```python\n(.*?)```", DOC.read_text(),
                     re.S)
    assert code is not None
    module = types.ModuleType("reestimation_doc_example")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    try:
        exec(compile(code.group(1), str(DOC), "exec"), module.__dict__)
        method = make_update_method("conjugate", kappa=10.0)
        model = _model(7)
        x, states = model.sample(60, rng=8)
        new = method.update(model, PlayEvidence(rss_dbm=x + 5.0, oracle_states=states,
                                                weak_loglik=None))
    finally:
        UPDATE_METHODS.pop("conjugate", None)
        del sys.modules[module.__name__]
    # pinned windows: each state's readings, worth n / (n + kappa) against the model's
    n = np.bincount(states, minlength=3)[:, None]
    play_mean = np.array([(x[states == j] + 5.0).mean(axis=0) if n[j, 0] else
                          np.zeros(3) for j in range(3)])
    expected = np.where(n > 0, model.means_ + n / (n + 10.0) * (play_mean - model.means_),
                        model.means_)
    np.testing.assert_allclose(new.means_, expected, rtol=1e-12)
    np.testing.assert_allclose(new.transmat_.sum(axis=1), 1.0, rtol=1e-12)
