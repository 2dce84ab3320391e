"""The peers fitted once per training set of a study, their locations shared by its runs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.evaluation import ReferenceErrors
from greenloc.experiments.peer_labels import (
    PeerFit,
    PeerLabels,
    fit_study_peers,
    study_fits,
)
from greenloc.experiments.peers import fit_peers
from greenloc.experiments.validation import (
    LEAVE_ONE_OUT,
    ValidationData,
    balanced_config,
    make_run,
    run_validation,
    run_validation_run,
    run_validations,
    scenario_config,
    training_sets,
)
from greenloc.records import PEER_NAMES

_SAVED = {"peers": {"window_seconds": 1.0}}


def _study_peers(data: ValidationData, configs: list[ValidationConfig], where: Path,
                 workers: int = 1) -> PeerLabels:
    return fit_study_peers(study_fits(training_sets(data, configs)), data, where, _SAVED,
                           workers=workers, progress=False)


def test_a_study_fits_each_training_set_once() -> None:
    runs = [(["a", "b"], 0), (["a", "b"], 0), (["b", "c"], 0), (["a", "b"], 1)]
    assert study_fits(runs) == [PeerFit(("a", "b"), 0), PeerFit(("a", "b"), 1),
                                PeerFit(("b", "c"), 0)]
    assert PeerFit(("00001", "00002"), 3).key == "peers-s3-00001-00002"


def test_scenarios_and_methods_share_their_training_sets(data: ValidationData) -> None:
    n = len(data.names)
    leave_out = balanced_config(LEAVE_ONE_OUT, ValidationConfig(runs=2 * n), n)
    assert len(study_fits(training_sets(data, [leave_out]))) == n
    b = scenario_config("B", ValidationConfig(runs=30))
    assert len(study_fits(training_sets(data, [b]))) == 1
    a = scenario_config("A", ValidationConfig(runs=12))
    paper = replace(a, method="paper")
    alone = study_fits(training_sets(data, [a]))
    assert study_fits(training_sets(data, [a, paper])) == alone
    assert study_fits(training_sets(data, [a, b])) == sorted({*alone, PeerFit(
        ("00001", "00002", "00003"), 0)}, key=lambda f: (f.train, f.seed))


def test_shared_peers_give_the_records_of_peers_fitted_per_run(data: ValidationData,
                                                               tmp_path: Path) -> None:
    cfg = ValidationConfig(runs=2, seed=3, policies=("greedy",), duty_cycles=False)
    peers = _study_peers(data, [cfg], tmp_path / "peers", workers=2)
    for run in range(cfg.runs):
        pd.testing.assert_frame_equal(run_validation_run(data, cfg, run, peers),
                                      run_validation_run(data, cfg, run))


def test_the_locations_are_those_of_the_runs_windows(data: ValidationData,
                                                     tmp_path: Path) -> None:
    cfg = ValidationConfig(runs=1, seed=5)
    peers = _study_peers(data, [cfg], tmp_path / "peers")
    setup = make_run(data, cfg, 0, peers)
    assert setup.peer_locations is not None
    assert set(setup.peer_locations) == set(PEER_NAMES)
    train = data.by_name(setup.train_names)
    # the peers fitted by hand on the run's training set, asked play by play
    fitted = fit_peers([s.rss_dbm for s in train], [s.labels for s in train],
                       len(data.locations), seed=cfg.seed)
    for name in PEER_NAMES:
        ours = setup.peer_locations[name]
        assert len(ours) == setup.stream.n_plays
        for i, located in enumerate(ours):
            np.testing.assert_array_equal(
                located, fitted.predict(name, setup.stream.play(i).rss_dbm))


def test_fits_resume_and_refuse_other_data(data: ValidationData, tmp_path: Path) -> None:
    cfg = ValidationConfig(runs=2, seed=1)
    where = tmp_path / "peers"
    first = _study_peers(data, [cfg], where)
    parts = sorted((where / "parts").iterdir())
    assert [p.stem for p in parts] == [f.key for f in study_fits(training_sets(data, [cfg]))]
    stamps = [p.stat().st_mtime_ns for p in parts]
    again = _study_peers(data, [cfg], where)
    assert [p.stat().st_mtime_ns for p in parts] == stamps  # nothing fitted again
    assert again.training_sets == first.training_sets
    with pytest.raises(GreenlocError, match="another configuration"):
        fit_study_peers(study_fits(training_sets(data, [cfg])), data, where,
                        {"peers": {"window_seconds": 2.0}}, workers=1, progress=False)


def test_a_run_without_its_peers_is_refused(data: ValidationData, tmp_path: Path) -> None:
    cfg = ValidationConfig(runs=1, seed=1)
    peers = _study_peers(data, [cfg], tmp_path / "peers")
    with pytest.raises(GreenlocError, match=r"no peers fitted on .* \(seed 2\)"):
        make_run(data, replace(cfg, seed=2), 0, peers)


def test_peer_locations_must_match_the_plays(data: ValidationData) -> None:
    cfg = ValidationConfig(runs=1, seed=1)
    setup = make_run(data, cfg, 0)
    assert setup.peer_locations is not None
    short = {name: plays[:-1] for name, plays in setup.peer_locations.items()}
    with pytest.raises(GreenlocError, match="do not match"):
        ReferenceErrors.compute(setup.stream, {"control": setup.control},
                                setup.stream.n_plays, accuracy=True, peers=short)


def test_a_batch_of_configs_gives_each_the_records_it_gets_alone(data: ValidationData,
                                                                  tmp_path: Path) -> None:
    a = ValidationConfig(runs=2, seed=2, policies=("greedy",), duty_cycles=False)
    b = scenario_config("B", replace(a, runs=1))
    batch = run_validations([("A", a, tmp_path / "a"), ("B", b, tmp_path / "b")], data,
                            workers=2, progress=False, peers_dir=tmp_path / "peers")
    alone = [run_validation(c, data, tmp_path / f"alone-{c.scenario}", workers=1,
                            progress=False) for c in (a, b)]
    for ours, theirs in zip(batch, alone, strict=True):
        pd.testing.assert_frame_equal(ours, theirs)
    fitted = sorted(p.stem for p in (tmp_path / "peers" / "parts").iterdir())
    assert fitted == [f.key for f in study_fits(training_sets(data, [a, b]))]
    assert not (tmp_path / "alone-A" / "peers").exists()  # a run alone fits its own
