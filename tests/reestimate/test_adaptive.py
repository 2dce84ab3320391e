"""Tests of the adaptive update (MAP adaptation from accumulated oracle evidence)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc import GaussianHMM, GreenlocError
from greenloc.reestimate import AdaptiveUpdate, PlayEvidence, make_update_method

NO = -1
EARLIER = {"play_mass_cap": 100.0, "weak_weight": 1.0, "forget": 1.0}
"""The defaults before issue 23, for the tests of a mechanism that need their numbers."""


def _model(means: list[list[float]], std: float = 3.0, stay: float = 0.9) -> GaussianHMM:
    n = len(means)
    trans = np.full((n, n), (1 - stay) / (n - 1))
    np.fill_diagonal(trans, stay)
    stds = np.full((n, len(means[0])), std)
    return GaussianHMM.from_params(np.full(n, 1 / n), trans, means, stds)


def _three_rooms() -> GaussianHMM:
    return _model([[-60.0, -80.0], [-80.0, -60.0], [-70.0, -70.0]])


def _play(rng: np.random.Generator, means: np.ndarray, room: int, n: int = 60,
          std: float = 3.0, camera: bool = True) -> PlayEvidence:
    """A play of ``n`` windows in ``room``, camera-labelled unless ``camera=False``."""
    x = means[room] + std * rng.standard_normal((n, means.shape[1]))
    return PlayEvidence(x, np.full(n, room if camera else NO))


def _same_model(a: GaussianHMM, b: GaussianHMM) -> bool:
    return all(np.array_equal(getattr(a, p), getattr(b, p), equal_nan=True)
               for p in ("startprob_", "transmat_", "means_", "stds_"))


def test_registered_by_name() -> None:
    method = make_update_method("adaptive", room_prior=10.0)
    assert isinstance(method, AdaptiveUpdate)
    assert method.room_prior == 10.0


def test_one_camera_play_is_the_map_blend() -> None:
    ref = _three_rooms()
    x = np.array([[-58.0, -79.0], [-62.0, np.nan], [-56.0, -81.0]])
    ev = PlayEvidence(x, np.array([0, 0, 0]))
    kappa, cap = 30.0, 100.0
    new = AdaptiveUpdate(room_prior=kappa, play_mass_cap=cap, transition_prior=None).update(ref, ev)
    for k, readings in enumerate(([-58.0, -62.0, -56.0], [-79.0, -81.0])):
        n = len(readings) * cap / (len(readings) + cap)  # the play's capped mass
        total = sum(readings) * cap / (len(readings) + cap)
        expect = (kappa * ref.means_[0, k] + total) / (kappa + n)
        assert new.means_[0, k] == pytest.approx(expect, abs=1e-9)
    np.testing.assert_array_equal(new.means_[1:], ref.means_[1:])  # rooms without evidence
    np.testing.assert_array_equal(new.stds_, ref.stds_)  # standard deviations kept
    np.testing.assert_array_equal(new.transmat_, ref.transmat_)
    np.testing.assert_array_equal(ref.means_[0], [-60.0, -80.0])  # input left unchanged


def test_recovers_a_known_per_ap_offset_in_the_labelled_rooms() -> None:
    rng = np.random.default_rng(0)
    ref = _three_rooms()
    offset = np.array([4.0, -3.0])
    method = AdaptiveUpdate(room_prior=1.0)
    model = ref
    for _ in range(10):
        for room in range(3):
            ev = _play(rng, ref.means_ + offset, room)
            model = method.update(model, ev)
    np.testing.assert_allclose(model.means_ - ref.means_, np.tile(offset, (3, 1)), atol=0.5)


def test_the_offset_option_reaches_a_room_no_oracle_sees() -> None:
    rng = np.random.default_rng(1)
    ref = _three_rooms()
    offset = np.array([5.0, -4.0])
    method = AdaptiveUpdate(offset_prior=1.0)
    plain = AdaptiveUpdate()
    model = plain_model = ref
    for _ in range(10):
        for room in (0, 1):  # room 2 is never labelled
            ev = _play(rng, ref.means_ + offset, room)
            model = method.update(model, ev)
            plain_model = plain.update(plain_model, ev)
    np.testing.assert_allclose(model.means_[2] - ref.means_[2], offset, atol=0.7)
    np.testing.assert_array_equal(plain_model.means_[2], ref.means_[2])  # room-level only
    np.testing.assert_allclose(model.means_[:2] - ref.means_[:2], np.tile(offset, (2, 1)),
                               atol=0.7)


def test_guard_rejects_a_weak_update_that_hurts_the_camera_windows() -> None:
    # rooms A (-60) and B (-66) are close; the PIR wrongly claims B for A-like readings
    ref = _model([[-60.0], [-66.0]], std=3.0)
    rng = np.random.default_rng(2)
    x = -60.0 + 3.0 * rng.standard_normal((80, 1))
    labels = np.r_[np.zeros(20, dtype=np.int64), np.full(60, NO)]
    weak = np.zeros((80, 2))
    weak[20:] = [-30.0, 0.0]  # "B" for the 60 windows no camera saw
    ev = PlayEvidence(x, labels, weak)
    camera_only = AdaptiveUpdate(**{**EARLIER, "weak_weight": 0.0}).update(ref, ev)
    unguarded = AdaptiveUpdate(**EARLIER).update(ref, ev)
    guarded = AdaptiveUpdate(**EARLIER, guard=True, guard_tolerance=0.01).update(ref, ev)
    assert unguarded.means_[1, 0] > -64.0  # B dragged onto A's readings

    def camera_score(m: GaussianHMM) -> float:
        return float(np.log(m.predict_proba(x)[:20, 0]).mean())

    assert camera_score(unguarded) < camera_score(ref) - 0.03  # the harm the guard sees
    assert camera_score(camera_only) > camera_score(ref)
    assert _same_model(guarded, camera_only)  # the weak part was rejected
    assert guarded.means_[1, 0] == ref.means_[1, 0]


def test_guard_lets_a_harmless_update_through() -> None:
    rng = np.random.default_rng(3)
    ref = _three_rooms()
    ev = _play(rng, ref.means_ + 2.0, 0)
    weak = np.zeros((60, 3))
    weak[:, 0] = 0.5
    ev = PlayEvidence(ev.rss_dbm, ev.oracle_states, weak)
    assert _same_model(AdaptiveUpdate(guard=True).update(ref, ev),
                       AdaptiveUpdate().update(ref, ev))


def test_weak_evidence_teaches_a_room_without_camera() -> None:
    ref = _three_rooms()
    rng = np.random.default_rng(4)
    x = np.array([-72.0, -76.0]) + 2.0 * rng.standard_normal((60, 2))
    weak = np.zeros((60, 3))
    weak[:, 2] = 3.0
    ev = PlayEvidence(x, np.full(60, NO), weak)
    learned = AdaptiveUpdate().update(ref, ev)
    assert learned.means_[2, 1] < ref.means_[2, 1] - 1.0  # room 2 moved towards -76
    assert _same_model(AdaptiveUpdate(weak_weight=0.0).update(ref, ev), ref)


def test_no_evidence_returns_the_model_and_keeps_the_state() -> None:
    rng = np.random.default_rng(5)
    ref = _three_rooms()
    method = AdaptiveUpdate()
    ev = _play(rng, ref.means_, 0)
    model = method.update(ref, ev)
    state = method.get_state()
    silent = _play(rng, ref.means_, 1, camera=False)
    assert method.update(model, silent) is model
    after = method.get_state()
    assert all(np.array_equal(state[k], after[k]) for k in state)


def test_state_round_trip_is_bit_identical() -> None:
    rng = np.random.default_rng(6)
    ref = _model([[-60.0, -80.0, np.nan], [-80.0, -60.0, np.nan], [-70.0, -70.0, np.nan]])
    truth = np.array([[-61.0, -79.0, -70.0], [-78.0, -62.0, -85.0], [-70.0, -71.0, -80.0]])
    method = AdaptiveUpdate(offset_prior=50.0, guard=True)
    assert method.get_state() == {}
    model = ref
    for room in (0, 1, 2):
        ev = _play(rng, truth, room)
        weak = np.zeros((60, 3))
        weak[:, (room + 1) % 3] = 1.0
        model = method.update(model, PlayEvidence(ev.rss_dbm, ev.oracle_states, weak))
    state = method.get_state()
    restored = AdaptiveUpdate(offset_prior=50.0, guard=True)
    restored.set_state(state)
    again = restored.get_state()
    assert set(again) == set(state)
    assert all(np.array_equal(state[k], again[k], equal_nan=True) for k in state)
    assert _same_model(restored.current_model(), method.current_model())
    ev = _play(rng, truth, 2)
    assert _same_model(method.update(model, ev), restored.update(model, ev))
    fresh = AdaptiveUpdate()
    fresh.set_state({})
    assert fresh.get_state() == {}


def test_reference_is_the_first_model_unless_given() -> None:
    rng = np.random.default_rng(7)
    ref = _three_rooms()
    method = AdaptiveUpdate()
    ev = _play(rng, ref.means_ + 3.0, 0)
    first = method.update(ref, ev)
    np.testing.assert_array_equal(method.get_state()["ref_means"], ref.means_)
    method.update(first, ev)  # the E-step model changes, the reference does not
    np.testing.assert_array_equal(method.get_state()["ref_means"], ref.means_)
    given_ref = AdaptiveUpdate(reference=ref)
    assert _same_model(given_ref.current_model(), ref)
    with pytest.raises(GreenlocError, match="no reference yet"):
        AdaptiveUpdate().current_model()


def test_new_ap_enters_once_three_rooms_know_it_with_one_shared_std() -> None:
    rng = np.random.default_rng(8)
    ref = _model([[-60.0, np.nan], [-80.0, np.nan], [-70.0, np.nan], [-90.0, np.nan]])
    truth = np.array([[-60.0, -65.0], [-80.0, -85.0], [-70.0, -75.0], [-90.0, -95.0]])
    # 3 rooms with 60 effective readings each (a play gives 37.5)
    method = AdaptiveUpdate(**EARLIER, new_ap_readings=60.0)
    model = ref
    for room in (0, 0, 1, 1, 2):
        model = method.update(model, _play(rng, truth, room))
        assert np.all(np.isnan(model.means_[:, 1]))  # not enough rooms yet: left out
    model = method.update(model, _play(rng, truth, 2))
    col_mean, col_std = model.means_[:, 1], model.stds_[:, 1]
    assert np.all(np.isfinite(col_mean))
    assert np.all(col_std == col_std[0]) and col_std[0] > 5.0  # house-wide spread
    state = method.get_state()
    pooled = state["sum"][:, 1].sum() / state["mass"][:, 1].sum()
    assert col_mean[3] == pytest.approx(pooled)  # room 3, never seen: the house-wide mean
    np.testing.assert_allclose(col_mean[:3], truth[:3, 1], atol=2.5)  # learned rooms


def test_new_ap_never_heard_stays_out() -> None:
    ref = _model([[-60.0, np.nan], [-80.0, np.nan]])
    x = np.c_[-60.0 + np.random.default_rng(9).standard_normal(30), np.full(30, np.nan)]
    out = AdaptiveUpdate(new_ap_rooms=1, new_ap_readings=1.0).update(
        ref, PlayEvidence(x, np.zeros(30, dtype=np.int64)))
    assert np.all(np.isnan(out.means_[:, 1]))


def test_transitions_learn_from_camera_moves_and_keep_zeros() -> None:
    trans = np.array([[0.8, 0.2, 0.0], [0.1, 0.8, 0.1], [0.0, 0.2, 0.8]])
    ref = GaussianHMM.from_params(np.full(3, 1 / 3), trans,
                                  [[-60.0], [-70.0], [-80.0]], [[3.0], [3.0], [3.0]])
    labels = np.array([0, 0, 0, 0, 1, 1, 2, 2, NO, 0])  # no labelled move 2 -> 0
    x = np.array([[-60.0], [-60], [-61], [-59], [-70], [-71], [-80], [-79], [-70], [-60]])
    new = AdaptiveUpdate(transition_prior=1.0).update(ref, PlayEvidence(x, labels))
    np.testing.assert_allclose(new.transmat_.sum(axis=1), 1.0)
    assert new.transmat_[0, 2] == 0.0 and new.transmat_[2, 0] == 0.0
    # row 0: 3 stays and 1 move to 1 against one pseudo-move of the reference row
    np.testing.assert_allclose(new.transmat_[0], (trans[0] + [3.0, 1.0, 0.0]) / 5.0)
    frozen = AdaptiveUpdate(transition_prior=None).update(ref, PlayEvidence(x, labels))
    np.testing.assert_array_equal(frozen.transmat_, trans)


@pytest.mark.parametrize("options", [
    {"room_prior": 0.0}, {"room_prior": math.inf}, {"play_mass_cap": -1.0},
    {"new_ap_prior": 0.0}, {"transition_prior": -1.0}, {"weak_weight": math.nan},
    {"em_iterations": 0}, {"offset_prior": 0.0}, {"guard_tolerance": -0.1},
    {"new_ap_rooms": 0}, {"new_ap_readings": -1.0},
])
def test_bad_options(options: dict[str, float]) -> None:
    with pytest.raises(GreenlocError):
        AdaptiveUpdate(**options)  # type: ignore[arg-type]


def test_bad_evidence_and_state() -> None:
    ref = _three_rooms()
    method = AdaptiveUpdate()
    with pytest.raises(GreenlocError, match="rss_dbm"):
        method.update(ref, PlayEvidence(np.zeros((4, 3)), np.zeros(4, dtype=np.int64)))
    with pytest.raises(GreenlocError, match="oracle_states"):
        method.update(ref, PlayEvidence(np.zeros((4, 2)), np.full(4, 3)))
    with pytest.raises(GreenlocError, match="weak_loglik"):
        method.update(ref, PlayEvidence(np.zeros((4, 2)), np.zeros(4, dtype=np.int64),
                                        np.zeros((4, 2))))
    with pytest.raises(GreenlocError, match="reference"):
        AdaptiveUpdate(reference=_model([[-60.0], [-70.0]])).update(
            ref, PlayEvidence(np.zeros((4, 2)), np.zeros(4, dtype=np.int64)))
    with pytest.raises(GreenlocError, match="holds"):
        method.set_state({"mass": np.zeros((3, 2))})
    good = AdaptiveUpdate(reference=ref).get_state()
    with pytest.raises(GreenlocError, match="mass"):
        method.set_state({**good, "mass": np.zeros((2, 2))})
    with pytest.raises(GreenlocError, match=">= 0"):
        method.set_state({**good, "moves": -np.ones((3, 3))})


@st.composite
def _scenario(draw: st.DrawFn) -> tuple[GaussianHMM, list[PlayEvidence], bool]:
    n = draw(st.integers(2, 4))
    m = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    means = rng.uniform(-100, -50, (n, m))
    nan_col = draw(st.booleans()) and m > 1
    if nan_col:
        means[:, -1] = np.nan
    trans = rng.dirichlet(np.ones(n), size=n)
    ref = GaussianHMM.from_params(np.full(n, 1 / n), trans, means, rng.uniform(1, 10, (n, m)))
    plays = []
    for _ in range(draw(st.integers(1, 4))):
        t = int(rng.integers(1, 30))
        x = rng.uniform(-105, -45, (t, m))
        x[rng.random((t, m)) < 0.4] = np.nan
        labels = np.where(rng.random(t) < 0.5, rng.integers(0, n, t), NO)
        weak = None
        if rng.random() < 0.6:
            weak = np.where(rng.random((t, 1)) < 0.5, rng.normal(0, 3, (t, n)), 0.0)
        plays.append(PlayEvidence(x, labels.astype(np.int64), weak))
    return ref, plays, draw(st.booleans())


@settings(max_examples=60, deadline=None)
@given(_scenario())
def test_properties_of_the_adapted_model(scenario: tuple[GaussianHMM, list[PlayEvidence],
                                                         bool]) -> None:
    ref, plays, guard = scenario
    method = AdaptiveUpdate(guard=guard, offset_prior=10.0 if guard else None, new_ap_rooms=1,
                            new_ap_readings=1.0)
    model = ref
    for ev in plays:
        model = method.update(model, ev)
        np.testing.assert_allclose(model.transmat_.sum(axis=1), 1.0, atol=1e-9)
        assert (model.transmat_ >= 0).all()
        assert np.all(np.isfinite(model.stds_)) and (model.stds_ > 0).all()
        nan_cols = np.isnan(model.means_).all(axis=0)
        assert not np.isnan(model.means_[:, ~nan_cols]).any()  # no partial NaN column
        assert not (nan_cols & ~np.isnan(ref.means_[0])).any()  # known APs stay known
        known_rooms = (method.get_state()["mass"] >= method.new_ap_readings).sum(axis=0)
        assert not (nan_cols & (known_rooms >= method.new_ap_rooms)).any()  # learned when due
    restored = AdaptiveUpdate(guard=guard, offset_prior=10.0 if guard else None, new_ap_rooms=1,
                              new_ap_readings=1.0)
    restored.set_state(method.get_state())
    assert _same_model(restored.current_model(), method.current_model())


def test_forget_scales_the_statistics_before_each_play() -> None:
    rng = np.random.default_rng(11)
    ref = _three_rooms()
    plays = [_play(rng, ref.means_ + 5.0, 0), _play(rng, ref.means_ - 5.0, 0)]
    whole, forgetful = AdaptiveUpdate(forget=1.0), AdaptiveUpdate(forget=0.5)
    for ev in plays:
        whole.update(ref, ev)
        forgetful.update(ref, ev)
    kept, halved = whole.get_state(), forgetful.get_state()
    first = AdaptiveUpdate(forget=1.0)
    first.update(ref, plays[0])
    for key in ("mass", "sum", "sumsq", "moves"):
        np.testing.assert_allclose(halved[key], kept[key] - 0.5 * first.get_state()[key])
    # the later play counts more: room 0's mean sits nearer its readings
    assert forgetful.current_model().means_[0, 0] < whole.current_model().means_[0, 0]


def test_gate_serves_the_reference_while_the_adapted_model_forecasts_worse() -> None:
    rng = np.random.default_rng(12)
    ref = _three_rooms()
    method = AdaptiveUpdate(gate=True, room_prior=1.0, play_mass_cap=math.inf,
                            transition_prior=None)
    # a wrong camera label teaches room 0 room 1's readings
    wrong = PlayEvidence(_play(rng, ref.means_, 1).rss_dbm, np.zeros(60, dtype=np.int64))
    model = method.update(ref, wrong)
    assert not _same_model(model, ref)  # no fresh evidence against it yet
    assert method.get_state()["gate_score"][0] == 0.0
    model = method.update(model, _play(rng, ref.means_, 0))  # room 0 as it is: the
    assert method.get_state()["gate_score"][0] < 0          # adapted model forecast it worse
    assert _same_model(model, ref) and _same_model(method.current_model(), ref)
    restored = AdaptiveUpdate(gate=True)
    restored.set_state(method.get_state())
    assert restored.get_state()["gate_score"][0] == method.get_state()["gate_score"][0]
    legacy = {k: v for k, v in method.get_state().items() if k != "gate_score"}
    restored.set_state(legacy)
    assert restored.get_state()["gate_score"][0] == 0.0


def test_gate_keeps_a_model_that_forecasts_better() -> None:
    rng = np.random.default_rng(13)
    ref = _three_rooms()
    moved = ref.means_ + np.array([8.0, -8.0])  # the home's radio changed: AP levels moved
    method = AdaptiveUpdate(gate=True, room_prior=1.0)
    model = ref
    for room in (0, 1, 2) * 3:
        model = method.update(model, _play(rng, moved, room, std=5.0))
    assert method.get_state()["gate_score"][0] > 0
    np.testing.assert_allclose(model.means_, moved, atol=1.5)


def test_evidence_score_rewards_the_model_that_forecasts_the_oracles() -> None:
    from greenloc.reestimate.adaptive_guard import SCORE_FLOOR, evidence_score

    rng = np.random.default_rng(14)
    ref = _three_rooms()
    ev = _play(rng, ref.means_, 2)
    swapped = ref.with_params(means=ref.means_[[0, 2, 1]])
    assert evidence_score(ref, ev) > evidence_score(swapped, ev) >= math.log(SCORE_FLOOR)
    weak = np.zeros((60, 3))
    weak[:, 2] = 2.0
    silent_cam = PlayEvidence(ev.rss_dbm, np.full(60, NO), weak)
    assert evidence_score(ref, silent_cam) > evidence_score(swapped, silent_cam)
    assert evidence_score(ref, PlayEvidence(ev.rss_dbm, np.full(60, NO))) == 0.0


@pytest.mark.parametrize("options", [{"forget": 0.0}, {"forget": 1.5}, {"gate_forget": -0.1},
                                     {"gate_forget": math.nan}])
def test_bad_forgetting(options: dict[str, float]) -> None:
    with pytest.raises(GreenlocError, match="forget"):
        AdaptiveUpdate(**options)  # type: ignore[arg-type]


def test_forget_every_play_lets_a_lesson_fade_while_the_oracles_are_off() -> None:
    from greenloc.localiser import AdaptiveLocaliser

    rng = np.random.default_rng(15)
    ref = _three_rooms()
    coords = np.array([[0.0], [5.0], [10.0]])
    ev = _play(rng, ref.means_ + 6.0, 0)
    learned: dict[str, list[float]] = {}
    for every in ("s1-play", "play"):
        loc = AdaptiveLocaliser(ref, coords, method=AdaptiveUpdate(forget=0.5,
                                                                   forget_every=every))
        loc.process(ev.rss_dbm, oracles_on=True, oracle_states=ev.oracle_states)
        shifts = [float(loc.model.means_[0, 0] - ref.means_[0, 0])]
        for _ in range(3):  # S2 plays: nothing learned
            loc.process(ev.rss_dbm, oracles_on=False)
            shifts.append(float(loc.model.means_[0, 0] - ref.means_[0, 0]))
        learned[every] = shifts
    kept, faded = learned["s1-play"], learned["play"]
    assert kept[0] == faded[0] > 1.0
    assert kept[1:] == [kept[0]] * 3  # counted in S1 plays: the lesson stays
    assert faded[0] > faded[1] > faded[2] > faded[3] > 0.0  # counted in plays: it fades
    state = loc.method.get_state()
    restored = AdaptiveUpdate(forget=0.5, forget_every="play")
    restored.set_state(state)
    assert _same_model(restored.current_model(), loc.model)
    assert AdaptiveUpdate().elapse(ref) is ref  # nothing learned yet: unchanged
    with pytest.raises(GreenlocError, match="forget_every"):
        AdaptiveUpdate(forget_every="day")


def _numpy_means(settings: Any, ref: GaussianHMM, stats: dict[str, np.ndarray]) -> np.ndarray:
    """The adaptive update's MAP means as numpy array expressions (what the compiled pass
    must give, bit for bit)."""
    mu0, var0 = ref.means_, ref.stds_**2
    n, total = stats["mass"], stats["sum"]
    kappa = settings.room_prior
    known_mu0 = np.where(np.isnan(mu0), 0.0, mu0)
    resid = np.where(n > 0, total / np.where(n > 0, n, 1.0) - known_mu0, 0.0)
    offset = np.zeros(mu0.shape[1])
    if settings.offset_prior is not None:
        informs = mu0 > settings.offset_min_dbm
        prec = np.where(informs, n * kappa / (n + kappa) / var0, 0.0)
        typical = 1.0 / var0.mean(axis=0)
        offset = (prec * resid).sum(axis=0) / (prec.sum(axis=0)
                                               + settings.offset_prior * typical)
        offset = np.where(np.isnan(mu0[0]), 0.0, offset)
    delta = n * (resid - offset) / (n + kappa)
    return np.asarray(mu0 + offset + delta, dtype=np.float64)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rooms=st.integers(1, 20), aps=st.integers(1, 14),
       room_prior=st.floats(0.1, 500.0), offset_prior=st.one_of(st.none(), st.floats(0.1, 1e3)),
       offset_min_dbm=st.floats(-100.0, -40.0))
def test_the_map_means_are_numpys_bit_for_bit(seed: int, rooms: int, aps: int,
                                              room_prior: float, offset_prior: float | None,
                                              offset_min_dbm: float) -> None:
    from greenloc.reestimate.adaptive_em import _means

    rng = np.random.default_rng(seed)
    means = rng.uniform(-95, -35, (rooms, aps))
    means[:, rng.random(aps) < 0.2] = np.nan
    ref = GaussianHMM.from_params(np.full(rooms, 1 / rooms), np.full((rooms, rooms), 1 / rooms),
                                  means, rng.uniform(1.0, 12.0, (rooms, aps)))
    mass = rng.random((rooms, aps)) * 50 * (rng.random((rooms, aps)) < 0.7)
    stats = {"mass": mass, "sum": mass * rng.uniform(-95, -35, (rooms, aps))}
    method = AdaptiveUpdate(room_prior=room_prior, offset_prior=offset_prior,
                            offset_min_dbm=offset_min_dbm)
    got = _means(method, ref, stats)
    assert got.tobytes() == _numpy_means(method, ref, stats).tobytes()
