"""The SPHERE validation protocol: the test stream, the runs, the records."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from greenloc.controller import Controller
from greenloc.envs import SensingEnv
from greenloc.errors import GreenlocError
from greenloc.experiments.adaptive import run_episode
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.validation import (
    ValidationData,
    make_run,
    run_validation,
    run_validation_run,
    scenario_config,
    split_for_run,
    validation_tasks,
)
from greenloc.hmm import GaussianHMM
from greenloc.home.stream import SequenceStream, StreamSequence, cut_plays
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import NO_LABEL, fit_weak_table, symmetric_weak_table
from greenloc.records import VALIDATION


def _toy_sequence(name: str, n: int, n_aps: int = 2) -> StreamSequence:
    rng = np.random.default_rng(len(name) + n)
    return StreamSequence(name=name, rss_dbm=rng.normal(-70, 5, (n, n_aps)),
                          labels=rng.integers(-1, 3, n), oracle_states=np.full(n, NO_LABEL),
                          weak_states=rng.integers(-1, 3, n))


# ----------------------------------------------------------------------- the stream


@pytest.mark.parametrize(("n", "p", "expected"), [
    (10, 60, [(0, 10)]),
    (120, 60, [(0, 60), (60, 120)]),
    (149, 60, [(0, 60), (60, 149)]),   # rest of 29 < 30: merged into the last play
    (150, 60, [(0, 60), (60, 120), (120, 150)]),   # rest of 30 = half a play: its own play
    (89, 60, [(0, 89)]),
    (90, 60, [(0, 60), (60, 90)]),
])
def test_cut_plays(n: int, p: int, expected: list[tuple[int, int]]) -> None:
    assert cut_plays(n, p) == expected
    with pytest.raises(GreenlocError):
        cut_plays(0, p)


def test_plays_never_span_sequences_and_fraction_rises_to_one() -> None:
    seqs = [_toy_sequence("a", 130), _toy_sequence("bb", 45), _toy_sequence("ccc", 200)]
    coords = np.arange(9.0).reshape(3, 3)
    stream = SequenceStream(seqs, 60, coords, weak_table=symmetric_weak_table(3, 0.8))
    assert stream.n_plays == len(cut_plays(130, 60)) + 1 + len(cut_plays(200, 60))
    fractions = [i.fraction for i in stream.infos]
    assert (np.diff(fractions) > 0).all()
    assert math.isclose(fractions[-1], 1.0)
    by_seq = {s.name: s for s in seqs}
    for k, info in enumerate(stream.infos):
        s = by_seq[info.sequence]
        assert 0 <= info.start < info.stop <= s.n_windows
        play = stream.play(k)
        np.testing.assert_array_equal(play.rss_dbm, s.rss_dbm[info.start:info.stop])
        np.testing.assert_array_equal(play.true_states, s.labels[info.start:info.stop])
        silent = s.weak_states[info.start:info.stop] == NO_LABEL
        assert play.weak_loglik is not None
        assert (play.weak_loglik[silent] == 0).all() and (play.weak_loglik[~silent] < 0).all()
        assert stream.play(k) is play  # deterministic and cached
    # the plays of one sequence tile it, in order
    for name, s in by_seq.items():
        spans = [(i.start, i.stop) for i in stream.infos if i.sequence == name]
        assert spans == cut_plays(s.n_windows, 60)
    with pytest.raises(GreenlocError):
        stream.play(stream.n_plays)


def test_pir_table_is_a_likelihood_per_true_room() -> None:
    s = StreamSequence(name="x", rss_dbm=np.zeros((6, 1)), labels=np.array([0, 0, 1, 1, 1, -1]),
                       oracle_states=np.full(6, -1), weak_states=np.array([0, 1, 1, 1, -1, 2]))
    table = np.exp(fit_weak_table([s.weak_states], [s.labels], 3, smoothing=1.0))
    np.testing.assert_allclose(table.sum(axis=0), 1.0)
    np.testing.assert_allclose(table[:, 0], [2 / 5, 2 / 5, 1 / 5])  # (1+1, 1+1, 0+1) / 5
    np.testing.assert_allclose(table[:, 2], 1 / 3)  # never visited: uniform


# ----------------------------------------------------------------------- the runs


def test_split_is_seeded_and_never_tests_on_training(data: ValidationData) -> None:
    cfg = ValidationConfig(runs=20)
    splits = [split_for_run(data.names, cfg, r) for r in range(20)]
    assert splits == [split_for_run(data.names, cfg, r) for r in range(20)]
    for train, test in splits:
        assert len(train) == 3 and not set(train) & set(test)
        assert sorted(train + test) == sorted(data.names)
    assert len({tuple(t) for t, _ in splits}) > 5      # training draws vary
    assert len({tuple(t) for _, t in splits}) > 10     # and so do the orders
    other = [split_for_run(data.names, ValidationConfig(seed=1), r) for r in range(20)]
    assert other != splits
    b = scenario_config("B")
    orders = [split_for_run(data.names, b, r) for r in range(12)]
    assert all(tr == ["00001", "00002", "00003"] for tr, _ in orders)
    assert all(sorted(te) == ["00006", "00007", "00008"] for _, te in orders)
    assert len({tuple(te) for _, te in orders}) > 1    # only the order varies


def test_bad_splits_are_refused(data: ValidationData) -> None:
    with pytest.raises(GreenlocError, match="both training and test"):
        ValidationConfig(train_sequences=("00001",), test_sequences=("00001",))
    with pytest.raises(GreenlocError, match="no labelled sequence 00042"):
        split_for_run(data.names, ValidationConfig(train_sequences=("00042",)), 0)
    with pytest.raises(GreenlocError, match="train_count"):
        split_for_run(data.names, ValidationConfig(train_count=8, test_sequences=("00008",)), 0)
    with pytest.raises(GreenlocError, match="no labelled sequence"):
        validation_tasks(ValidationConfig(test_sequences=("nope",)), data)


def test_same_seed_same_records(data: ValidationData) -> None:
    cfg = ValidationConfig(runs=2, seed=4)
    one = run_validation_run(data, cfg, 1)
    pd.testing.assert_frame_equal(one, run_validation_run(data, cfg, 1))
    assert list(one.columns) == VALIDATION.names
    timers = {f"duty-cycle@{p}" for p in cfg.policies}
    assert set(one["policy"]) == {*cfg.policies, "always-on", "always-off", *timers}
    # common random numbers: every policy sees the same plays and the same Control
    per_policy = [g["err_control_m"].to_numpy() for _, g in one.groupby("policy")]
    for errs in per_policy[1:]:
        np.testing.assert_array_equal(errs, per_policy[0])
    train = set(one["train_sequences"].iloc[0].split(","))
    assert not train & set(one["sequence"])
    # the headroom reference: an in-sample fit of each test sequence, on every play
    labelled = one[one["n_labelled"] > 0]
    assert labelled["err_underlying_m"].notna().all()
    assert labelled["err_underlying_m"].mean() < labelled["err_control_m"].mean()


def test_records_same_with_one_and_two_workers(data: ValidationData, tmp_path: Path) -> None:
    cfg = ValidationConfig(runs=3, policies=("greedy", "softmax"), seed=2)
    one = run_validation(cfg, data, tmp_path / "one", workers=1, progress=False)
    two = run_validation(cfg, data, tmp_path / "two", workers=2, progress=False)
    pd.testing.assert_frame_equal(one, two)
    assert sorted(p.name for p in (tmp_path / "one" / "parts").iterdir()) == [
        "A-run0000.parquet", "A-run0001.parquet", "A-run0002.parquet"]
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "one" / "parts").iterdir()}
    again = run_validation(cfg, data, tmp_path / "one", workers=1, progress=False)
    pd.testing.assert_frame_equal(one, again, check_exact=True)  # kept in memory / read back
    assert stamps == {p.name: p.stat().st_mtime_ns
                      for p in (tmp_path / "one" / "parts").iterdir()}
    with pytest.raises(GreenlocError, match="another configuration"):
        run_validation(ValidationConfig(runs=3, seed=9), data, tmp_path / "one", workers=1,
                       progress=False)


def test_new_ap_is_left_out_then_learned(data: ValidationData) -> None:
    """Scenario B: the Study AP is never heard in training (a NaN column, left out
    for every room alike); re-estimation learns it from the first S1 plays."""
    cfg = scenario_config("B", ValidationConfig(runs=1, policies=("always-on",)))
    setup = make_run(data, cfg, 0)
    assert setup.train_names == ["00001", "00002", "00003"]
    study = 3  # Study_AP column
    control = setup.control
    assert np.isnan(control.means_[:, study]).all()
    assert not np.isnan(control.means_[:, :study]).any()
    env = SensingEnv(setup.stream, localiser=AdaptiveLocaliser(
        control, setup.stream.state_coords_m, method=cfg.update_method()))
    run_episode(env, Controller(None, fixed_action=0))
    learned = env.localiser.model
    assert np.isfinite(learned.means_).all()
    assert np.isfinite(learned.stds_).all() and (learned.stds_ > 0).all()
    assert np.isnan(control.means_[:, study]).all()  # Control never changes
    # every policy's records: no NaN where a play has labelled windows
    frame = run_validation_run(data, scenario_config("B", ValidationConfig(runs=1)), 0)
    scored = frame[frame["n_labelled"] > 0]
    assert not scored[["err_control_m", "err_reinforced_m", "err_reinforced_rss_m"]].isna() \
        .any().any()
    assert len(scored) == len(frame)


def test_records_same_on_dask(data: ValidationData, tmp_path: Path) -> None:
    import distributed
    cfg = ValidationConfig(runs=2, policies=("epsilon-greedy",), seed=3)
    local = run_validation(cfg, data, tmp_path / "local", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        dask = run_validation(cfg, data, tmp_path / "dask",
                              dask_scheduler=cluster.scheduler_address, progress=False)
    pd.testing.assert_frame_equal(local, dask)


# ------------------------------------------------ the emission pseudo-counts option


def test_emission_pseudocounts_weigh_the_update_by_its_evidence() -> None:
    from greenloc.reestimate import ReestimationConfig, weighted_update

    model = GaussianHMM.from_params([0.5, 0.5], [[0.9, 0.1], [0.1, 0.9]],
                                    [[-60.0, np.nan], [-80.0, np.nan]], [[2.0, 1.0], [2.0, 1.0]])
    x = np.array([[-50.0, -70.0], [-52.0, -72.0], [-54.0, np.nan], [-90.0, -95.0]])
    labels = np.array([0, 0, 0, -1])
    plain = weighted_update(model, x, labels=labels, config=ReestimationConfig())
    same = weighted_update(model, x, labels=labels,
                           config=ReestimationConfig(emission_pseudocounts=0.0))
    np.testing.assert_array_equal(plain.means_, same.means_)
    kappa = 6.0
    new = weighted_update(model, x, labels=labels,
                          config=ReestimationConfig(emission_pseudocounts=kappa))
    w = 0.7 * 3 / (3 + kappa)                       # state 0 has 3 readings of AP 0
    assert new.means_[0, 0] == pytest.approx((1 - w) * -60 + w * -52)
    assert new.means_[1, 0] == -80.0                # no sample: unchanged
    # AP 1 was modelled nowhere: the play's house-wide Gaussian stands for the old one,
    # state 0's two readings are blended into it, state 1 keeps it
    pooled = np.mean([-70.0, -72.0, -95.0])
    w1 = 0.7 * 2 / (2 + kappa)
    assert new.means_[1, 1] == pytest.approx(pooled)
    assert new.means_[0, 1] == pytest.approx((1 - w1) * pooled + w1 * -71.0)
    assert plain.means_[0, 1] == pytest.approx(-71.0)  # kappa = 0: the samples' mean
    assert np.isfinite(new.stds_).all() and (new.stds_ >= 1.0).all()
    with pytest.raises(GreenlocError):
        ReestimationConfig(emission_pseudocounts=-1.0)


def test_method_options_reach_the_update_method_from_a_config_file(tmp_path: Path) -> None:
    from greenloc.experiments.config import build_config, read_section, to_toml
    from greenloc.reestimate import AdaptiveUpdate

    path = tmp_path / "study.toml"
    path.write_text("[validation]\nruns = 2\n\n[validation.method_options]\nroom_prior = 12.5\n"
                    "guard = true\n")
    config = build_config(ValidationConfig, read_section(path, "validation"), {}, path)
    method = config.update_method()
    assert isinstance(method, AdaptiveUpdate)
    assert method.room_prior == 12.5 and method.guard is True
    assert "[validation.method_options]" not in to_toml(config.to_dict())  # flat dict
    again = build_config(ValidationConfig, config.to_dict(), {}, "written")
    assert again == config
    with pytest.raises(GreenlocError, match=r"unknown option.*colour.*'adaptive'"):
        ValidationConfig(method_options={"colour": "red"})
    with pytest.raises(GreenlocError, match="method_options must map names to numbers"):
        ValidationConfig(method_options={"room_prior": [1, 2]})
