"""The peers, room accuracy in the SPHERE records, and the leave-one-out scenario."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.evaluation import room_accuracies
from greenloc.experiments.peers import MISSING_DBM, NearestReceiver, features, fit_peers
from greenloc.experiments.validation import (
    LEAVE_ONE_OUT,
    ValidationData,
    load_validation_data,
    run_validation_run,
    scenario_config,
    split_for_run,
)
from greenloc.geometry import distance_matrix_m, mean_distance_m
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import NO_LABEL
from greenloc.records import PEER_NAMES, VALIDATION

NAN = float("nan")


def test_room_accuracy_counts_labelled_windows_only() -> None:
    truth = np.array([0, 1, NO_LABEL, 2])
    shares = room_accuracies([np.array([0, 2, 1, 2]), np.array([0])],
                             [truth, np.array([NO_LABEL])])
    assert shares[0] == 2 / 3
    assert np.isnan(shares[1])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=6), st.integers(0, 2**32 - 1))
def test_room_accuracies_are_each_plays_share(lengths: list[int], seed: int) -> None:
    rng = np.random.default_rng(seed)
    truth = [rng.integers(NO_LABEL, 4, n) for n in lengths]
    predicted = [rng.integers(0, 4, n) for n in lengths]
    for share, p, t in zip(room_accuracies(predicted, truth), predicted, truth, strict=True):
        labelled = t != NO_LABEL
        n = int(labelled.sum())
        expected = (p[labelled] == t[labelled]).sum() / n if n else np.nan
        np.testing.assert_array_equal(share, expected)  # bit for bit, NaN alike


def test_features_put_a_missing_reading_at_minus_110() -> None:
    np.testing.assert_array_equal(features(np.array([[-50.0, NAN]])), [[-50.0, MISSING_DBM]])


def test_nearest_receiver_learns_the_room_of_each_strongest_ap() -> None:
    x = np.array([[-50.0, -80.0], [-52.0, NAN], [-90.0, -40.0], [-85.0, -45.0], [NAN, NAN]])
    y = np.array([2, 2, 0, 0, 0])
    rule = NearestReceiver(3).fit(x, y)
    np.testing.assert_array_equal(rule.room_of_ap, [2, 0])
    np.testing.assert_array_equal(rule.predict(np.array([[-60.0, -70.0], [NAN, -60.0],
                                                         [NAN, NAN]])), [2, 0, 0])


def test_peers_are_deterministic_and_ignore_unlabelled_windows() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(-70.0, 5.0, (200, 3))
    x[rng.random(x.shape) < 0.2] = NAN
    y = rng.integers(-1, 3, 200)
    one = fit_peers([x], [y], 3, seed=4)
    two = fit_peers([x], [y], 3, seed=4)
    assert one.names == PEER_NAMES
    for name in one.names:
        np.testing.assert_array_equal(one.predict(name, x), two.predict(name, x))
        assert set(np.unique(one.predict(name, x))) <= {0, 1, 2}


def test_leave_one_out_tests_each_recording_once_per_cycle(data: ValidationData) -> None:
    cfg = scenario_config(LEAVE_ONE_OUT)
    names = sorted(data.names)
    splits = [split_for_run(data.names, cfg, r) for r in range(2 * len(names))]
    assert [test for _, test in splits[: len(names)]] == [[n] for n in names]
    for train, test in splits:
        assert sorted(train + test) == sorted(data.names) and test[0] not in train
    assert splits[len(names)] == splits[0]


def test_records_hold_accuracy_and_peers_on_the_same_windows(data: ValidationData) -> None:
    cfg = ValidationConfig(runs=1, seed=3, policies=("greedy", "softmax"))
    rec = run_validation_run(data, cfg, 0)
    assert list(rec.columns) == VALIDATION.names
    labelled = rec[rec["n_labelled"] > 0]
    for col in ("acc_control", "acc_reinforced", "acc_reinforced_rss", "acc_underlying",
                *(f"acc_{p}" for p in PEER_NAMES), *(f"err_{p}_m" for p in PEER_NAMES)):
        values = labelled[col].to_numpy(dtype=float)
        assert np.isfinite(values).all(), col
        if col.startswith("acc_"):
            assert ((values >= 0) & (values <= 1)).all(), col
    assert rec.loc[rec["n_labelled"] == 0, "acc_control"].isna().all()
    # the peers do not depend on the policy; a perfect accuracy means no error
    per_policy = [g["acc_forest"].to_numpy() for _, g in rec.groupby("policy")]
    np.testing.assert_array_equal(per_policy[0], per_policy[1])
    perfect = labelled[labelled["acc_control"] == 1.0]
    assert (perfect["err_control_m"] == 0.0).all()


def test_control_accuracy_is_that_of_the_model_decoded_by_hand(data: ValidationData) -> None:
    cfg = ValidationConfig(runs=1, seed=3, policies=("greedy",))
    rec = run_validation_run(data, cfg, 0)
    from greenloc.experiments.validation import make_run

    setup = make_run(data, cfg, 0)
    loc = AdaptiveLocaliser(setup.control, data.coords_m)
    play = setup.stream.play(1)
    pred = loc.localise(play.rss_dbm)[0]
    row = rec[rec["play"] == 1].iloc[0]
    assert row["acc_control"] == pytest.approx(room_accuracies([pred], [play.true_states])[0])
    assert row["err_control_m"] == pytest.approx(
        mean_distance_m(distance_matrix_m(data.coords_m), pred, play.true_states))


def test_leave_one_out_runs_weight_every_recording_evenly(data: ValidationData) -> None:
    from dataclasses import replace

    from greenloc.errors import GreenlocError
    from greenloc.experiments.validation import balanced_config, check_config_on_data

    n = len(data.names)
    cfg = balanced_config(LEAVE_ONE_OUT, ValidationConfig(runs=2 * n + 1), n)
    assert cfg.scenario == LEAVE_ONE_OUT and cfg.runs == 3 * n
    tested = [split_for_run(data.names, cfg, r)[1][0] for r in range(cfg.runs)]
    assert all(tested.count(name) == 3 for name in data.names)
    check_config_on_data(data, cfg)
    with pytest.raises(GreenlocError, match=f"multiple of {n}.*--runs {2 * n} or {3 * n}"):
        check_config_on_data(data, replace(cfg, runs=2 * n + 1))
    with pytest.raises(GreenlocError, match=f"--runs {n}$"):
        check_config_on_data(data, replace(cfg, runs=n - 1))
    check_config_on_data(data, ValidationConfig(runs=2 * n + 1))  # other scenarios: any runs


def test_leave_one_out_on_its_default_runs_rounds_them_up(sphere_dir: Path) -> None:
    from greenloc.experiments.validation import load_balanced_study, scenario_config

    n = len(load_validation_data(sphere_dir).names)
    cfg, loaded = load_balanced_study(sphere_dir, scenario_config(LEAVE_ONE_OUT))
    assert cfg.runs % n == 0 and 0 <= cfg.runs - ValidationConfig().runs < n
    assert loaded.data.names == load_validation_data(sphere_dir).names
