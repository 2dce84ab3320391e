"""The SPHERE commands: validate, sphere-audit, convert-sphere, run on converted
sequences, and the SPHERE part of reproduce."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from greenloc.cli import main
from greenloc.experiments.validation import load_validation_data

ROOMS = ["bath", "bed1", "bed2", "hall", "kitchen", "living", "stairs", "study", "toilet"]
APS = ["Kitchen_AP", "Lounge_AP", "Upstairs_AP", "Study_AP"]
GOOD = {
    "acceleration.csv": "t,x,y,z,Kitchen_AP,Lounge_AP,Upstairs_AP,Study_AP\n"
                        "0.1,0,0,0,-60,-80,,\n1.2,0,0,0,,-70,,\n3.5,0,0,0,-50,-90,-85,\n",
    "location_0.csv": "start,end,name,index\n0.0,2.5,kitchen,4\n2.5,4.0,hall,3\n",
    "video_hallway.csv": "t,centre_2d_x\n2.6,1.0\n",
    "video_kitchen.csv": "t,centre_2d_x\n0.2,1.0\n",
    "video_living_room.csv": "t,centre_2d_x\n",
    "pir.csv": "start,end,name,index\n0.5,1.5,kitchen,4\n",
    "meta.json": json.dumps({"annotators": [1], "start": 0, "end": 4.0}),
}


def _write(root: Path, overrides: dict[str, str | None]) -> Path:
    seq = root / "train" / "00001"
    seq.mkdir(parents=True)
    for name, text in {**GOOD, **overrides}.items():
        if text is not None:
            (seq / name).write_text(text)
    meta = root / "metadata"
    meta.mkdir()
    for name, value in (("rooms.json", ROOMS), ("access_point_names.json", APS),
                        ("video_locations.json", ["hallway", "kitchen", "living_room"])):
        (meta / name).write_text(json.dumps(value))
    return seq


def test_validate_small_run_writes_every_output(sphere_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "val"
    args = ["validate", "--sphere", str(sphere_dir), "--out", str(out), "--scenario", "B",
            "--runs", "2", "--policies", "greedy,softmax", "--workers", "1", "--no-progress"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "applying camera:kitchen -> living" in result.output
    for name in ("records.parquet", "table1.csv", "table1.md", "table2.csv", "table2.md",
                 "paired_test.csv", "report.md", "config.toml"):
        assert (out / name).is_file(), name
    assert sorted(p.name for p in (out / "parts").iterdir()) == ["B-run0000.parquet",
                                                                "B-run0001.parquet"]
    assert list((out / "figures").glob("fig14_*B.png")) and list((out / "figures").glob("*.pdf"))
    records = pd.read_parquet(out / "records.parquet")
    for col in ("scenario", "run", "policy", "play", "fraction", "mode", "err_control_m",
                "err_reinforced_m", "err_reinforced_rss_m", "oracle_seconds"):
        assert col in records.columns
    assert set(records["sequence"]) == {"00006", "00007", "00008"}
    config = (out / "config.toml").read_text()
    assert 'train_sequences = [\n    "00001",' in config and "[camera_remaps.00007]" in config
    report = (out / "report.md").read_text()
    assert "Camera audit" in report and "4.8 m" in report and "Shapes" in report
    # the same command again resumes: nothing to do, same records
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0, again.output
    pd.testing.assert_frame_equal(records, pd.read_parquet(out / "records.parquet"))


def test_validate_config_file_and_bad_options(sphere_dir: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "v.toml"
    cfg.write_text('[validation]\nruns = 1\npolicies = ["greedy"]\ntrain_sequences = '
                   '["00001", "00002"]\ntest_sequences = ["00004"]\nplay_seconds = 120\n')
    out = tmp_path / "v"
    result = CliRunner().invoke(main, ["validate", "--sphere", str(sphere_dir), "--out", str(out),
                                       "--config", str(cfg), "--no-progress", "--workers", "1"])
    assert result.exit_code == 0, result.output
    records = pd.read_parquet(out / "records.parquet")
    assert set(records["sequence"]) == {"00004"}
    assert set(records["train_sequences"]) == {"00001,00002"}
    assert records["n_windows"].min() >= 60 and records["n_windows"].max() <= 180
    for bad, words in (
        (["--train-sequences", "00001,00042"], "00042"),
        (["--train-count", "2", "--train-sequences", "00001"], "either --train-count"),
        (["--label-mode", "fuzzy"], "label_mode"),
        (["--runs", "0"], "runs must be >= 1"),
        (["--train-sequences", "00001", "--test-sequences", "00001"], "both training and test"),
    ):
        res = CliRunner().invoke(main, ["validate", "--sphere", str(sphere_dir), "--out",
                                        str(tmp_path / "bad"), "--no-progress", *bad])
        assert res.exit_code == 2, (bad, res.output)
        assert words in res.output and "Traceback" not in res.output
        assert len(res.output.strip().splitlines()) == 1, res.output


def test_sphere_audit_prints_the_swap(sphere_dir: Path) -> None:
    result = CliRunner().invoke(main, ["sphere-audit", str(sphere_dir)])
    assert result.exit_code == 0, result.output
    out = result.output
    for seq in ("00007", "00008"):
        assert f"{seq}: remap camera:kitchen -> living, camera:living_room -> kitchen" in out
    for seq in ("00001", "00002", "00003", "00004", "00005", "00006"):
        assert f"{seq}: remap" not in out
        assert f"| {seq} | kitchen | kitchen |" in out
    assert "2 of 8 labelled sequences need a camera remap: 00007, 00008" in out


@pytest.mark.parametrize(("overrides", "file", "words"), [
    ({"video_kitchen.csv": None}, "video_kitchen.csv", "file not found"),
    ({"acceleration.csv": "t,x,y,z,Kitchen_AP\n0.1,0,0,0,-60\n"}, "acceleration.csv",
     "missing column"),
    ({"acceleration.csv": GOOD["acceleration.csv"] + "3.9,0,0\n"}, "acceleration.csv",
     "line 5"),
    ({"location_0.csv": "start,end,name,index\n0.0,2.5,garage,4\n"}, "location_0.csv",
     "unknown room 'garage'"),
    ({"acceleration.csv": "t,x,y,z,Kitchen_AP,Lounge_AP,Upstairs_AP,Study_AP\n"
                          "2.0,0,0,0,-60,,,\n1.0,0,0,0,-61,,,\n"}, "acceleration.csv",
     "backwards"),
])
def test_bad_input_exits_2_naming_the_file(tmp_path: Path, overrides: dict[str, str | None],
                                           file: str, words: str) -> None:
    root = tmp_path / "broken"
    _write(root, overrides)
    for args in (["sphere-audit", str(root)],
                 ["validate", "--sphere", str(root), "--out", str(tmp_path / "o"), "--runs",
                  "1", "--no-progress"]):
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, (args, result.output)
        line = result.output.strip()
        assert len(line.splitlines()) == 1 and "Traceback" not in line, line
        assert line.startswith("greenloc: error: ") and file in line and words in line, line
    assert not (tmp_path / "o").exists()


def test_missing_data_folder_exits_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GREENLOC_SPHERE", raising=False)
    res = CliRunner().invoke(main, ["validate", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "--sphere PATH" in res.output
    res = CliRunner().invoke(main, ["sphere-audit", str(tmp_path / "nowhere")])
    assert res.exit_code == 2 and "nowhere" in res.output


def test_reproduce_skips_sphere_without_data(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GREENLOC_SPHERE", raising=False)
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[simulation]\naps = [5]\ncells = [10]\ncoverage = [1.0]\npolicies = "
                   '["greedy"]\nlayouts = 1\nplays = 3\nsteps = 10\n')
    out = tmp_path / "all"
    result = CliRunner().invoke(main, ["reproduce", "--out", str(out), "--config", str(cfg),
                                       "--workers", "1", "--no-progress"])
    assert result.exit_code == 0, result.output
    assert (out / "simulation" / "records.parquet").is_file()
    notes = [ln for ln in result.output.splitlines() if ln.startswith("sphere: skipped")]
    assert len(notes) == 1 and "--sphere PATH" in notes[0]
    assert not (out / "sphere").exists()
    index = (out / "report.md").read_text()
    assert "(simulation/report.md)" in index and "not run" in index


def test_reproduce_runs_scenarios_a_b_leave_one_out_and_sequential(sphere_dir: Path,
                                                                  tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[simulation]\naps = [5]\ncells = [10]\ncoverage = [1.0]\npolicies = "
                   '["greedy"]\nlayouts = 1\nplays = 3\nsteps = 10\n\n[validation]\nruns = 2\n'
                   'policies = ["greedy"]\n')
    out = tmp_path / "all"
    result = CliRunner().invoke(main, ["reproduce", "--out", str(out), "--config", str(cfg),
                                       "--sphere", str(sphere_dir), "--workers", "2",
                                       "--no-progress"])
    assert result.exit_code == 0, result.output
    # the simulation's report written by a process of its own during the SPHERE study
    lines = result.output.splitlines()
    assert lines.index(f"simulation report: {out / 'simulation' / 'report.md'}") > next(
        i for i, line in enumerate(lines) if line.startswith("validation: "))
    assert "## " in (out / "simulation" / "report.md").read_text()
    records = pd.read_parquet(out / "sphere" / "records.parquet")
    assert sorted(records["scenario"].unique()) == ["A", "B", "L", "S"]
    assert (out / "sphere" / "scenario-A" / "parts" / "A-run0001.parquet").is_file()
    assert (out / "sphere" / "scenario-B" / "parts" / "B-run0001.parquet").is_file()
    # L: 2 runs asked, rounded up to one per recording, each the test stream once
    n = len(load_validation_data(sphere_dir).names)
    loo = records[(records["scenario"] == "L") & (records["policy"] == "greedy")]
    assert sorted(loo["run"].unique()) == list(range(n))
    assert loo.groupby("run")["sequence"].nunique().eq(1).all()
    assert loo.drop_duplicates("run")["sequence"].nunique() == n
    # S: rounded up alike, the chains of two first, each recording in each place once
    seq = records[(records["scenario"] == "S") & (records["policy"] == "greedy")]
    assert sorted(seq["run"].unique()) == list(range(n))
    places = seq.drop_duplicates(["run", "position"])
    assert all(list(p) == [0, 1] for p in places.groupby("run")["position"].apply(list))
    assert all(places[places["position"] == k]["sequence"].nunique() == n for k in (0, 1))
    assert "duty-cycle@greedy" in set(records["policy"])
    table1 = pd.read_csv(out / "sphere" / "table1.csv")
    assert set(table1["scenario"]) == {"A", "B", "L", "S"}
    index = (out / "report.md").read_text()
    assert "(simulation/report.md)" in index and "(sphere/report.md)" in index
    assert f"Scenario L: {n} runs, each of the {n} recordings the test stream once" in index
    assert f"Scenario S: {n} runs, chains of two and three recordings" in index


@pytest.fixture(scope="module")
def converted(sphere_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    dst = tmp_path_factory.mktemp("converted")
    result = CliRunner().invoke(main, ["convert-sphere", str(sphere_dir), str(dst)])
    assert result.exit_code == 0, result.output
    assert (dst / "deployment.toml").is_file()
    return dst


def test_run_on_converted_sphere(converted: Path, tmp_path: Path) -> None:
    from greenloc.home.deployment import read_deployment

    out = tmp_path / "run"
    args = ["run", "--deployment", str(converted / "deployment.toml"),
            "--train", str(converted / "00001"), "--train", str(converted / "00002"),
            "--stream", str(converted / "00006"), "--stream", str(converted / "00007"),
            "--out", str(out), "--seed", "3", "--policy", "epsilon-greedy", "--no-progress"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    windows = pd.read_csv(out / "windows.csv", keep_default_na=False, dtype={"recording": str})
    plays = pd.read_csv(out / "plays.csv", dtype={"sequence": str})
    assert list(windows["recording"].unique()) == ["00006", "00007"]
    assert list(plays["sequence"].unique()) == ["00006", "00007"]
    assert set(windows["mode"]) <= {"S1", "S2"} and set(windows["location"]) <= set(ROOMS)
    assert ((windows["probability"] > 0) & (windows["probability"] <= 1)).all()
    assert windows.groupby("play").size().max() <= 90  # 60 s plays, a short rest merged
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plays"] == len(plays) and summary["windows"] == len(windows)
    assert summary["energy_rss_only_j"] < summary["energy_j"] < summary["energy_always_on_j"]
    assert "% saved" in (out / "summary.md").read_text()
    # the per-window output is the system output the per-play records score
    house = read_deployment(converted / "deployment.toml").house
    labelled = windows[windows["true_location"] != ""]
    dist = house.distance_matrix_m[labelled["location"].map(house.index).to_numpy(),
                                   labelled["true_location"].map(house.index).to_numpy()]
    per_play = pd.Series(dist, index=labelled["play"].to_numpy()).groupby(level=0).mean()
    scored = plays.set_index("play")["err_reinforced_m"].dropna()
    pd.testing.assert_series_equal(per_play.loc[scored.index], scored, check_names=False,
                                   atol=1e-9)
    assert summary["accuracy"] > 0.6
    # fit, then run from the model folder: the same result
    model = tmp_path / "model"
    fitted = CliRunner().invoke(main, ["fit", "--deployment", str(converted / "deployment.toml"),
                                       "--train", str(converted / "00001"),
                                       "--train", str(converted / "00002"),
                                       "--out", str(model)])
    assert fitted.exit_code == 0, fitted.output
    again = CliRunner().invoke(main, ["run", "--deployment", str(converted / "deployment.toml"),
                                      "--model", str(model),
                                      "--stream", str(converted / "00006"),
                                      "--stream", str(converted / "00007"),
                                      "--out", str(tmp_path / "again"), "--seed", "3",
                                      "--policy", "epsilon-greedy", "--no-progress"])
    assert again.exit_code == 0, again.output
    assert (tmp_path / "again" / "plays.csv").read_text() == (out / "plays.csv").read_text()
    assert (tmp_path / "again" / "windows.csv").read_text() == \
        (out / "windows.csv").read_text()


@pytest.mark.parametrize("policy", ["always-on", "greedy", "softmax"])
def test_run_gives_the_errors_of_validate(converted: Path, sphere_dir: Path, tmp_path: Path,
                                          policy: str) -> None:
    """convert-sphere + run = validate, for the same split, method and seed."""
    from greenloc.experiments.config import ValidationConfig
    from greenloc.experiments.validation import (
        load_validation_data,
        run_validation_run,
        split_for_run,
    )
    from greenloc.home.deployment import read_deployment
    from greenloc.offline.fit import deployment_settings, fit_model, read_recordings
    from greenloc.offline.run import run_stream

    cfg = ValidationConfig(runs=1, train_sequences=("00001", "00002", "00003"),
                           test_sequences=("00006", "00007", "00008"), policies=(policy,),
                           seed=5, duty_cycles=False)
    expected = run_validation_run(load_validation_data(sphere_dir), cfg, 0)
    assert set(expected["policy"]) == {policy}
    train, order = split_for_run(["00001", "00002", "00003", "00006", "00007", "00008"], cfg, 0)
    deployment = read_deployment(converted / "deployment.toml")
    settings = deployment_settings(deployment, "deployment.toml", {"seed": 5, "policy": policy})
    model = fit_model(deployment, read_recordings(
        deployment, [converted / n for n in train], labelled=True, what="train"), settings)
    streams = read_recordings(deployment, [converted / n for n in order], labelled=False,
                              what="stream")
    got = run_stream(deployment, model, streams, settings, seed=(5, 0)).plays
    for column in ("mode", "err_control_m", "err_reinforced_m", "err_reinforced_rss_m",
                   "sequence", "energy_j"):
        np.testing.assert_array_equal(got[column].to_numpy(), expected[column].to_numpy(),
                                      err_msg=column)


def test_run_bad_input_exits_2(converted: Path, tmp_path: Path) -> None:
    dep = str(converted / "deployment.toml")
    missing = CliRunner().invoke(main, ["run", "--deployment", dep, "--train",
                                        str(tmp_path / "nope"), "--stream",
                                        str(converted / "00006"), "--out", str(tmp_path / "o")])
    assert missing.exit_code == 2 and "nope" in missing.output
    twice = CliRunner().invoke(main, ["run", "--deployment", dep,
                                      "--train", str(converted / "00001"),
                                      "--stream", str(converted / "00006"),
                                      "--stream", str(converted / "00006"),
                                      "--out", str(tmp_path / "o")])
    assert twice.exit_code == 2 and "distinct names" in twice.output
    policy = CliRunner().invoke(main, ["run", "--deployment", dep,
                                       "--train", str(converted / "00001"),
                                       "--stream", str(converted / "00006"), "--policy", "lazy",
                                       "--out", str(tmp_path / "o")])
    assert policy.exit_code == 2 and "unknown policy" in policy.output
    both = CliRunner().invoke(main, ["run", "--deployment", dep,
                                     "--train", str(converted / "00001"),
                                     "--model", str(tmp_path), "--stream",
                                     str(converted / "00006"), "--out", str(tmp_path / "o")])
    assert both.exit_code == 2 and "not both" in both.output
    no_model = CliRunner().invoke(main, ["run", "--deployment", dep, "--model",
                                         str(tmp_path / "none"), "--stream",
                                         str(converted / "00006"), "--out", str(tmp_path / "o")])
    assert no_model.exit_code == 2 and "greenloc fit" in no_model.output


@pytest.mark.parametrize("end", ["1e300", "1e12"])
def test_a_span_far_too_long_is_one_line_not_a_hang(tmp_path: Path, end: str) -> None:
    root = tmp_path / "far"
    _write(root, {"meta.json": '{"annotators": [1], "start": 0, "end": ' + end + "}"})
    result = CliRunner().invoke(main, ["sphere-audit", str(root)])
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert len(line.splitlines()) == 1 and "start and end times" in line and "00001" in line


def test_intervals_far_outside_the_recording_are_clipped_quietly(tmp_path: Path) -> None:
    import warnings

    from greenloc.datasets import load_sphere
    from greenloc.home.folder import OutsideWarning

    root = tmp_path / "late"
    _write(root, {"pir.csv": "start,end,name,index\n0.5,1e300,kitchen,4\n",
                  "video_hallway.csv": "t,centre_2d_x\n1e300,1.0\n"})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (rec,) = load_sphere(root)
    # no arithmetic warning: only the camera frame dropped, said as such
    assert [(w.category, str(w.message).split(":")[0]) for w in caught] == [
        (OutsideWarning, str(root / "train" / "00001" / "video_hallway.csv"))]
    kitchen = rec.house.index("kitchen")
    assert (rec.weak_labels["pir:kitchen"] == kitchen).all()  # active to the end
    assert (rec.oracle_labels["camera:hallway"] == -1).all()  # after the recording
