"""Both update methods learn the hearing probabilities (missing="hear") from the oracles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc import GaussianHMM, GreenlocError
from greenloc.controller.settings import check_method
from greenloc.hmm.stats import HEAR_EPS
from greenloc.localiser import AdaptiveLocaliser, LocaliserState, load_state, save_state
from greenloc.reestimate import (
    AdaptiveUpdate,
    PaperUpdate,
    PlayEvidence,
    ReestimationConfig,
    make_update_method,
    weighted_update,
)

NO = -1
NAN = np.nan
MEANS = np.array([[-60.0, -80.0], [-80.0, -60.0], [-70.0, -70.0]])
REF_HEAR = np.array([[0.9, 0.5], [0.5, 0.9], [0.7, 0.7]])
COORDS_M = np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]])


def _model(hearing: bool = True) -> GaussianHMM:
    trans = np.full((3, 3), 0.05)
    np.fill_diagonal(trans, 0.9)
    return GaussianHMM.from_params(np.full(3, 1 / 3), trans, MEANS, np.full((3, 2), 3.0),
                                   hearprob=REF_HEAR if hearing else None)


def _play(rng: np.random.Generator, room: int, hear: tuple[float, float], n: int = 60,
          camera: bool = True) -> PlayEvidence:
    """``n`` windows in ``room``; AP k hears each window with probability ``hear[k]``
    (once at least, so that it listens in the play)."""
    x = MEANS[room] + 3.0 * rng.standard_normal((n, 2))
    lost = rng.random((n, 2)) >= np.asarray(hear)
    lost[0] = False
    x[lost] = NAN
    return PlayEvidence(x, np.full(n, room if camera else NO))


def _learn(method: AdaptiveUpdate | PaperUpdate, plays: int, room: int = 0,
           hear: tuple[float, float] = (0.3, 0.95), seed: int = 0,
           model: GaussianHMM | None = None) -> GaussianHMM:
    rng = np.random.default_rng(seed)
    model = _model() if model is None else model
    for _ in range(plays):
        model = method.update(model, _play(rng, room, hear))
    return model


def _observed_rate(plays: int, room: int = 0, hear: tuple[float, float] = (0.3, 0.95),
                   seed: int = 0) -> np.ndarray:
    """The share of windows each AP heard over the plays ``_learn`` draws."""
    rng = np.random.default_rng(seed)
    heard = [~np.isnan(_play(rng, room, hear).rss_dbm) for _ in range(plays)]
    return np.asarray(np.concatenate(heard).mean(axis=0))


# ------------------------------------------------------------------- adaptive
def test_adaptive_moves_hearing_toward_the_oracle_rate() -> None:
    rate = _observed_rate(10)
    model = _learn(AdaptiveUpdate(hear_room_prior=30.0, transition_prior=None), 10)
    # room 0: AP 0 heard about 30 % (reference 0.9), AP 1 about 95 % (reference 0.5)
    assert abs(model.hearprob_[0, 0] - rate[0]) < abs(REF_HEAR[0, 0] - rate[0]) / 3
    assert abs(model.hearprob_[0, 1] - rate[1]) < abs(REF_HEAR[0, 1] - rate[1]) / 3
    # rooms the oracle never saw keep the reference's
    np.testing.assert_array_equal(model.hearprob_[1:], REF_HEAR[1:])


def test_adaptive_hearing_is_the_documented_map_blend() -> None:
    x = np.array([[-58.0, NAN], [NAN, NAN], [-56.0, -81.0], [-57.0, NAN]])
    ev = PlayEvidence(x, np.array([0, 0, 0, NO]))
    kappa, cap = 20.0, 100.0
    new = AdaptiveUpdate(hear_room_prior=kappa, play_mass_cap=cap, em_iterations=1,
                         transition_prior=None).update(_model(), ev)
    scale = cap / (3 + cap)  # three camera windows in room 0, capped
    for k, heard in enumerate((2, 1)):
        expect = (heard * scale + kappa * REF_HEAR[0, k]) / (3 * scale + kappa)
        assert new.hearprob_[0, k] == pytest.approx(expect, rel=1e-12)


def test_adaptive_prior_limits() -> None:
    rate = _observed_rate(4)
    kept = _learn(AdaptiveUpdate(hear_room_prior=math.inf), 4)
    np.testing.assert_array_equal(kept.hearprob_, REF_HEAR)  # inf: the reference, exactly
    strong = _learn(AdaptiveUpdate(hear_room_prior=1e9), 4)
    np.testing.assert_allclose(strong.hearprob_, REF_HEAR, atol=1e-6)
    empirical = _learn(AdaptiveUpdate(hear_room_prior=1e-9, play_mass_cap=math.inf,
                                      forget=1.0), 4)
    np.testing.assert_allclose(empirical.hearprob_[0], rate, atol=1e-6)


def test_adaptive_a_silent_ap_says_nothing_about_its_hearing() -> None:
    rng = np.random.default_rng(3)
    ev = _play(rng, 0, (0.8, 0.8))
    x = ev.rss_dbm.copy()
    x[:, 1] = NAN  # AP 1 off for the whole play: the engine leaves it out, so does learning
    model = AdaptiveUpdate(hear_room_prior=1.0).update(_model(), PlayEvidence(x, ev.oracle_states))
    assert model.hearprob_[0, 1] == REF_HEAR[0, 1]
    assert model.hearprob_[0, 0] != REF_HEAR[0, 0]


def test_adaptive_unlabelled_play_changes_nothing() -> None:
    rng = np.random.default_rng(4)
    method = AdaptiveUpdate(hear_room_prior=10.0)
    model = method.update(_model(), _play(rng, 0, (0.3, 0.9)))
    state = method.get_state()
    assert method.update(model, _play(rng, 1, (0.1, 0.1), camera=False)) is model
    after = method.get_state()
    assert set(after) == set(state)
    assert all(np.array_equal(state[k], after[k], equal_nan=True) for k in state)


def test_adaptive_state_round_trip_keeps_the_hearing_counts() -> None:
    method = AdaptiveUpdate(hear_room_prior=10.0)
    model = _learn(method, 3)
    state = method.get_state()
    assert {"heard", "listened", "ref_hearprob"} <= set(state)
    assert state["listened"][0].sum() > 0 and (state["heard"] <= state["listened"]).all()
    restored = AdaptiveUpdate(hear_room_prior=10.0)
    restored.set_state(state)
    again = restored.get_state()
    assert set(again) == set(state)
    assert all(np.array_equal(state[k], again[k], equal_nan=True) for k in state)
    np.testing.assert_array_equal(restored.current_model().hearprob_, model.hearprob_)
    ev = _play(np.random.default_rng(9), 2, (0.2, 0.2))
    np.testing.assert_array_equal(method.update(model, ev).hearprob_,
                                  restored.update(model, ev).hearprob_)


def test_adaptive_state_without_hearing_counts_loads_as_not_learned() -> None:
    method = AdaptiveUpdate(hear_room_prior=10.0)
    _learn(method, 2)
    state = method.get_state()
    old = {k: v for k, v in state.items() if k not in ("heard", "listened")}
    restored = AdaptiveUpdate(hear_room_prior=10.0)
    restored.set_state(old)  # a state written before the counts were kept
    np.testing.assert_array_equal(restored.get_state()["listened"], np.zeros((3, 2)))
    np.testing.assert_array_equal(restored.current_model().hearprob_, REF_HEAR)


@pytest.mark.parametrize("change, match", [
    (lambda s: s.pop("heard"), "heard and listened"),
    (lambda s: s.pop("ref_hearprob"), "heard and listened"),
    (lambda s: s.update(heard=-s["listened"] - 1.0), "must be >= 0"),
    (lambda s: s.update(heard=s["listened"] + 1.0), "must not exceed"),
    (lambda s: s.update(listened=np.zeros((2, 2))), r"finite \(3, 2\) array"),
])
def test_adaptive_damaged_hearing_state_is_refused(change, match: str) -> None:  # type: ignore[no-untyped-def]
    method = AdaptiveUpdate(hear_room_prior=10.0)
    _learn(method, 1)
    state = dict(method.get_state())
    change(state)
    with pytest.raises(GreenlocError, match=match):
        AdaptiveUpdate().set_state(state)


def test_adaptive_learned_hearing_round_trips_the_state_file(tmp_path: Path) -> None:
    method = make_update_method("adaptive", hear_room_prior=10.0)
    loc = AdaptiveLocaliser(_model(), COORDS_M, method=method)
    rng = np.random.default_rng(11)
    for room in (0, 1, 0):
        ev = _play(rng, room, (0.2, 0.9))
        loc.process(ev.rss_dbm, oracles_on=True, oracle_states=ev.oracle_states)
    assert not np.array_equal(loc.model.hearprob_, REF_HEAR)
    save_state(tmp_path / "s.npz", LocaliserState(loc))
    back = load_state(tmp_path / "s.npz").localiser
    assert isinstance(back.method, AdaptiveUpdate) and back.method.hear_room_prior == 10.0
    np.testing.assert_array_equal(back.model.hearprob_, loc.model.hearprob_)
    state, again = loc.method.get_state(), back.method.get_state()
    assert set(state) == set(again)
    assert all(np.array_equal(state[k], again[k], equal_nan=True) for k in state)
    ev = _play(rng, 2, (0.5, 0.5))
    for one in (loc, back):
        one.process(ev.rss_dbm, oracles_on=True, oracle_states=ev.oracle_states)
    np.testing.assert_array_equal(back.model.hearprob_, loc.model.hearprob_)


def test_adaptive_ignore_is_unchanged_by_the_hearing_option() -> None:
    plain = _model(hearing=False)
    out = [_learn(AdaptiveUpdate(hear_room_prior=k), 3, model=plain) for k in (math.inf, 1.0)]
    assert out[0].hearing is None and out[1].hearing is None
    for name in ("startprob_", "transmat_", "means_", "stds_"):
        np.testing.assert_array_equal(getattr(out[0], name), getattr(out[1], name))
    method = AdaptiveUpdate(hear_room_prior=1.0)
    _learn(method, 1, model=plain)
    assert not {"heard", "listened", "ref_hearprob"} & set(method.get_state())


def test_adaptive_hear_room_prior_is_checked() -> None:
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(GreenlocError, match="hear_room_prior must be positive"):
            AdaptiveUpdate(hear_room_prior=bad)


# ---------------------------------------------------------------------- paper
def test_paper_blends_the_play_rate_with_the_documented_weight() -> None:
    x = np.array([[-58.0, NAN], [NAN, NAN], [-56.0, -81.0], [-57.0, NAN]])
    labels = np.array([0, 0, 0, NO])
    kappa, w = 6.0, 0.7
    new = weighted_update(_model(), x, labels=labels,
                          config=ReestimationConfig(weight=w, hear_pseudocounts=kappa))
    wh = w * 3 / (3 + kappa)
    for k, heard in enumerate((2, 1)):
        expect = (1 - wh) * REF_HEAR[0, k] + wh * heard / 3
        assert new.hearprob_[0, k] == pytest.approx(expect, rel=1e-12)
    np.testing.assert_array_equal(new.hearprob_[1:], REF_HEAR[1:])
    plain = weighted_update(_model(), x, labels=labels,
                            config=ReestimationConfig(weight=w, hear_pseudocounts=0.0))
    assert plain.hearprob_[0, 0] == pytest.approx(0.3 * 0.9 + 0.7 * 2 / 3, rel=1e-12)


def test_paper_moves_hearing_toward_the_oracle_rate() -> None:
    rate = _observed_rate(10)
    model = _learn(PaperUpdate(ReestimationConfig(hear_pseudocounts=30.0)), 10)
    assert abs(model.hearprob_[0, 0] - rate[0]) < abs(REF_HEAR[0, 0] - rate[0]) / 3
    assert abs(model.hearprob_[0, 1] - rate[1]) < abs(REF_HEAR[0, 1] - rate[1]) / 3


def test_paper_prior_limits() -> None:
    kept = _learn(PaperUpdate(ReestimationConfig(hear_pseudocounts=math.inf)), 3)
    np.testing.assert_array_equal(kept.hearprob_, REF_HEAR)
    strong = _learn(PaperUpdate(ReestimationConfig(hear_pseudocounts=1e12)), 3)
    np.testing.assert_allclose(strong.hearprob_, REF_HEAR, atol=1e-8)
    rng = np.random.default_rng(0)
    ev = _play(rng, 0, (0.3, 0.95))
    full = weighted_update(_model(), ev.rss_dbm, labels=ev.oracle_states,
                           config=ReestimationConfig(weight=1.0, hear_pseudocounts=1e-12))
    np.testing.assert_allclose(full.hearprob_[0], (~np.isnan(ev.rss_dbm)).mean(axis=0),
                               atol=1e-9)


def test_paper_unlabelled_play_changes_nothing() -> None:
    rng = np.random.default_rng(2)
    model = _model()
    method = PaperUpdate(ReestimationConfig(hear_pseudocounts=0.0))
    assert method.update(model, _play(rng, 0, (0.1, 0.1), camera=False)) is model


def test_paper_ignore_is_unchanged_by_the_hearing_option() -> None:
    rng = np.random.default_rng(8)
    ev = _play(rng, 1, (0.5, 0.5))
    out = [weighted_update(_model(hearing=False), ev.rss_dbm, labels=ev.oracle_states,
                           config=ReestimationConfig(hear_pseudocounts=k))
           for k in (math.inf, 0.0)]
    assert out[0].hearing is None and out[1].hearing is None
    for name in ("startprob_", "transmat_", "means_", "stds_"):
        np.testing.assert_array_equal(getattr(out[0], name), getattr(out[1], name))


def test_paper_hear_pseudocounts_is_checked() -> None:
    with pytest.raises(GreenlocError, match="hear_pseudocounts must be >= 0"):
        ReestimationConfig(hear_pseudocounts=-1.0)


# ------------------------------------------------------------------- options
def test_the_options_go_through_the_registry_and_the_method_table() -> None:
    adaptive = make_update_method("adaptive", hear_room_prior=50.0)
    assert isinstance(adaptive, AdaptiveUpdate) and adaptive.options()["hear_room_prior"] == 50.0
    paper = make_update_method("paper", hear_pseudocounts=300.0)
    assert isinstance(paper, PaperUpdate) and paper.options()["hear_pseudocounts"] == 300.0
    check_method("adaptive", {"hear_room_prior": math.inf}, "[method]")
    check_method("paper", {"hear_pseudocounts": 30.0}, "method_options")
    with pytest.raises(GreenlocError, match=r"\[method\]: hear_room_prior must be a number"):
        check_method("adaptive", {"hear_room_prior": "big"}, "[method]")
    with pytest.raises(GreenlocError, match=r"method_options: .*hear_room_prior must be"):
        check_method("adaptive", {"hear_room_prior": 0.0}, "method_options")


# ------------------------------------------------------------------ property
@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0), st.floats(0.0, 1.0),
       st.sampled_from([1e-6, 1.0, 30.0, 1e6]), st.booleans())
def test_hearing_stays_strictly_inside_zero_one(seed: int, h0: float, h1: float,
                                                prior: float, soft: bool) -> None:
    rng = np.random.default_rng(seed)
    methods = [AdaptiveUpdate(hear_room_prior=prior),
               PaperUpdate(ReestimationConfig(weight=1.0, hear_pseudocounts=prior / 1e6),
                           label_mode="soft" if soft else "hard")]
    for method in methods:
        model = _model()
        for _ in range(4):
            ev = _play(rng, int(rng.integers(0, 3)), (h0, h1), n=int(rng.integers(1, 40)))
            labels = np.where(rng.random(ev.oracle_states.shape[0]) < 0.7, ev.oracle_states, NO)
            model = method.update(model, PlayEvidence(ev.rss_dbm, labels))
            p = model.hearprob_
            assert np.isfinite(p).all()
            assert (p >= HEAR_EPS).all() and (p <= 1 - HEAR_EPS).all()
            assert (p > 0).all() and (p < 1).all()


# ------------------------------------------------------------------- new APs
def _model_with_new_ap() -> GaussianHMM:
    """AP 1 never heard in training: a NaN column, its hearing the house rate."""
    model = _model()
    means = MEANS.copy()
    means[:, 1] = NAN
    hear = REF_HEAR.copy()
    hear[:, 1] = 0.01
    return model.with_params(means=means, hearprob=hear)


@pytest.mark.parametrize("hear", [0.6, 1.0])
def test_paper_a_new_ap_starts_from_the_play_house_rate(hear: float) -> None:
    rng = np.random.default_rng(12)
    ev = _play(rng, 0, (0.9, hear))
    kappa, w = 30.0, 0.7
    new = weighted_update(_model_with_new_ap(), ev.rss_dbm, labels=ev.oracle_states,
                          config=ReestimationConfig(weight=w, hear_pseudocounts=kappa))
    heard = float((~np.isnan(ev.rss_dbm[:, 1])).sum())
    house = (heard + 1) / (60 + 2)  # Laplace-smoothed: a play always heard is not 1
    assert not np.isnan(new.means_[:, 1]).any()  # learned
    # the rooms without samples get the play's house-wide rate, room 0 its own rate
    # blended into it
    np.testing.assert_allclose(new.hearprob_[1:, 1], house, rtol=1e-12)
    wh = w * 60 / (60 + kappa)
    assert new.hearprob_[0, 1] == pytest.approx((1 - wh) * house + wh * heard / 60, rel=1e-12)
    assert new.hearprob_.max() < 1 - 1e-3  # a miss stays possible
    np.testing.assert_array_equal(new.hearprob_[:, 0][1:], REF_HEAR[1:, 0])


def test_adaptive_a_new_ap_starts_from_its_house_rate() -> None:
    rng = np.random.default_rng(13)
    method = AdaptiveUpdate(hear_room_prior=30.0, new_ap_rooms=1, new_ap_readings=0.0)
    model = _model_with_new_ap()
    for room, hear in ((0, 0.8), (1, 0.4)):
        model = method.update(model, _play(rng, room, (0.9, hear)))
    state = method.get_state()
    heard, listened = state["heard"][:, 1], state["listened"][:, 1]
    house = (heard.sum() + 1) / (listened.sum() + 2)
    expect = (heard + 30.0 * house) / (listened + 30.0)
    np.testing.assert_allclose(model.hearprob_[:, 1], expect, rtol=1e-12)
    assert model.hearprob_[2, 1] == pytest.approx(house)  # a room no oracle saw
    assert not np.isnan(model.means_[:, 1]).any()
