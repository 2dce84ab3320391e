"""The starting-model fit without labels: EM over the oracles' evidence recovers the
rooms of a synthetic home; labels win where present; a location no oracle covers
keeps the house-wide prior; a motion sensor's silent windows within a stay are
learned as its reports where its stays pass the audit."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.localiser import FitSettings, fit_model_family, fit_starting_model
from greenloc.localiser.fitting import bracketed, stay_reliability, weak_reliability
from greenloc.observations import NO_LABEL

MEANS = np.array([[-50.0, -80.0, -70.0], [-80.0, -50.0, -70.0], [-70.0, -70.0, -50.0],
                  [-60.0, -60.0, -60.0]])
N, M = MEANS.shape


def _home() -> GaussianHMM:
    trans = np.full((N, N), 0.01)
    np.fill_diagonal(trans, 0.97)
    return GaussianHMM.from_params(np.full(N, 1 / N), trans / trans.sum(1, keepdims=True),
                                   MEANS, np.full((N, M), 3.0), hearprob=np.full((N, M), 0.9))


def _recordings(seed: int, n_rec: int = 2, n_windows: int = 2000
                ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray],
                           list[np.ndarray]]:
    """RSS, truth, cameras (rooms 0 and 1, 70 % of their windows) and a PIR (room 2,
    60 %, plus 5 % of false reports anywhere); room 3 no oracle covers."""
    rng = np.random.default_rng(seed)
    home = _home()
    rss, truth, cams, pirs = [], [], [], []
    for _ in range(n_rec):
        x, s = home.sample(n_windows, rng)
        cams.append(np.where((s <= 1) & (rng.random(s.size) < 0.7), s, NO_LABEL))
        pir = np.where((s == 2) & (rng.random(s.size) < 0.6), 2, NO_LABEL)
        pirs.append(np.where(rng.random(s.size) < 0.05, rng.integers(0, 3, s.size), pir))
        rss.append(x)
        truth.append(s)
    return rss, truth, cams, pirs


def _unlabelled(n: int) -> list[np.ndarray]:
    return [np.full(n, NO_LABEL, dtype=np.int64)]


def test_fit_without_labels_recovers_the_covered_rooms() -> None:
    rss, truth, cams, pirs = _recordings(0)
    none = [np.full(s.size, NO_LABEL) for s in truth]
    start = fit_starting_model(rss, none, pirs, N, FitSettings(), oracle_states=cams)
    np.testing.assert_allclose(start.model.means_[:3], MEANS[:3], atol=0.6)
    np.testing.assert_allclose(start.model.stds_[:3], 3.0, atol=0.5)
    np.testing.assert_allclose(start.model.hearprob_[:3], 0.9, atol=0.03)
    assert [e.source for e in start.evidence] == ["oracles", "oracles", "oracles", "prior"]
    assert start.unseen == [3]
    # the camera rooms get (about) their camera windows, the PIR room its share
    for room in (0, 1):
        cam_windows = sum(int((c == room).sum()) for c in cams)
        assert start.evidence[room].oracle_windows == pytest.approx(cam_windows, rel=0.1)
    # room 3: the house-wide Gaussian of every window
    x = np.concatenate(rss)
    np.testing.assert_allclose(start.model.means_[3], np.nanmean(x, axis=0))
    np.testing.assert_allclose(start.model.stds_[3], np.nanstd(x, axis=0))
    # the weak table learned that the PIR's report of room 2 means room 2
    assert start.weak_table is not None
    assert np.exp(start.weak_table[2, 2]) > 0.9
    # a model from the oracles decodes the covered rooms as well as one from labels
    labelled = fit_starting_model(rss, truth, pirs, N, FitSettings())
    covered = [s <= 2 for s in truth]

    def accuracy(model: GaussianHMM) -> float:
        return float(np.mean(np.concatenate([(model.predict(xx) == s)[c] for xx, s, c
                                             in zip(rss, truth, covered, strict=True)])))
    assert accuracy(start.model) > accuracy(labelled.model) - 0.01 > 0.95


def test_labels_win_and_every_recording_labelled_is_the_supervised_fit() -> None:
    rss, truth, cams, pirs = _recordings(1, n_rec=1)
    wrong = [np.where(c != NO_LABEL, (c + 1) % N, NO_LABEL) for c in cams]
    start = fit_starting_model(rss, truth, pirs, N, FitSettings(), oracle_states=wrong)
    family = fit_model_family(rss, truth, N, FitSettings())
    for attr in ("means_", "stds_", "transmat_", "startprob_", "hearprob_"):
        np.testing.assert_array_equal(getattr(start.model, attr), getattr(family, attr))
    counts = [int(((truth[0] == j) & ~np.isnan(rss[0]).all(axis=1)).sum()) for j in range(N)]
    assert [e.label_windows for e in start.evidence] == counts
    assert {e.source for e in start.evidence} == {"labels"}


def test_a_mix_uses_the_labels_of_one_and_the_oracles_of_the_other() -> None:
    rss, truth, cams, pirs = _recordings(2)
    # the first recording is labelled in room 3 only, the second has no labels
    labels = [np.where(truth[0] == 3, 3, NO_LABEL), np.full(truth[1].size, NO_LABEL)]
    no_cam = [np.full(truth[0].size, NO_LABEL), cams[1]]
    start = fit_starting_model(rss, labels, pirs, N, FitSettings(), oracle_states=no_cam)
    np.testing.assert_allclose(start.model.means_, MEANS, atol=0.8)
    sources = [e.source for e in start.evidence]
    # room 3: its labels, and the PIR's false reports while the person was there
    assert sources == ["oracles", "oracles", "oracles", "labels+oracles"]
    heard = ~np.isnan(rss[0]).all(axis=1)
    assert start.evidence[3].label_windows == int(((truth[0] == 3) & heard).sum())


def test_nothing_to_fit_on_and_bad_arrays_are_refused() -> None:
    x = np.full((10, M), -60.0)
    with pytest.raises(GreenlocError, match="nothing to fit on"):
        fit_starting_model([x], _unlabelled(10), _unlabelled(10), N)
    # a PIR alone is no evidence when the weak sensors are not modelled
    pir = [np.full(10, 2, dtype=np.int64)]
    with pytest.raises(GreenlocError, match="nothing to fit on"):
        fit_starting_model([x], _unlabelled(10), pir, N, FitSettings(weak_model="none"))
    with pytest.raises(GreenlocError, match="oracle_states must be"):
        fit_starting_model([x], _unlabelled(10), pir, N, oracle_states=[np.full(10, N)])
    with pytest.raises(GreenlocError, match="one of each per recording"):
        fit_starting_model([x, x], _unlabelled(10), pir, N)


def test_weak_reliability_against_the_known_windows() -> None:
    # windows known in 0 (first half) and unknown (second half); location 1's
    # reports fall in the known windows as often as chance, location 2's never
    known = [np.array([0] * 50 + [NO_LABEL] * 50)]
    rng = np.random.default_rng(3)
    weak = np.full(100, NO_LABEL)
    weak[rng.choice(100, 40, replace=False)] = 1
    weak[np.arange(60, 100, 4)] = 2
    reliability = weak_reliability(known, [weak], 3)
    share_known = 0.5
    in_known = int((weak[:50] == 1).sum())
    assert reliability[1] == pytest.approx(max(0.0, 1 - in_known / (40 * share_known)))
    assert reliability[1] < 0.5
    assert reliability[2] == 1.0
    assert np.isnan(reliability[0])  # never reported


def test_the_audit_leaves_out_a_weak_sensor_no_better_than_chance() -> None:
    """A PIR for room 3 that fires at random (never seeing room 3): without the audit
    it would give room 3 the statistics of the rooms it fired in."""
    rss, truth, cams, pirs = _recordings(4)
    rng = np.random.default_rng(5)
    noisy = [np.where((p == NO_LABEL) & (rng.random(p.size) < 0.1), 3, p) for p in pirs]
    none = [np.full(s.size, NO_LABEL) for s in truth]
    start = fit_starting_model(rss, none, noisy, N, FitSettings(), oracle_states=cams)
    assert start.evidence[3].source == "prior" and not start.evidence[3].weak_used
    assert start.evidence[3].weak_reliability is not None
    assert start.evidence[3].weak_reliability < 0.5
    assert start.evidence[2].weak_used and start.evidence[2].source == "oracles"
    np.testing.assert_allclose(start.model.means_[:3], MEANS[:3], atol=0.6)


def test_a_path_loss_prior_from_the_positions_for_a_room_no_oracle_covers() -> None:
    """APs at known positions, rooms whose means follow a path loss: room 3, which no
    oracle covers, gets the path loss fitted on the three camera rooms."""
    coords = np.array([[0.0, 0, 1], [6, 0, 1], [0, 6, 1], [6, 6, 1]])
    aps = [(1.0, 1.0, 2.0), (7.0, 1.0, 2.0), (3.0, 7.0, 2.0)]
    dist = np.linalg.norm(coords[:, None, :] - np.array(aps)[None, :, :], axis=2)
    means = -45.0 - 25.0 * np.log10(np.maximum(dist, 1.0))
    trans = np.full((N, N), 0.01)
    np.fill_diagonal(trans, 0.97)
    home = GaussianHMM.from_params(np.full(N, 1 / N), trans / trans.sum(1, keepdims=True),
                                   means, np.full((N, M), 2.0), hearprob=np.full((N, M), 0.95))
    rng = np.random.default_rng(6)
    rss, cams, none, weak = [], [], [], []
    for _ in range(2):
        x, s = home.sample(2000, rng)
        rss.append(x)
        cams.append(np.where((s <= 2) & (rng.random(s.size) < 0.8), s, NO_LABEL))
        none.append(np.full(s.size, NO_LABEL))
        weak.append(np.full(s.size, NO_LABEL))
    start = fit_starting_model(rss, none, weak, N, FitSettings(), oracle_states=cams,
                               coords_m=coords, ap_positions_m=aps)
    assert start.prior == "path-loss" and start.unseen == [3]
    np.testing.assert_allclose(start.model.means_, means, atol=1.0)
    # the room's std is the APs' typical within-room spread, not the house-wide one
    np.testing.assert_allclose(start.model.stds_[3], 2.0, atol=0.3)
    # without the positions (or with an AP lacking one) the house-wide Gaussian
    house = fit_starting_model(rss, none, weak, N, FitSettings(), oracle_states=cams)
    assert house.prior == "house-wide"
    np.testing.assert_allclose(house.model.means_[3], np.nanmean(np.concatenate(rss), axis=0))
    partial = fit_starting_model(rss, none, weak, N, FitSettings(), oracle_states=cams,
                                 coords_m=coords, ap_positions_m=[aps[0], aps[1], None])
    np.testing.assert_allclose(partial.model.means_[3, :2], means[3, :2], atol=1.0)
    assert partial.model.means_[3, 2] == house.model.means_[3, 2]
    with pytest.raises(GreenlocError, match="ap_positions_m list one position"):
        fit_starting_model(rss, none, weak, N, oracle_states=cams, coords_m=coords,
                           ap_positions_m=aps[:2])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_windows=st.integers(5, 60),
       hard_share=st.floats(0.0, 0.9), weak_share=st.floats(0.0, 0.9))
def test_fit_from_any_evidence_is_a_valid_model(seed: int, n_windows: int, hard_share: float,
                                                weak_share: float) -> None:
    """Whatever the evidence: a valid model (stochastic rows, positive stds, hearing in
    (0, 1)), evidence no larger than the covered windows, reliabilities in [0, 1]."""
    rng = np.random.default_rng(seed)
    x = np.where(rng.random((n_windows, M)) < 0.2, np.nan, rng.normal(-65, 8, (n_windows, M)))
    hard = np.where(rng.random(n_windows) < hard_share, rng.integers(0, N, n_windows), NO_LABEL)
    weak = np.where(rng.random(n_windows) < weak_share, rng.integers(0, N, n_windows), NO_LABEL)
    if not ((hard != NO_LABEL) | (weak != NO_LABEL)).any():
        hard[0] = 0
    start = fit_starting_model([x], _unlabelled(n_windows), [weak], N, FitSettings(),
                               oracle_states=[hard])
    model = start.model
    model.check()
    np.testing.assert_allclose(model.transmat_.sum(axis=1), 1.0)
    assert (model.stds_ >= 1.0).all()
    assert ((model.hearprob_ > 0) & (model.hearprob_ < 1)).all()
    # the covered windows: reported, or within a stay the weak reports bracket; the
    # stays are bracketed by the reports the audit keeps, which may leave out every
    # report of some locations: the union over the locations it may leave out
    spoken = (hard != NO_LABEL) | (weak != NO_LABEL)
    for left_out in itertools.product([False, True], repeat=N):
        kept = np.where(np.array(left_out)[np.maximum(weak, 0)], NO_LABEL, weak)
        spoken |= bracketed(kept, hard) != NO_LABEL
    covered = int((spoken & ~np.isnan(x).all(axis=1)).sum())
    assert sum(e.oracle_windows for e in start.evidence) <= covered + 1e-6
    for e in start.evidence:
        assert e.weak_reliability is None or 0.0 <= e.weak_reliability <= 1.0


def test_the_chance_rate_of_the_audit_is_per_recording() -> None:
    """A labelled recording is known everywhere, an unlabelled one nowhere here: the
    reports of location 1 in the known one are all elsewhere (chance would put all of
    them there too), those in the other are not counted either way."""
    known = [np.zeros(100, dtype=np.int64), np.full(100, NO_LABEL)]
    weak = [np.where(np.arange(100) < 10, 1, NO_LABEL), np.where(np.arange(100) < 30, 1,
                                                                   NO_LABEL)]
    reliability = weak_reliability(known, weak, 3)
    assert reliability[1] == 0.0  # pooled, the rate would have made it 1 - 10 / 20


def test_bracketed_windows_lie_between_two_weak_reports_of_one_location() -> None:
    _ = NO_LABEL
    weak = np.array([_, 2, _, _, 2, _, 1, _, 1, 2, _, 2, _, 0, _, _, 0, _])
    hard = np.array([_, _, _, _, _, _, _, _, _, _, _, _, _, 0, _, 1, _, _])
    # 2 .. 2 brackets two windows, 1 .. 1 one, 2 2 nothing between; with the hard
    # reports, 0 (camera) .. 0 opens no bracket and the camera's 1 ends the last one
    assert bracketed(weak, hard).tolist() == [_, _, 2, 2, _, _, _, 1, _, _, 2, _,
                                              _, _, _, _, _, _]
    # without them, the weak reports of 0 bracket the camera's windows too
    assert bracketed(weak).tolist() == [_, _, 2, 2, _, _, _, 1, _, _, 2, _,
                                        _, _, 0, 0, _, _]
    assert (bracketed(np.full(4, NO_LABEL)) == NO_LABEL).all()


def _still_and_moving(seed: int, fire_share: float, n_rec: int = 2, n_windows: int = 3000
                      ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray],
                                 list[np.ndarray]]:
    """The home of :func:`_recordings` with a PIR in each camera room too (half their
    windows), but room 2's PIR sees movement only: it fires in ``fire_share`` of the
    room's windows, and while still (the other windows) the person is elsewhere in the
    room, 8 dB lower on AP 2."""
    rng = np.random.default_rng(seed)
    rss, truth, cams, pirs = [], [], [], []
    for _ in range(n_rec):
        x, s = _home().sample(n_windows, rng)
        moving = (s == 2) & (rng.random(s.size) < fire_share)
        x[(s == 2) & ~moving, 2] -= 8.0
        cams.append(np.where((s <= 1) & (rng.random(s.size) < 0.7), s, NO_LABEL))
        pirs.append(np.where(moving | ((s <= 1) & (rng.random(s.size) < 0.5)), s, NO_LABEL))
        rss.append(x)
        truth.append(s)
    return rss, truth, cams, pirs


def test_a_stay_between_two_motion_reports_teaches_its_still_windows_too() -> None:
    """A PIR that fires in a third of its room's windows: the room is learned from the
    silent windows of its stays too (as from the labels), not from the windows in which
    the person moves alone, 8 dB apart on AP 2."""
    rss, truth, cams, pirs = _still_and_moving(7, fire_share=0.3)
    reliability = stay_reliability(cams, pirs, N)
    assert reliability[2] > 0.9  # no camera sees the person between two room-2 reports
    none = [np.full(s.size, NO_LABEL) for s in truth]
    start = fit_starting_model(rss, none, pirs, N, FitSettings(), oracle_states=cams)
    labelled = fit_starting_model(rss, truth, pirs, N, FitSettings())
    x = np.concatenate(rss)
    fired = x[np.concatenate(pirs) == 2, 2]
    in_room = np.concatenate(truth) == 2
    assert start.model.means_[2, 2] == pytest.approx(labelled.model.means_[2, 2], abs=1.0)
    assert abs(start.model.means_[2, 2] - np.nanmean(fired)) > 3.0
    # the room's windows are (most of) its windows, not its reported third
    room_windows = int((in_room & ~np.isnan(x).all(axis=1)).sum())
    assert start.evidence[2].oracle_windows > 0.8 * room_windows
    assert start.evidence[2].oracle_windows > 2 * fired.size
    # and its still windows decode to it
    still = [(s == 2) & (p == NO_LABEL) for s, p in zip(truth, pirs, strict=True)]
    hits = np.concatenate([start.model.predict(xx)[m] == 2
                           for xx, m in zip(rss, still, strict=True)])
    assert hits.mean() > 0.9


def test_a_sensor_whose_silence_means_the_person_left_keeps_its_reports_alone() -> None:
    """A PIR that fires in every window of room 2: between its reports the person is
    away, in room 0 (seen by the camera) or in room 3 (seen by nothing). Its stays fail
    the audit, so the unseen visits to room 3 do not join room 2 as its reports."""
    _ = NO_LABEL
    weak_block = [2] * 5 + [_] * 5 + [2] * 5 + [_] * 5
    hard_block = [_] * 5 + [0, _, 0, _, 0] + [_] * 10
    room = np.array(([2] * 5 + [0] * 5 + [2] * 5 + [3] * 5) * 20)
    weak = [np.array(weak_block * 20)]
    hard = [np.array(hard_block * 20)]
    assert stay_reliability(hard, weak, N)[2] < 0.5
    rng = np.random.default_rng(8)
    level = np.array([-80.0, -70.0, -50.0, -65.0])[room]
    x = level[:, None] + rng.normal(0.0, 2.0, (room.size, M))
    start = fit_starting_model([x], _unlabelled(room.size), weak, N, FitSettings(),
                               oracle_states=hard)
    # room 2 has its 200 reported windows' mass and their level, not room 3's 100
    assert start.evidence[2].oracle_windows == pytest.approx(200.0, abs=2.0)
    assert start.model.means_[2, 0] == pytest.approx(-50.0, abs=0.5)


def test_stay_reliability_is_the_audit_of_the_bracketed_windows() -> None:
    rng = np.random.default_rng(9)
    known = [np.where(rng.random(300) < 0.5, rng.integers(0, 3, 300), NO_LABEL)]
    weak = [np.where(rng.random(300) < 0.2, rng.integers(0, 3, 300), NO_LABEL)]
    np.testing.assert_array_equal(stay_reliability(known, weak, 3),
                                  weak_reliability(known, [bracketed(weak[0])], 3))
