"""Scenario S (recordings streamed in sequence), the stream position and room accuracy
by kind of room in the records."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.evaluation import (
    accuracies_by_kind,
    labelled_by_kinds,
    room_accuracies,
    room_kinds,
)
from greenloc.experiments.validation import (
    SEQUENTIAL,
    ValidationData,
    balanced_config,
    check_config_on_data,
    run_validation_run,
    scenario_config,
    sequential_chains,
    split_for_run,
)
from greenloc.observations import NO_LABEL
from greenloc.records import ROOM_KINDS, VALIDATION

NAMES = [f"{i:05d}" for i in range(1, 9)]


def test_chains_put_every_recording_in_every_place_equally_often() -> None:
    chains = sequential_chains(NAMES)
    assert len(chains) == 104
    assert sum(len(c) == 2 for c in chains) == 56 and sum(len(c) == 3 for c in chains) == 48
    assert all(len(set(c)) == len(c) for c in chains)
    assert len(set(c for c in chains if len(c) == 2)) == 56  # every ordered pair once
    for block in range(0, len(chains), len(NAMES)):
        part = chains[block:block + len(NAMES)]
        for place in range(len(part[0])):
            assert sorted(c[place] for c in part) == NAMES


def test_chains_need_three_recordings_and_leave_one_to_train() -> None:
    with pytest.raises(GreenlocError, match="at least three"):
        sequential_chains(["a", "b"])
    three = sequential_chains(["a", "b", "c"])
    assert three and all(len(c) == 2 for c in three)
    assert all(len(c) <= 3 for c in sequential_chains(["a", "b", "c", "d"]))


def test_a_run_trains_on_every_recording_not_streamed() -> None:
    cfg = scenario_config(SEQUENTIAL)
    for run in (0, 7, 60, 103, 104):
        train, test = split_for_run(NAMES, cfg, run)
        assert test == list(sequential_chains(NAMES)[run % 104])
        assert sorted(train + test) == NAMES and not set(train) & set(test)


def test_room_kinds_and_accuracy_by_kind() -> None:
    kinds = room_kinds(["a", "b", "c", "d"], ["a"], ["a", "b", "c"])
    np.testing.assert_array_equal(kinds, [0, 1, 1, 2])
    with pytest.raises(GreenlocError, match="unknown location"):
        room_kinds(["a"], ["z"], [])
    truth = np.array([0, 0, 1, 2, 3, NO_LABEL])
    pred = np.array([0, 1, 1, 1, 3, 0])
    # two plays: the example, and the same play with no label at all
    by_kind = accuracies_by_kind([pred, pred], [truth, np.full(6, NO_LABEL)], kinds, "acc_x")
    acc = {key: float(values[0]) for key, values in by_kind.items()}
    assert acc == {"acc_x_camera": 0.5, "acc_x_weak": 0.5, "acc_x_uncovered": 1.0}
    assert all(np.isnan(values[1]) for values in by_kind.values())
    counts = {key: int(v[0]) for key, v in labelled_by_kinds([truth], kinds).items()}
    assert counts == {"n_labelled_camera": 2, "n_labelled_weak": 2, "n_labelled_uncovered": 1}
    weighted = sum(acc[f"acc_x_{k}"] * counts[f"n_labelled_{k}"] for k in ROOM_KINDS)
    assert weighted / sum(counts.values()) == pytest.approx(room_accuracies([pred], [truth])[0])


def test_runs_must_be_a_multiple_of_the_recordings(data: ValidationData) -> None:
    n = len(data.names)
    cfg = balanced_config(SEQUENTIAL, ValidationConfig(runs=100), n)
    assert cfg.runs == -(-100 // n) * n
    check_config_on_data(data, cfg)
    with pytest.raises(GreenlocError, match=f"scenario S streams chains.*multiple of {n}"):
        check_config_on_data(data, replace(cfg, runs=n + 1))


def test_a_sequential_run_records_the_position_and_the_room_kinds(
        data: ValidationData) -> None:
    cfg = replace(scenario_config(SEQUENTIAL), runs=len(data.names),
                  policies=("always-on",), duty_cycles=False)
    frame = run_validation_run(data, cfg, 0)
    assert list(frame.columns) == VALIDATION.names
    chain = split_for_run(data.names, cfg, 0)[1]
    assert len(chain) == 2
    positions = frame.groupby("sequence")["position"].unique()
    assert {name: list(positions[name]) for name in chain} == {chain[0]: [0], chain[1]: [1]}
    assert (np.diff(frame["position"].to_numpy()) >= 0).all()
    counts = frame[[f"n_labelled_{k}" for k in ROOM_KINDS]].sum(axis=1)
    np.testing.assert_array_equal(counts, frame["n_labelled"])
    assert (frame["n_labelled_uncovered"] == 0).all()  # a PIR in every SPHERE room
    for model in ("acc_control", "acc_reinforced", "acc_reinforced_rss"):
        parts = sum(frame[f"{model}_{k}"].fillna(0.0) * frame[f"n_labelled_{k}"]
                    for k in ROOM_KINDS)
        np.testing.assert_allclose(parts / frame["n_labelled"], frame[model])
