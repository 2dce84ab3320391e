"""Evidence: hard pins, weak sensors, and impossible evidence."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from greenloc import GaussianHMM, GreenlocError

from .test_reference import random_model, reference_for


def _pin(n_steps: int, n_states: int, pins: dict[int, int]) -> np.ndarray:
    ev = np.zeros((n_steps, n_states))
    for t, j in pins.items():
        ev[t] = -np.inf
        ev[t, j] = 0.0
    return ev


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
def test_hard_pin_gives_posterior_exactly_one(sparse: bool) -> None:
    rng = np.random.default_rng(0)
    model = random_model(rng, 6, 3, sparse=sparse)
    X, states = model.sample(40, rng=1)
    # pin steps to the true state (always possible) and one to a state the RSS disfavours
    post_free = model.predict_proba(X)
    unlikely = int(np.argmin(post_free[20]))
    reachable = (model.transmat_[states[19], unlikely] > 0
                 and model.transmat_[unlikely, states[21]] > 0)
    pins = {0: int(states[0]), 7: int(states[7]), 39: int(states[39])}
    if reachable:
        pins[20] = unlikely
    ev = _pin(40, 6, pins)
    post = model.predict_proba(X, ev)
    for t, j in pins.items():
        assert post[t, j] == 1.0
        assert np.all(np.delete(post[t], j) == 0.0)
    assert model.predict(X, evidence=ev)[list(pins)].tolist() == list(pins.values())
    assert model.predict(X, "viterbi", ev)[list(pins)].tolist() == list(pins.values())


def test_pins_against_brute_force() -> None:
    rng = np.random.default_rng(2)
    model = random_model(rng, 3, 2, sparse=True)
    X, states = model.sample(5, rng=3)
    ev = _pin(5, 3, {1: int(states[1]), 4: int(states[4])})  # the true states: possible
    ref = reference_for(model, X, ev)
    np.testing.assert_allclose(model.predict_proba(X, ev), ref.posteriors, rtol=0, atol=1e-12)
    assert model.score(X, ev) == pytest.approx(ref.loglik, abs=1e-10)
    assert model.decode(X, ev)[0] == pytest.approx(ref.best_logprob, abs=1e-10)


def test_weak_evidence_multiplies_the_emission_likelihood() -> None:
    rng = np.random.default_rng(4)
    model = random_model(rng, 3, 2)
    X = model.sample(5, rng=5)[0]
    ev = rng.uniform(-8.0, 8.0, size=(5, 3))
    ref = reference_for(model, X, ev)
    np.testing.assert_allclose(model.emission_loglik(X, ev), model.emission_loglik(X) + ev,
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(model.predict_proba(X, ev), ref.posteriors, rtol=0, atol=1e-12)
    assert model.score(X, ev) == pytest.approx(ref.loglik, abs=1e-10)
    assert model.decode(X, ev)[0] == pytest.approx(ref.best_logprob, abs=1e-10)
    # and it moves the answer (the test would not see a kernel that ignored it)
    assert np.max(np.abs(model.predict_proba(X, ev) - model.predict_proba(X))) > 1e-3


def test_weak_evidence_equals_an_extra_access_point() -> None:
    """Evidence log N(y; mu_j, s_j) is the same as a further AP with that Gaussian."""
    rng = np.random.default_rng(6)
    model = random_model(rng, 5, 3)
    X = model.sample(60, rng=7)[0]
    mu, sd = rng.uniform(-90, -40, 5), rng.uniform(2, 6, 5)
    y = rng.uniform(-90, -40, 60)
    ev = norm.logpdf(y[:, None], mu[None, :], sd[None, :])
    extended = GaussianHMM.from_params(model.startprob_, model.transmat_,
                                       np.column_stack([model.means_, mu]),
                                       np.column_stack([model.stds_, sd]))
    Xe = np.column_stack([X, y])
    np.testing.assert_allclose(model.predict_proba(X, ev), extended.predict_proba(Xe),
                               rtol=0, atol=1e-12)
    assert model.score(X, ev) == pytest.approx(extended.score(Xe), rel=1e-12)
    np.testing.assert_array_equal(model.decode(X, ev)[1], extended.decode(Xe)[1])


def test_constant_evidence_shifts_only_the_likelihood() -> None:
    rng = np.random.default_rng(8)
    model = random_model(rng, 4, 2)
    X = model.sample(25, rng=9)[0]
    c = rng.uniform(-5, 5, size=25)
    ev = np.repeat(c[:, None], 4, axis=1)
    np.testing.assert_allclose(model.predict_proba(X, ev), model.predict_proba(X), atol=1e-13)
    assert model.score(X, ev) == pytest.approx(model.score(X) + c.sum(), rel=1e-12)
    assert model.decode(X, ev)[0] == pytest.approx(model.decode(X)[0] + c.sum(), rel=1e-12)


# ------------------------------------------------------------------ impossible evidence
def _chain() -> GaussianHMM:
    """Three rooms in a line: 0 - 1 - 2 (no jump from 0 to 2), start anywhere but 2."""
    trans = np.array([[0.6, 0.4, 0.0], [0.2, 0.6, 0.2], [0.0, 0.4, 0.6]])
    return GaussianHMM.from_params([0.5, 0.5, 0.0], trans, [[-40.0], [-60.0], [-80.0]],
                                   [[4.0], [4.0], [4.0]])


def _calls(model: GaussianHMM):  # type: ignore[no-untyped-def]
    return [model.predict_proba, model.score, model.decode, model.score_samples,
            lambda X, ev: model.predict(X, "map", ev),
            lambda X, ev: model.predict(X, "viterbi", ev)]


def test_pinning_an_unreachable_state_raises_a_helpful_error() -> None:
    model = _chain()
    X = np.full((6, 1), -60.0)
    ev = _pin(6, 3, {2: 0, 3: 2})  # 0 -> 2 in one step: transmat_[0, 2] = 0
    for call in _calls(model):
        with pytest.raises(GreenlocError, match=r"zero probability.*step 3.*transmat_"):
            call(X, ev)


def test_pinning_a_state_that_cannot_start_raises() -> None:
    model = _chain()
    ev = _pin(4, 3, {0: 2})
    for call in _calls(model):
        with pytest.raises(GreenlocError, match=r"step 0.*startprob_"):
            call(np.full((4, 1), -60.0), ev)


def test_evidence_ruling_out_every_state_raises() -> None:
    model = _chain()
    ev = np.zeros((4, 3))
    ev[1] = -np.inf
    for call in _calls(model):
        with pytest.raises(GreenlocError, match="every state at step 1"):
            call(np.full((4, 1), -60.0), ev)


def test_impossible_sequence_in_a_batch_is_named() -> None:
    model = _chain()
    X = np.full((3, 6, 1), -60.0)
    ev = np.zeros((3, 6, 3))
    ev[2] = _pin(6, 3, {2: 0, 3: 2})
    with pytest.raises(GreenlocError, match="sequence 2 "):
        model.predict_proba(X, ev)
    ev[0] = ev[2]
    with pytest.raises(GreenlocError, match=r"sequence 0 \(and 1 other"):
        model.score(X, ev)


def test_two_step_route_through_a_far_room_is_possible() -> None:
    """0 at step 2 and 2 at step 4 is possible through room 1, even if the RSS says 0."""
    model = _chain()
    X = np.full((6, 1), -40.0)
    ev = _pin(6, 3, {2: 0, 4: 2})
    post = model.predict_proba(X, ev)
    np.testing.assert_array_equal(post[3], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(model.decode(X, ev)[1][2:5], [0, 1, 2])
