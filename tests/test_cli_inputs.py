"""Every input of the command line: a tiny config runs, anything else is one line
``greenloc: error: ...`` with exit code 2, never a traceback, a hang or a partial
output folder.

The documented ranges (``docs/study.md``, ``docs/validation.md``) are restated
here on purpose: the tests hold the code to the documents.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any
from unittest import mock

import pandas as pd
import pytest
from click.testing import CliRunner, Result
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from greenloc.atomic import check_output_dir
from greenloc.cli import main
from greenloc.errors import GreenlocError
from greenloc.experiments.config import (
    MAX_RECORDS,
    OPTION_RANGES,
    RANGES,
    ControllerConfig,
    Interval,
    SimulationConfig,
    ValidationConfig,
    build_config,
)
from greenloc.settings import flat_keys, flat_values

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--layouts", "1", "--plays", "1", "--steps", "2", "--policies", "greedy", "--aps", "5",
        "--cells", "10", "--coverage", "1", "--workers", "1", "--no-progress"]
"""A simulation that runs in a few hundredths of a second (report aside)."""
QUICK = 10.0
"""Seconds a refusal may take at most: it comes before any work."""


def _invoke(*args: str) -> Result:
    return CliRunner().invoke(main, list(args))


def _refused(result: Result, *words: str) -> str:
    """The one error line of a refused command (exit code 2, no traceback)."""
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        repr(result.exception))
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith("greenloc: error: "), result.output
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def _stub_report(records: pd.DataFrame, out_dir: Any, config: Any = None) -> Path:
    """Stands in for the simulation report (its figures take seconds); the real
    report of extreme values is tested in test_extreme_valid_values_run_with_the_report."""
    path = Path(out_dir) / "report.md"
    path.write_text(f"{len(records)} records\n")
    return path


@pytest.fixture
def quick_report(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("greenloc.reports.write_simulation_report", _stub_report)


def _sphere_folder(root: Path, names: tuple[str, ...] = ("00001", "00002")) -> Path:
    """A SPHERE-format folder of a few seconds per sequence."""
    meta = root / "metadata"
    meta.mkdir(parents=True)
    rooms = ["bath", "bed1", "bed2", "hall", "kitchen", "living", "stairs", "study", "toilet"]
    for name, value in (("rooms.json", rooms),
                        ("access_point_names.json", ["Kitchen_AP", "Lounge_AP"]),
                        ("video_locations.json", ["kitchen"])):
        (meta / name).write_text(json.dumps(value))
    for name in names:
        seq = root / "train" / name
        seq.mkdir(parents=True)
        (seq / "acceleration.csv").write_text(
            "t,x,y,z,Kitchen_AP,Lounge_AP\n0.1,0,0,0,-60,-80\n1.2,0,0,0,,-70\n"
            "2.6,0,0,0,-55,-75\n3.5,0,0,0,-50,-90\n")
        (seq / "location_0.csv").write_text(
            "start,end,name,index\n0.0,2.5,kitchen,4\n2.5,4.0,hall,3\n")
        (seq / "video_kitchen.csv").write_text("t,centre_2d_x\n0.2,1.0\n")
        (seq / "pir.csv").write_text("start,end,name,index\n0.5,1.5,kitchen,4\n")
        (seq / "meta.json").write_text(json.dumps({"annotators": [1], "start": 0, "end": 4.0}))
    return root


# ----------------------------------------------------------------- the range table


def test_every_config_key_is_declared_with_its_type() -> None:
    names = {k for cls in (ControllerConfig, SimulationConfig, ValidationConfig)
             for k in flat_keys(cls)}
    assert names == set(RANGES)
    for cls in (SimulationConfig, ValidationConfig):
        defaults = flat_values(cls())
        for name, key in flat_keys(cls).items():
            default = defaults[name]
            assert key.many == isinstance(default, tuple), name
            items = default if key.many else (default,)
            assert all(isinstance(v, key.kind) or (v is None and key.optional)
                       for v in items), name


def _boundary_base(cls: type) -> dict[str, Any]:
    """Settings small enough that each key alone can go to either end of its range."""
    if cls is SimulationConfig:
        return {"aps": (1,), "cells": (1,), "coverage": (1.0,), "policies": ("greedy",),
                "layouts": 1, "plays": 1, "steps": 1}
    return {"play_seconds": 600.0, "window_seconds": 0.1}


def _just_outside(key: Any, interval: Interval) -> list[Any]:
    if key.kind is int:
        return [interval.low - 1, interval.high + 1]
    low = interval.low if interval.low_open else math.nextafter(interval.low, -math.inf)
    high = interval.high if interval.high_open else math.nextafter(interval.high, math.inf)
    return [low, high, math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("cls", [SimulationConfig, ValidationConfig])
def test_each_numeric_key_takes_the_ends_of_its_range_and_nothing_beyond(cls: type) -> None:
    base = _boundary_base(cls)
    for name, key in flat_keys(cls).items():
        if not isinstance(key.range, Interval):
            continue
        interval = key.range
        inside = [v for v, is_open in ((interval.low, interval.low_open),
                                       (interval.high, interval.high_open)) if not is_open]
        for value in inside:
            value = int(value) if key.kind is int else float(value)
            build_config(cls, {**base, name: (value,) if key.many else value}, {})
        for value in _just_outside(key, interval):
            with pytest.raises(GreenlocError, match=name):
                build_config(cls, {**base, name: (value,) if key.many else value}, {})


def test_the_documented_ranges() -> None:
    """The brief's ranges, spelled out."""
    text = {name: key.range_text for name, key in RANGES.items()}
    assert text["aps"].startswith("1..64") and text["cells"].startswith("1..2000")
    assert text["coverage"].startswith("(0, 1]") and text["layouts"] == "1..10^4"
    assert text["plays"] == text["steps"] == "1..10^6" and text["snr_db"] == "[-50, 100]"
    assert text["calibration_draws"] == "2..10^4" and text["runs"] == "1..10^5"
    assert text["alpha"] == "(0, 1]" and text["window_seconds"] == "[0.1, 600]"
    assert text["play_seconds"] == "[0.1, 86400]"


def _default_text(value: Any) -> str:
    if isinstance(value, dict):
        return "none" if not value else ", ".join(f"{k} = {v}" for k, v in value.items())
    if isinstance(value, tuple):
        return ", ".join(map(_default_text, value)) if value else "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


@pytest.mark.parametrize(("cls", "doc"), [(SimulationConfig, "docs/study.md"),
                                          (ValidationConfig, "docs/validation.md")])
def test_docs_table_lists_every_key_with_type_default_and_range(cls: type, doc: str) -> None:
    text = (ROOT / doc).read_text(encoding="utf-8")
    defaults = flat_values(cls())
    for name, key in flat_keys(cls).items():
        row = (f"| `{name}` | {key.type_text} | {_default_text(defaults[name])} | "
               f"{key.range_text} |")
        assert row in text, row
    for name, key in OPTION_RANGES.items():
        row = f"| `--{name.replace('_', '-')}` | {key.type_text} | {key.range_text} |"
        assert row in (ROOT / "docs/study.md").read_text(encoding="utf-8"), row


# ----------------------------------------------------------------- silent wrong results


@pytest.mark.parametrize(("option", "value", "words"), [
    ("--aps", "5,5", "aps lists 5 more than once"),
    ("--cells", "10,20,10", "cells lists 10 more than once"),
    ("--coverage", "0.5,0.5", "coverage lists 0.5 more than once"),
    ("--coverage", "0.5,0.50", "coverage lists 0.5 more than once"),
    ("--policies", "greedy,softmax,greedy", "policies lists 'greedy' more than once"),
    ("--aps", "5,,6", "empty item"),
])
def test_repeated_or_empty_list_items_are_refused_before_any_output(
        tmp_path: Path, option: str, value: str, words: str) -> None:
    out = tmp_path / "out"
    _refused(_invoke("simulate", "--out", str(out), *TINY, option, value), words)
    assert not out.exists()


def test_repeated_sequences_are_refused(tmp_path: Path) -> None:
    nowhere = str(tmp_path / "nowhere")
    for option in ("--train-sequences", "--test-sequences"):
        _refused(_invoke("validate", "--sphere", nowhere, "--out", str(tmp_path / "o"), option,
                         "00001,00002,00001"), "lists '00001' more than once")
    _refused(_invoke("convert-sphere", nowhere, str(tmp_path / "dst"), "--sequence", "00001",
                     "--sequence", "00001"), "--sequence gives 00001 more than once")
    assert not (tmp_path / "o").exists() and not (tmp_path / "dst").exists()


def test_config_file_keys_beside_a_study_table_are_refused(tmp_path: Path) -> None:
    config = tmp_path / "study.toml"
    config.write_text("plays = 5\nlayouts = 2\n[simulation]\naps = [5]\n")
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(config)),
             "key(s) plays, layouts at the top level beside the [simulation]", "ignored")
    config.write_text("runs = 3\n[validation]\nseed = 1\n[simulation]\nplays = 2\n")
    for command in (["validate", "--sphere", str(tmp_path)], ["reproduce"]):
        _refused(_invoke(*command, "--out", str(tmp_path / "o"), "--config", str(config)),
                 "key(s) runs at the top level")
    config.write_text("[simulation]\nplays = 2\n[simulaton]\nplays = 3\n")
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(config)),
             "simulaton")
    config.write_text("simulation = 5\n")
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(config)),
             "simulation must be a table")
    assert not (tmp_path / "o").exists()


def test_a_study_command_needs_its_table_in_a_file_of_tables(tmp_path: Path) -> None:
    config = tmp_path / "validation.toml"
    config.write_text("[validation]\nruns = 1\n")
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(config)),
             "no [simulation] table")
    assert not (tmp_path / "o").exists()


def test_invalid_command_writes_nothing_and_the_corrected_one_runs(
        tmp_path: Path, quick_report: None) -> None:
    out = tmp_path / "o"
    _refused(_invoke("simulate", "--out", str(out), *TINY, "--aps", "5,5"))
    assert not out.exists()
    out.mkdir()
    for bad in (["--snr-db", "nan"], ["--workers", "0"], ["--dask-scheduler", "nonsense"],
                ["--plays", str(10**7)]):
        _refused(_invoke("simulate", "--out", str(out), *TINY, *bad))
        assert list(out.iterdir()) == [], bad
    result = _invoke("simulate", "--out", str(out), *TINY, "--aps", "5,6")
    assert result.exit_code == 0, result.output
    assert len(pd.read_parquet(out / "records.parquet")) == 2


# ----------------------------------------------------------------- one line, not a traceback


@pytest.mark.parametrize(("args", "words"), [
    (["--snr-db", "3100"], "snr_db must be in [-50, 100], got 3100.0"),
    (["--snr-db", "nan"], "snr_db must be in [-50, 100], got nan"),
    (["--snr-db", "-inf"], "snr_db"),
    (["--snr-db", "1e400"], "got inf"),
    (["--aps", str(10**20)], "aps values must be >= 1 and <= 64"),
    (["--aps", "0"], "aps values must be >= 1"),
    (["--cells", "100000"], "cells values must be >= 1 and <= 2000"),
    (["--coverage", "nan"], "coverage values must be in (0, 1]"),
    (["--coverage", "inf"], "coverage values must be in (0, 1]"),
    (["--coverage", "1e-400"], "coverage values must be in (0, 1], got [0.0]"),
    (["--plays", str(10**20)], "plays must be >= 1 and <= 10^6"),
    (["--plays", "1e20"], "'1e20' is not a valid integer"),
    (["--layouts", str(10**20)], "layouts must be >= 1 and <= 10^4"),
    (["--steps", "0"], "steps must be >= 1"),
    (["--calibration-draws", "1"], "calibration_draws must be >= 2"),
    (["--alpha", "0"], "alpha must be in (0, 1]"),
    (["--alpha", "nan"], "alpha"),
    (["--tau", "inf"], "tau must be in (0, 10^6]"),
    (["--epsilon", "-0.1"], "epsilon must be in [0, 1]"),
    (["--seed", "-1"], "seed must be >= 0"),
    (["--seed", str(10**30)], "seed must be >= 0 and <= 10^18"),
    (["--agent", "monkey"], "agent must be one of sarsa"),
    (["--label-mode", "fuzzy"], "label_mode must be one of hard, soft"),
    (["--workers", str(10**20)], "workers must be >= 1 and <= 256"),
])
def test_extreme_simulation_values_are_one_line_errors(tmp_path: Path, args: list[str],
                                                        words: str) -> None:
    out = tmp_path / "o"
    start = time.monotonic()
    _refused(_invoke("simulate", "--out", str(out), *TINY, *args), words)
    assert time.monotonic() - start < QUICK
    assert not out.exists()


@pytest.mark.parametrize(("args", "words"), [
    (["--play-seconds", "inf"], "play_seconds must be in [0.1, 86400], got inf"),
    (["--play-seconds", "nan"], "play_seconds"),
    (["--window-seconds", "1e-9"], "window_seconds must be in [0.1, 600], got 1e-09"),
    (["--window-seconds", "2", "--play-seconds", "1"], "at least one window"),
    (["--runs", str(10**20)], "runs must be >= 1 and <= 10^5"),
    (["--train-count", "0"], "train_count must be >= 1"),
    (["--pir-hit-prob", "1"], "weak_hit_prob must be in (0, 1)"),
    (["--weak-hit-prob", "0"], "weak_hit_prob must be in (0, 1)"),
    (["--min-mass", "0"], "min_mass must be in (0, 10^6]"),
    (["--emission-pseudocounts", "-1"], "emission_pseudocounts must be in [0, 10^9]"),
    (["--scenario", "a/b"], "scenario must be a name of 1 to 32 letters"),
    (["--scenario", "x" * 33], "scenario"),
    (["--oracle-weight", "1.5"], "oracle_weight must be in [0, 1]"),
])
def test_extreme_validation_values_are_one_line_errors(tmp_path: Path, args: list[str],
                                                        words: str) -> None:
    start = time.monotonic()
    _refused(_invoke("validate", "--sphere", str(tmp_path / "nowhere"), "--out",
                     str(tmp_path / "o"), *args), words)
    assert time.monotonic() - start < QUICK
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("text", "words"), [
    ("plays = inf\n", "bad value for 'plays'"),
    ("plays = nan\n", "bad value for 'plays'"),
    ("plays = 1e20\n", "plays must be >= 1 and <= 10^6"),
    ("plays = 1.5\n", "expected an integer"),
    ("plays = true\n", "expected an integer"),
    ("plays = [1, 2]\n", "not a list"),
    ("plays = 1979-05-27\n", "bad value for 'plays'"),
    ("aps = [[5]]\n", "bad value for 'aps'"),
    ("aps = {a = 1}\n", "not a table"),
    ("coverage = \"0.5,,1\"\n", "empty item"),
    ("snr_db = -inf\n", "snr_db must be in [-50, 100]"),
    ("seed = 1e300\n", "seed must be >= 0 and <= 10^18"),
    ("widgets = 3\n", "unknown key(s) widgets"),
])
def test_extreme_config_file_values_are_one_line_errors(tmp_path: Path, text: str,
                                                        words: str) -> None:
    config = tmp_path / "study.toml"
    config.write_text(text)
    start = time.monotonic()
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(config)),
             words)
    assert time.monotonic() - start < QUICK
    assert not (tmp_path / "o").exists()


def test_config_files_that_are_not_text(tmp_path: Path) -> None:
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(binary)),
             "not a text file")
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(tmp_path)),
             "is a folder, not a config file")
    _refused(_invoke("validate", "--out", str(tmp_path / "o"), "--config", str(tmp_path)),
             "is a folder")
    long = tmp_path / "long.toml"
    long.write_text("# comment\n" * 200_000)
    _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", str(long)),
             "longer than 1,048,576 bytes")
    if Path("/dev/zero").exists():  # an endless file ends too
        _refused(_invoke("simulate", "--out", str(tmp_path / "o"), "--config", "/dev/zero"),
                 "longer than")
    assert not (tmp_path / "o").exists()


def test_sphere_file_with_an_impossible_rss_names_the_file(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere")
    (root / "train" / "00002" / "acceleration.csv").write_text(
        "t,x,y,z,Kitchen_AP,Lounge_AP\n0.1,0,0,0,1e300,-80\n1.2,0,0,0,,-70\n")
    for args in (["sphere-audit", str(root)],
                 ["validate", "--sphere", str(root), "--out", str(tmp_path / "o"), "--runs", "1",
                  "--train-count", "1", "--no-progress"]):
        _refused(_invoke(*args), "00002/acceleration.csv: line 2", "1e+300 dBm")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("out", ["", " ", "file", "file/sub", "file/a/b"])
def test_output_paths_that_cannot_be_folders(tmp_path: Path, out: str) -> None:
    (tmp_path / "file").write_text("a file\n")
    target = out if not out.strip() else str(tmp_path / out)
    line = _refused(_invoke("simulate", "--out", target, *TINY))
    assert ("empty path" in line) if not out.strip() else ("cannot be an output folder" in line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_every_writing_command_checks_its_output_folder_first(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GREENLOC_SPHERE", raising=False)
    (tmp_path / "file").write_text("a file\n")
    bad = str(tmp_path / "file" / "out")
    nowhere = str(tmp_path / "nowhere")
    commands = [
        ["simulate", "--out", bad, *TINY],
        ["reproduce", "--out", bad],
        ["validate", "--sphere", nowhere, "--out", bad],
        ["fit", "--deployment", nowhere, "--train", nowhere, "--out", bad],
        ["run", "--deployment", nowhere, "--model", nowhere, "--stream", nowhere, "--out", bad],
        ["convert-sphere", nowhere, bad],
    ]
    for args in commands:
        _refused(_invoke(*args), "file/out: cannot be an output folder", "is not a folder")


def test_empty_input_paths_are_refused(tmp_path: Path) -> None:
    for args in (["simulate", "--out", str(tmp_path / "o"), "--config", ""],
                 ["validate", "--sphere", "", "--out", str(tmp_path / "o")],
                 ["sphere-audit", ""],
                 ["fit", "--deployment", "", "--train", "x", "--out", str(tmp_path / "o")]):
        _refused(_invoke(*args), "empty path")
    assert not (tmp_path / "o").exists()


def test_check_output_dir_accepts_new_and_existing_folders(tmp_path: Path) -> None:
    assert check_output_dir(tmp_path) == tmp_path
    assert check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    (tmp_path / "link").symlink_to(tmp_path / "gone")
    with pytest.raises(GreenlocError, match="broken symbolic link"):
        check_output_dir(tmp_path / "link" / "out")
    with pytest.raises(GreenlocError, match="cannot be an output folder"):
        check_output_dir(tmp_path / ("x" * 300))


def test_sphere_audit_options_are_checked(tmp_path: Path) -> None:
    nowhere = str(tmp_path / "nowhere")
    for args, words in ((["--window-seconds", "1e-9"], "window_seconds must be in [0.1, 600]"),
                        (["--window-seconds", "nan"], "window_seconds"),
                        (["--min-windows", "0"], "min_windows must be >= 1"),
                        (["--min-share", "5"], "min_share must be in (0, 1]")):
        _refused(_invoke("sphere-audit", nowhere, *args), words)


# ----------------------------------------------------------------- hangs and memory


def test_huge_studies_are_refused_at_once_with_their_size(tmp_path: Path) -> None:
    out = str(tmp_path / "o")
    start = time.monotonic()
    line = _refused(_invoke("simulate", "--out", out, "--layouts", "10000"),
                    "the study would record 360,000,000 plays", "layouts 10000 x aps 4 x cells 3",
                    f"limit of {MAX_RECORDS:,}", "split the grid")
    assert "reduce layouts or plays" in line
    _refused(_invoke("simulate", "--out", out, *TINY, "--steps", str(10**6)),
             "steps x (cells + aps) = 15,000,000", "use fewer steps")
    _refused(_invoke("simulate", "--out", out, *TINY, "--cells", "2000", "--aps", "64",
                     "--calibration-draws", "10000"), "1,280,000,000 values",
             "fewer calibration_draws")
    assert time.monotonic() - start < QUICK
    assert not (tmp_path / "o").exists()


def test_validation_records_are_bounded_on_the_data(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere")
    out = tmp_path / "o"
    start = time.monotonic()
    _refused(_invoke("validate", "--sphere", str(root), "--out", str(out), "--runs", "100000",
                     "--train-count", "1", "--policies", "greedy", "--play-seconds", "0.1",
                     "--window-seconds", "0.1", "--no-progress"),
             "the study would record 32,000,000 plays",
             "runs 100000 x controllers 4", "up to 80 plays per run", "fewer runs")
    assert time.monotonic() - start < QUICK
    assert not out.exists()


def test_reproduce_checks_the_sphere_study_before_simulating(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere", ("00001", "00002", "00003", "00004"))
    config = tmp_path / "study.toml"
    config.write_text("[simulation]\naps = [5]\ncells = [10]\ncoverage = [1.0]\nlayouts = 1\n"
                      "plays = 1\nsteps = 2\npolicies = [\"greedy\"]\n")
    out = tmp_path / "o"
    _refused(_invoke("reproduce", "--out", str(out), "--sphere", str(root), "--config",
                     str(config), "--workers", "1", "--no-progress"),
             "no labelled sequence 00006, 00007, 00008")
    assert not out.exists()


def test_deployment_timing_out_of_range_names_the_deployment(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere")
    converted = tmp_path / "converted"
    assert _invoke("convert-sphere", str(root), str(converted)).exit_code == 0
    deployment = converted / "deployment.toml"
    text = deployment.read_text()
    assert "window_seconds = 1.0" in text and "play_seconds = 60.0" in text
    deployment.write_text(text.replace("window_seconds = 1.0", "window_seconds = 0.05"))
    _refused(_invoke("fit", "--deployment", str(deployment), "--train",
                     str(converted / "00001"), "--out", str(tmp_path / "model")),
             "deployment.toml: line 5: [timing]: window_seconds must be in [0.1, 600], got 0.05")
    assert not (tmp_path / "model").exists()


def test_an_empty_policy_is_not_the_default_policy(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere")
    converted = tmp_path / "converted"
    assert _invoke("convert-sphere", str(root), str(converted)).exit_code == 0
    out = tmp_path / "run"
    _refused(_invoke("run", "--deployment", str(converted / "deployment.toml"), "--train",
                     str(converted / "00001"), "--stream", str(converted / "00002"),
                     "--policy", "", "--out", str(out), "--no-progress"), "unknown policy ''")
    assert not out.exists()


# ----------------------------------------------------------------- Click's own errors


@pytest.mark.parametrize(("args", "words"), [
    (["simulate", "--bogus"], "No such option '--bogus'"),
    (["simulate", *TINY], "Missing option '--out'"),
    (["simulate", "--out"], "'--out' requires an argument"),
    (["simulate", "--out", "OUT", "--plays", "many"], "'many' is not a valid integer"),
    (["simulate", "--out", "OUT", "--snr-db", "loud"], "'loud' is not a valid float"),
    (["nosuch"], "No such command 'nosuch'"),
    (["--bogus"], "No such option '--bogus'"),
    (["convert-sphere"], "Missing argument 'SRC'"),
    (["sphere-audit", "a", "b"], "unexpected extra argument"),
])
def test_usage_errors_are_one_line(tmp_path: Path, args: list[str], words: str) -> None:
    out = tmp_path / "o"
    line = _refused(_invoke(*[str(out) if a == "OUT" else a for a in args]), words)
    assert "--help" in line
    assert not out.exists()


def test_help_and_version_are_unchanged() -> None:
    for args in (["--help"], ["simulate", "--help"], ["validate", "-h"]):
        result = _invoke(*args)
        assert result.exit_code == 0, result.output
        assert result.output.startswith("Usage: ") and "Options:" in result.output
        assert "greenloc: error" not in result.output
    version = _invoke("--version")
    assert version.exit_code == 0 and version.output.startswith("greenloc, version ")


# ----------------------------------------------------------------- valid extremes


def test_extreme_valid_values_run_with_the_report(tmp_path: Path) -> None:
    out = tmp_path / "o"
    result = _invoke("simulate", "--out", str(out), "--aps", "1,64", "--cells", "1",
                     "--coverage", "1e-300,1", "--snr-db", "-50", "--steps", "1", "--plays",
                     "2", "--layouts", "1", "--policies", "softmax,always-on", "--tau", "1e-300",
                     "--alpha", "1e-300", "--seed", str(10**18), "--calibration-draws", "2",
                     "--workers", "1", "--no-progress")
    assert result.exit_code == 0, result.output
    records = pd.read_parquet(out / "records.parquet")
    assert len(records) == 2 * 2 * 2 * 2
    assert records["err_reinforced_m"].notna().all()
    assert (out / "report.md").is_file()


# ----------------------------------------------------------------- property over options

_DOCUMENTED = {"plays": (1, 10**6), "layouts": (1, 10**4), "aps": (1, 64), "cells": (1, 2000),
               "coverage": (0.0, 1.0), "snr_db": (-50.0, 100.0)}
"""The documented ranges of the options under test (coverage's lower end is open)."""
_CHEAP = {"plays": 3, "layouts": 2, "aps": 8, "cells": 12}
"""The largest valid value drawn for an integer option, so that a valid run is quick."""
_LISTS = ("aps", "cells", "coverage")
_JUNK = ["", " ", "nan", "inf", "-inf", "1e400", "1e20", "0x10", "1.5", "--", "five", "5,,6",
         ",", "٣", "+2", " 2 ", "1_0"]


def _ints(name: str) -> st.SearchStrategy[str]:
    low, high = _DOCUMENTED[name]
    return st.one_of(st.integers(-10**30, low - 1), st.integers(high + 1, 10**30),
                     st.integers(low, _CHEAP[name]), st.sampled_from([low - 1, high + 1])
                     ).map(str)


def _floats(name: str) -> st.SearchStrategy[str]:
    low, high = _DOCUMENTED[name]
    return st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(low, high), st.sampled_from([low, high])).map(repr)


def _value(name: str) -> st.SearchStrategy[str]:
    item = _floats(name) if name in ("coverage", "snr_db") else _ints(name)
    if name in _LISTS:
        item = st.lists(item, min_size=1, max_size=3).map(",".join)
    return st.one_of(item, st.sampled_from(_JUNK))


_CASES = st.sampled_from(sorted(_DOCUMENTED)).flatmap(
    lambda name: st.tuples(st.just(name), _value(name)))


def _parse(name: str, text: str) -> Any:
    """The documented meaning of an option's text: the value(s), or None if malformed."""
    kind = float if name in ("coverage", "snr_db") else int
    try:
        if name in _LISTS:
            items = text.split(",") if text.strip() else []
            if any(not item.strip() for item in items):
                return None
            return tuple(kind(item) for item in items)
        return kind(text)
    except ValueError:
        return None


def _valid(name: str, value: Any) -> bool:
    low, high = _DOCUMENTED[name]
    values = value if isinstance(value, tuple) else (value,)
    if not values or len(set(values)) != len(values):
        return False
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if not (low < v <= high if name == "coverage" else low <= v <= high):
            return False
    return True


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_CASES)
def test_any_option_value_runs_or_is_one_line_error(case: tuple[str, str]) -> None:
    """``simulate`` with one option drawn (huge, negative, NaN, inf, junk; everything
    else tiny): a value in its documented range runs and records the plays it
    should, anything else exits 2 with one line before any output."""
    name, text = case
    option = "--" + name.replace("_", "-")
    parsed = _parse(name, text)
    fixed = {"--layouts": "1", "--plays": "1", "--steps": "2", "--policies": "greedy",
             "--aps": "5", "--cells": "10", "--coverage": "1", "--workers": "1"}
    fixed[option] = text
    args = [f"{key}={value}" for key, value in fixed.items()]
    with tempfile.TemporaryDirectory() as tmp, \
            mock.patch("greenloc.reports.write_simulation_report", _stub_report):
        out = Path(tmp) / "o"
        result = CliRunner().invoke(main, ["simulate", f"--out={out}", *args, "--no-progress"])
        valid = parsed is not None and _valid(name, parsed)
        event(f"{name}: {'runs' if valid else 'refused'}")
        if valid:
            assert result.exit_code == 0, (case, result.output, result.exception)
            size = {k: len(parsed) if k == name and isinstance(parsed, tuple) else
                    parsed if k == name else 1 for k in _DOCUMENTED if k != "snr_db"}
            expected = size["plays"] * size["layouts"] * size["aps"] * size["cells"] * size[
                "coverage"]
            assert len(pd.read_parquet(out / "records.parquet")) == expected
        else:
            _refused(result)
            assert not out.exists()


# ----------------------------------------------------------------- issue 19: deployments,
# model folders and recordings that slipped through. Each refusal is the exact line, exit
# code 2, and nothing written.


def _exact(result: Result, line: str) -> None:
    assert _refused(result) == f"greenloc: error: {line}"


def _tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` with its bytes (what a refusal must leave unchanged)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The example deployment and a model folder fitted on it (read only)."""
    root = tmp_path_factory.mktemp("fitted")
    house = root / "house"
    assert _invoke("example", str(house)).exit_code == 0
    model = root / "model"
    result = _invoke("fit", "--deployment", str(house / "deployment.toml"), "--train",
                     str(house / "train-1"), "--train", str(house / "train-2"), "--out",
                     str(model))
    assert result.exit_code == 0, result.output
    return house, model


@pytest.fixture
def house(tmp_path: Path, fitted: tuple[Path, Path]) -> tuple[Path, Path]:
    """A copy of the example deployment and of its model folder, free to edit."""
    import shutil

    shutil.copytree(fitted[0], tmp_path / "house")
    shutil.copytree(fitted[1], tmp_path / "model")
    return tmp_path / "house", tmp_path / "model"


def _run_model(house: Path, model: Path, out: Path, *extra: str,
               deployment: Path | None = None) -> Result:
    return _invoke("run", "--deployment", str(deployment or house / "deployment.toml"),
                   "--model", str(model), "--stream", str(house / "stream"), "--out", str(out),
                   "--no-progress", *extra)


def _edit_state(model: Path, edit: Any) -> None:
    """Rewrite the model folder's localiser.npz after ``edit(arrays, meta)``."""
    import numpy as np

    path = model / "localiser.npz"
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"]))
    edit(arrays, meta)
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)


def _deployment_with(house: Path, **changes: Any) -> Path:
    from dataclasses import replace

    from greenloc.home.deployment import read_deployment, write_deployment

    path = house / "other.toml"
    write_deployment(replace(read_deployment(house), **changes), path)
    return path


def test_a_model_for_other_locations_coordinates_or_oracles_is_refused(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    from greenloc.home.deployment import Oracle, read_deployment

    home, model = house
    dep = read_deployment(home)
    out = tmp_path / "out"
    order = [1, 0, 2, 3, 4, 5]
    swapped = _deployment_with(home, locations=tuple(dep.locations[i] for i in order),
                               coords_m=dep.coords_m[order])
    _exact(_run_model(home, model, out, deployment=swapped),
           f"{model / 'model.toml'}: the model was fitted for the same locations in another "
           "order (cell0, "
           "cell1, cell2, cell3, cell4, cell5); the deployment has cell1, cell0, cell2, cell3, "
           "cell4, cell5: fit it for this deployment")
    moved = _deployment_with(home, coords_m=dep.coords_m * 2)
    _exact(_run_model(home, model, out, deployment=moved),
           f"{model / 'localiser.npz'}: the model's location coordinates differ from the "
           "deployment's; fit it for this deployment")
    more = _deployment_with(home, oracles=(*dep.oracles, Oracle("pir:cell1", "weak",
                                                                ("cell1",))))
    _exact(_run_model(home, model, out, deployment=more),
           f"{model / 'model.toml'}: the model was fitted for the oracles camera:cell5 (hard: "
           "cell5), pir:cell0 (weak: cell0), pir:cell3 (weak: cell3); the deployment has "
           "camera:cell5 (hard: cell5), pir:cell0 (weak: cell0), pir:cell3 (weak: cell3), "
           "pir:cell1 (weak: cell1): fit it for this deployment")
    assert not out.exists()


@pytest.mark.parametrize(("case", "line"), [
    ("deleted", "{w}: missing, although model.toml says the model has a weak sensors' table; "
                "fit the model again"),
    ("folder", "{w}: not a file (the weak sensors' table)"),
    ("shape", "{w}: the weak sensors' table must be (6, 6) log-probabilities, got shape (6, 5) "
              "of float64"),
    ("nan", "{w}: the weak sensors' table must hold finite log-probabilities (<= 0)"),
    ("sums", "{w}: the weak sensors' table's column 0 sums to 0.5 in probability, not 1 (each "
             "column is P(report | location))"),
])
def test_a_missing_or_bad_weak_table_names_the_file(house: tuple[Path, Path], tmp_path: Path,
                                                     case: str, line: str) -> None:
    import numpy as np

    home, model = house
    weak = model / "weak_table.npy"
    table = np.load(weak)
    weak.unlink()
    if case == "folder":
        weak.mkdir()
    elif case == "shape":
        np.save(weak, table[:, :5])
    elif case == "nan":
        table[0, 0] = np.nan
        np.save(weak, table)
    elif case == "sums":
        table[:, 0] = np.log(np.full(6, 0.5 / 6))
        np.save(weak, table)
    out = tmp_path / "out"
    _exact(_run_model(home, model, out), line.format(w=weak))
    assert not out.exists()


_DAMAGED = "; the state file is damaged or was not written by greenloc (fit the model again)"


@pytest.mark.parametrize(("edit", "line"), [
    (lambda a, m: a.update(error_prev=__import__("numpy").array([1.0, 2.0])),
     "error_prev must be one number >= 0 (inf before the first play), got [1.0, 2.0]"),
    (lambda a, m: a.update(error_prev=__import__("numpy").array("x")),
     "error_prev is not a numeric array (dtype <U1)"),
    (lambda a, m: m.update(plays_done="abc"),
     "plays_done must be a whole number >= 0, got 'abc'"),
    (lambda a, m: m.update(plays_done=-5), "plays_done must be a whole number >= 0, got -5"),
    (lambda a, m: m["method"]["options"].update(room_prior="x"),
     "the 'adaptive' update method's option room_prior must be of type float, got 'x'"),
    (lambda a, m: m.update(controller=[1, 2]), "controller must be a table or null, got [1, 2]"),
    (lambda a, m: m["method"].update(options=[1]),
     "method must be a table of a name, options (a table) and arrays (a list of names), got "
     "{'arrays': [], 'name': 'adaptive', 'options': [1]}"),
    (lambda a, m: m.update(model_options=[1]), "model_options must be a table, got [1]"),
    (lambda a, m: m.update(agent=[1]), "agent must be a table or null, got [1]"),
    (lambda a, m: a.update(means=a["means"] * __import__("numpy").nan),
     "every mean of the model is NaN: it models no access point"),
    (lambda a, m: a.update(stds=a["stds"] * 1e300),
     "a standard deviation of the model is above 1000 dB"),
    (lambda a, m: a.pop("means"), "it lacks the array 'means'"),
])
def test_a_hand_edited_state_file_is_one_line(house: tuple[Path, Path], tmp_path: Path,
                                               edit: Any, line: str) -> None:
    home, model = house
    _edit_state(model, edit)
    out = tmp_path / "out"
    _exact(_run_model(home, model, out), f"{model / 'localiser.npz'}: {line}{_DAMAGED}")
    assert not out.exists()


def test_options_given_with_a_model_apply_and_config_records_what_ran(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    import tomllib

    home, model = house
    assert _run_model(home, model, tmp_path / "own").exit_code == 0
    assert _run_model(home, model, tmp_path / "paper", "--method", "paper").exit_code == 0
    own = tomllib.loads((tmp_path / "own" / "config.toml").read_text())["run"]
    paper = tomllib.loads((tmp_path / "paper" / "config.toml").read_text())["run"]
    assert own["method"] == "adaptive" and paper["method"] == "paper"
    assert (tmp_path / "own" / "windows.csv").read_bytes() != \
        (tmp_path / "paper" / "windows.csv").read_bytes()
    # a folder fitted with the paper's method runs it, and config.toml says so
    fitted = tmp_path / "model-paper"
    assert _invoke("fit", "--deployment", str(home / "deployment.toml"), "--train",
                   str(home / "train-1"), "--out", str(fitted), "--method", "paper",
                   "--label-mode", "hard").exit_code == 0
    assert _run_model(home, fitted, tmp_path / "ran").exit_code == 0
    ran = tomllib.loads((tmp_path / "ran" / "config.toml").read_text())["run"]
    assert (ran["method"], ran["label_mode"]) == ("paper", "hard")


def test_a_fit_setting_that_would_change_a_fitted_model_is_refused(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    dep = home / "deployment.toml"
    dep.write_text(dep.read_text() + "\n[controller]\nmin_std_db = 2.0\n")
    out = tmp_path / "out"
    _exact(_run_model(home, model, out),
           f"{dep}: [controller]: min_std_db = 2.0, but the model in {model} was fitted with "
           "min_std_db = 1.0; a fit setting cannot change a fitted model: fit it again, or "
           "remove the key")
    assert not out.exists()


@pytest.mark.parametrize(("old", "new", "line"), [
    ("active_w = 3.5", "active_w = 1e308",
     "line 66: [[oracles]] 'camera:cell5': active_w must be in [0, 10000], got 1e+308"),
    ("switch_on_j = 5.0", "switch_on_j = 1e9",
     "line 68: [[oracles]] 'camera:cell5': switch_on_j must be in [0, 1e+07], got 1000000000.0"),
    ("x = 0.5", "x = 1e308",
     "line 11: [[locations]] 'cell0': x (metres) must be in [-100000, 100000], got 1e+308"),
    ("position = [-1.121, 0.961, 1.0]", "position = [-1e300, 0.961, 1.0]",
     "line 47: [[access_points]] 'ap1': position (metres) must be in [-100000, 100000], got "
     "-1e+300"),
])
def test_numbers_that_would_overflow_are_refused_with_file_table_and_key(
        house: tuple[Path, Path], tmp_path: Path, old: str, new: str, line: str) -> None:
    home, _ = house
    dep = home / "deployment.toml"
    dep.write_text(dep.read_text().replace(old, new, 1))
    out = tmp_path / "out"
    _exact(_invoke("run", "--deployment", str(dep), "--train", str(home / "train-1"),
                   "--stream", str(home / "stream"), "--out", str(out), "--no-progress"),
           f"{dep}: {line}")
    assert not out.exists()


def test_summary_json_is_strict_json(house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    assert _run_model(home, model, tmp_path / "out").exit_code == 0

    def refuse(name: str) -> None:
        raise AssertionError(f"summary.json holds {name}")

    summary = json.loads((tmp_path / "out" / "summary.json").read_text(),
                         parse_constant=refuse)
    assert summary["energy_j"] > 0


def test_fit_warns_for_a_location_without_training_evidence(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    home, _ = house
    labels = home / "train-1" / "labels.csv"
    rows = labels.read_text().splitlines()
    one = [",".join([*r.split(",")[:2], "cell0"]) for r in rows[1:]]
    labels.write_text("\n".join([rows[0], *one]) + "\n")
    out = tmp_path / "m"
    result = _invoke("fit", "--deployment", str(home / "deployment.toml"), "--train",
                     str(labels.parent), "--out", str(out))
    assert result.exit_code == 0, result.output
    assert result.stderr == (
        "greenloc: warning: no labelled window with RSS for location(s) cell1, cell2, cell3, "
        "cell4, cell5: the model knows them only by the house-wide prior (labelled "
        "windows with RSS per location: cell0 300, cell1 0, cell2 0, cell3 0, cell4 0, "
        "cell5 0)\n")
    assert "cell0 300, cell1 0" in result.stdout


def test_no_command_writes_into_its_inputs(house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    dep = str(home / "deployment.toml")
    stream, train = home / "stream", home / "train-1"
    before = {p: _tree(p) for p in (home, model)}
    never = "greenloc never writes into its inputs: choose another output folder"
    _exact(_run_model(home, model, stream),
           f"{stream}: the output folder is the stream recording (--stream) {stream}; {never}")
    _exact(_run_model(home, model, model),
           f"{model}: the output folder is the model folder (--model) {model}; {never}")
    _exact(_run_model(home, model, model / "run"),
           f"{model / 'run'}: the output folder is inside the model folder (--model) {model}; "
           f"{never}")
    _exact(_run_model(home, model, home),
           f"{home}: the output folder is the deployment's folder {home}; {never}")
    _exact(_invoke("fit", "--deployment", dep, "--train", str(train), "--out", str(train)),
           f"{train}: the output folder is the training recording (--train) {train}; {never}")
    sphere = _sphere_folder(tmp_path / "sphere")
    inside = sphere / "train"
    sphere_before = _tree(sphere)
    _exact(_invoke("convert-sphere", str(sphere), str(inside)),
           f"{inside}: the output folder is inside the SPHERE data folder {sphere}; {never}")
    assert _tree(sphere) == sphere_before
    assert {p: _tree(p) for p in (home, model)} == before


def test_example_into_an_empty_path_is_refused(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["example", ""], prog_name="greenloc")
    _exact(result, "Invalid value for 'DST': an empty path (or one with a NUL character) is "
                   "not a path (see 'greenloc example --help')")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("case", "line"), [
    ("appended", "{rss}: line 302: t = 9e+06 s is 8.9997e+06 s after the packet before it "
                 "({rss}: line 301, t = 299.776 s): that gap is 99.9967 % of the recording's "
                 "span"),
    ("prepended", "{rss}: line 2: t = -9e+06 s is 9e+06 s before the packet after it ({rss}: "
                  "line 3, t = 0.165 s): that gap is 99.9967 % of the recording's span"),
    ("end", "{span}: end = 9e+06 s is 8.9997e+06 s after the last packet ({rss}: line 301, "
            "t = 299.776 s): that gap is 99.9967 % of the recording's span"),
    ("far", "{rss}: line 302: column t: 1e+12 s is beyond +-1e+10 s (times are seconds: not "
            "milliseconds, nor a time far off)"),
])
def test_a_stray_timestamp_is_refused_with_its_file_and_line(
        house: tuple[Path, Path], tmp_path: Path, case: str, line: str) -> None:
    home, model = house
    rss = home / "stream" / "rss.csv"
    span = home / "stream" / "recording.toml"
    rows = rss.read_text().splitlines()
    if case == "appended":
        rows.append("9000000,-60,-70,,")
    elif case == "prepended":
        rows.insert(1, "-9000000,-60,-70,,")
    elif case == "far":
        rows.append("1e12,-60,-70,,")
    else:
        span.write_text("start = 0\nend = 9e6\n")
    rss.write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    start = time.monotonic()
    result = _run_model(home, model, out)
    assert time.monotonic() - start < QUICK
    tail = ("; a stray timestamp? Correct or remove the row (or check the recording's start "
            "and end times), or split the recording at the gap into two folders")
    _exact(result, line.format(rss=rss, span=span) + ("" if case == "far" else tail))
    assert not out.exists()


@pytest.mark.parametrize(("name", "what"), [("recording.toml", "the recording's time span, "
                                                               "a TOML file"),
                                            ("labels.csv", "the location labels")])
def test_a_folder_in_place_of_a_recording_file_is_refused(
        house: tuple[Path, Path], tmp_path: Path, name: str, what: str) -> None:
    home, model = house
    target = home / "stream" / name
    if target.exists():
        target.unlink()
    target.mkdir()
    out = tmp_path / "out"
    _exact(_run_model(home, model, out), f"{target}: not a file ({what})")
    assert not out.exists()


def test_convert_sphere_checks_every_sequence_before_writing(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere", ("00001", "00002"))
    dst = tmp_path / "dst"
    bad = root / "train" / "00002" / "acceleration.csv"
    good = bad.read_text()
    bad.write_text("t,x\n1,2\n")
    _exact(_invoke("convert-sphere", str(root), str(dst)),
           f"{bad}: missing column(s) Kitchen_AP, Lounge_AP; the header has t, x")
    bad.write_text(good)
    meta = root / "train" / "00002" / "meta.json"
    meta.write_text("{bad")
    _exact(_invoke("convert-sphere", str(root), str(dst)),
           f"{meta}: not valid JSON (line 1, column 2: Expecting property name enclosed in "
           "double quotes)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sphere"]  # no dst, no leftovers
    meta.write_text(json.dumps({"annotators": [1], "start": 0, "end": 4.0}))
    assert _invoke("convert-sphere", str(root), str(dst)).exit_code == 0
    written = _tree(dst)
    _exact(_invoke("convert-sphere", str(root), str(dst)),
           f"{dst}: exists and is not an empty folder; convert-sphere writes a fresh folder "
           "(remove it, or choose another)")
    assert _tree(dst) == written


@pytest.mark.parametrize(("table", "extra", "line"), [
    ("[controller]\nalpha = 5.0\n", (), "{dep}: [controller]: alpha must be in (0, 1], got 5.0"),
    ("[controller]\npolicy = \"foo\"\n", (),
     "{dep}: [controller]: unknown policy 'foo'; choose one of greedy, epsilon-greedy, softmax, "
     "always-on, always-off"),
    ("[controller]\nseed = -1\n", (),
     "{dep}: [controller]: seed must be >= 0 and <= 10^18, got -1"),
    ("", ("--oracle-weight", "0.3"),
     "command line: oracle_weight does not apply to the 'adaptive' update method (set its own "
     "options in [method])"),
])
def test_controller_errors_name_the_file_the_table_and_the_key(
        house: tuple[Path, Path], tmp_path: Path, table: str, extra: tuple[str, ...],
        line: str) -> None:
    home, model = house
    dep = home / "deployment.toml"
    dep.write_text(dep.read_text() + "\n" + table)
    out = tmp_path / "out"
    _exact(_run_model(home, model, out, *extra), line.format(dep=dep))
    assert not out.exists()


def test_run_interrupted_says_it_saved_nothing(house: tuple[Path, Path], tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("greenloc.offline.run.run_command", interrupted)
    home, model = house
    result = _run_model(home, model, tmp_path / "out")
    assert result.exit_code == 130
    assert result.stderr == ("greenloc: interrupted; run saves nothing before it finishes (it "
                             "does not resume): run the same command again to start over\n")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------- issue 25: model folders


@pytest.mark.parametrize(("key", "value"), [("window_seconds", 0.5), ("play_seconds", 30.0)])
def test_a_model_fitted_at_other_window_or_play_lengths_is_refused(
        house: tuple[Path, Path], tmp_path: Path, key: str, value: float) -> None:
    import tomllib

    home, model = house
    fitted_at = tomllib.loads((model / "model.toml").read_text())["model"]
    assert (fitted_at["window_seconds"], fitted_at["play_seconds"]) == (1.0, 60.0)
    dep = home / "deployment.toml"
    dep.write_text(dep.read_text().replace(f"{key} = {fitted_at[key]}", f"{key} = {value}", 1))
    out = tmp_path / "out"
    _exact(_run_model(home, model, out),
           f"{model / 'model.toml'}: the model was fitted at [model] {key} = "
           f"{fitted_at[key]!r}, the deployment's [timing] has {key} = {value!r}: fit it for "
           "this deployment's timing")
    assert not out.exists()


def test_a_model_toml_without_timing_is_read_as_before(house: tuple[Path, Path],
                                                        tmp_path: Path) -> None:
    """A folder written before model.toml recorded the timing holds nothing to check."""
    home, model = house
    info = model / "model.toml"
    info.write_text("".join(line for line in info.read_text().splitlines(keepends=True)
                            if not line.startswith(("window_seconds", "play_seconds"))))
    assert _run_model(home, model, tmp_path / "out").exit_code == 0


def _without_table(path: Path, table: str) -> None:
    """Remove ``[table]`` (its header and keys, up to the next table) from a TOML file."""
    lines, keep, out = path.read_text().splitlines(keepends=True), True, []
    for line in lines:
        if line.startswith("["):
            keep = line.strip() != f"[{table}]"
        if keep:
            out.append(line)
    path.write_text("".join(out))


def test_a_fit_setting_is_checked_against_the_state_file_without_settings(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    import tomllib

    home, model = house
    _without_table(model / "model.toml", "settings")
    assert "settings" not in tomllib.loads((model / "model.toml").read_text())
    dep = home / "deployment.toml"
    plain = dep.read_text()
    dep.write_text(plain + "\n[controller]\nmin_std_db = 2.0\n")
    out = tmp_path / "out"
    _exact(_run_model(home, model, out),
           f"{dep}: [controller]: min_std_db = 2.0, but the model in {model} was fitted with "
           "min_std_db = 1.0; a fit setting cannot change a fitted model: fit it again, or "
           "remove the key")
    assert not out.exists()
    dep.write_text(plain)
    assert _run_model(home, model, out).exit_code == 0
    ran = tomllib.loads((out / "config.toml").read_text())["run"]
    assert ran["min_std_db"] == 1.0


def test_settings_that_contradict_the_state_file_are_refused(house: tuple[Path, Path],
                                                              tmp_path: Path) -> None:
    home, model = house
    info = model / "model.toml"
    info.write_text(info.read_text().replace("min_std_db = 1.0", "min_std_db = 2.0", 1))
    out = tmp_path / "out"
    _exact(_run_model(home, model, out),
           f"{info}: [settings] min_std_db = 2.0, but {model / 'localiser.npz'} was fitted at "
           "min_std_db = 1.0: the folder was edited or mixed from two fits; fit the model again")
    assert not out.exists()


@pytest.mark.parametrize(("old", "new", "line"), [
    ("locations = [", "locations = 5\nold_locations = [",
     "[model] locations must be a list of names, got 5; fit the model again"),
    ("access_points = [", "access_points = [1, 2]\nold_access_points = [",
     "[model] access_points must be a list of names, got [1, 2]; fit the model again"),
    ("window_seconds = 1.0", 'window_seconds = "1"',
     "[model] window_seconds must be a number of seconds, got '1'; fit the model again"),
    ("[settings]", "[old_settings]",
     "[settings] must be a table, got 3; fit the model again"),
])
def test_a_hand_edited_model_toml_is_one_line(house: tuple[Path, Path], tmp_path: Path,
                                              old: str, new: str, line: str) -> None:
    home, model = house
    info = model / "model.toml"
    text = info.read_text()
    assert old in text
    top = "settings = 3\n" if old == "[settings]" else ""
    info.write_text(top + text.replace(old, new, 1))
    out = tmp_path / "out"
    _exact(_run_model(home, model, out), f"{info}: {line}")
    assert not out.exists()


def test_a_weak_table_that_is_an_npz_archive_is_refused(house: tuple[Path, Path],
                                                        tmp_path: Path) -> None:
    import numpy as np

    home, model = house
    weak = model / "weak_table.npy"
    table = np.load(weak)
    with weak.open("wb") as fh:
        np.savez(fh, table=table)
    out = tmp_path / "out"
    _exact(_run_model(home, model, out),
           f"{weak}: an .npz archive, not one table (the weak sensors' table is one .npy "
           "array); fit the model again")
    assert not out.exists()


# ------------------------------------------------- issue 25: times on another clock


def _shift(path: Path, columns: tuple[str, ...], by_s: float, rows: slice = slice(None)
           ) -> None:
    frame = pd.read_csv(path, keep_default_na=False)
    frame.loc[frame.index[rows], list(columns)] += by_s
    frame.to_csv(path, index=False)


def test_labels_shifted_off_the_rss_are_refused_by_fit(house: tuple[Path, Path],
                                                       tmp_path: Path) -> None:
    home, _ = house
    labels, rss = home / "train-1" / "labels.csv", home / "train-1" / "rss.csv"
    _shift(labels, ("start", "end"), 1e6)
    out = tmp_path / "m"
    _exact(_invoke("fit", "--deployment", str(home / "deployment.toml"), "--train",
                   str(labels.parent), "--train", str(home / "train-2"), "--out", str(out)),
           f"{labels}: its times [1000000, 1000300] s do not overlap the recording's RSS "
           f"[0, 300) s ({rss}); times are seconds on the clock of rss.csv (correct the times, "
           "or check that both files come from the same recording)")
    assert not out.exists()


def test_rss_on_unix_time_against_labels_from_zero_is_refused_by_run(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    rss, labels = home / "stream" / "rss.csv", home / "stream" / "labels.csv"
    _shift(rss, ("t",), 1_700_000_000.0)
    out = tmp_path / "out"
    _exact(_run_model(home, model, out),
           f"{labels}: its times [0, 300] s do not overlap the recording's RSS "
           f"[1700000000, 1700000300) s ({rss}); times are seconds on the clock of rss.csv "
           "(correct the times, or check that both files come from the same recording)")
    assert not out.exists()
    labels.unlink()
    oracles = home / "stream" / "oracles.csv"
    result = _run_model(home, model, out)
    assert _refused(result).startswith(f"greenloc: error: {oracles}: its times [")
    assert not out.exists()


def test_oracles_partly_off_the_rss_are_warned_about_with_the_share_dropped(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    oracles, rss = home / "stream" / "oracles.csv", home / "stream" / "rss.csv"
    n = len(pd.read_csv(oracles))
    _shift(oracles, ("start", "end"), 1e6, slice(0, 24))
    result = _run_model(home, model, tmp_path / "out")
    assert result.exit_code == 0, result.output
    assert result.stderr == (
        f"greenloc: warning: {oracles}: 24 of {n} rows ({100 * 24 / n:.3g} %) lie outside the "
        f"recording's RSS [0, 300) s ({rss}) and are dropped\n")


def test_convert_sphere_and_sphere_audit_refuse_labels_off_the_rss(tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere", ("00001",))
    labels = root / "train" / "00001" / "location_0.csv"
    _shift(labels, ("start", "end"), 1e6)
    line = (f"{labels}: its times [1000000, 1000004] s do not overlap the recording's RSS "
            f"[0, 4) s ({labels.parent / 'acceleration.csv'}); times are seconds on the clock "
            "of acceleration.csv (correct the times, or check that both files come from the "
            "same recording)")
    dst = tmp_path / "dst"
    _exact(_invoke("convert-sphere", str(root), str(dst)), line)
    _exact(_invoke("sphere-audit", str(root)), line)
    assert not dst.exists()


# ------------------------------------------------------- issue 25: tracebacks, names


@pytest.mark.parametrize("value", ['{ type = ["tasmota"], device = "p" }', "{ type = { a = 1 } }",
                                   "{ type = 3 }"])
def test_an_actuator_type_that_is_not_a_name_is_refused(house: tuple[Path, Path],
                                                        tmp_path: Path, value: str) -> None:
    import tomllib

    home, _ = house
    dep = home / "deployment.toml"
    text = dep.read_text()
    dep.write_text(text.replace("switch_on_j = 5.0\n", f"switch_on_j = 5.0\nactuator = {value}\n",
                                1))
    kind = tomllib.loads(f"a = {value}")["a"]["type"]
    out = tmp_path / "m"
    line = _refused(_invoke("fit", "--deployment", str(dep), "--train", str(home / "train-1"),
                            "--out", str(out)))
    assert line.endswith(f"[[oracles]] 'camera:cell5': actuator needs a type (a name), got "
                         f"{kind!r}"), line
    assert line.startswith(f"greenloc: error: {dep}: line "), line
    assert not out.exists()


def test_a_recording_that_is_a_symlink_to_itself_is_refused(house: tuple[Path, Path],
                                                             tmp_path: Path) -> None:
    import shutil

    home, model = house
    train = home / "train-1"
    shutil.rmtree(train)
    train.symlink_to("train-1")
    out = tmp_path / "m"
    loop = ("a loop of symbolic links (a link that leads back to itself); give the folder or "
            "file itself")
    _exact(_invoke("fit", "--deployment", str(home / "deployment.toml"), "--train", str(train),
                   "--out", str(out)),
           f"Invalid value for '--train': {train}: {loop} (see 'main fit --help')")
    _exact(_run_model(home, model, out, "--stream", str(train)),
           f"Invalid value for '--stream': {train}: {loop} (see 'main run --help')")
    assert not out.exists()


def test_example_into_a_symlink_to_an_empty_folder_writes_into_that_folder(
        tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    link = tmp_path / "dst"
    link.symlink_to(empty)
    result = _invoke("example", str(link))
    assert result.exit_code == 0, result.output
    assert link.is_symlink() and (empty / "deployment.toml").is_file()
    assert sorted(p.name for p in empty.iterdir()) == ["deployment.toml", "stream", "train-1",
                                                       "train-2"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dst", "empty"]  # no leftovers


@pytest.mark.parametrize(("args", "line"), [
    (["--scenario", "l"], "scenario 'l' is not scenario 'L' (scenario names are "
                          "case-sensitive): write L, or name a study of your own otherwise"),
    (["--scenario", "b", "--train-sequences", "00001"],
     "scenario 'b' is not scenario 'B' (scenario names are case-sensitive): write B, or name "
     "a study of your own otherwise"),
    (["--scenario", "mine"],
     "scenario 'mine' is none of A, B, L, S: a study of your own names its sequences "
     "(--train-sequences or --test-sequences, or the config file's train_sequences or "
     "test_sequences); for a preset's protocol, choose the preset"),
])
def test_validate_refuses_a_scenario_name_that_would_run_another_protocol(
        tmp_path: Path, args: list[str], line: str) -> None:
    sphere = _sphere_folder(tmp_path / "sphere")
    out = tmp_path / "v"
    _exact(_invoke("validate", "--sphere", str(sphere), "--out", str(out), "--runs", "1",
                   "--no-progress", *args), line)
    assert not out.exists()


# ---------------------------------------------------------- issue 25: run and [live]


def test_run_refuses_a_misspelt_live_key(house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    dep = home / "deployment.toml"
    dep.write_text(dep.read_text().replace("[live]\n", "[live]\nexclud = [\"camera:cell5\"]\n",
                                           1))
    out = tmp_path / "out"
    line = _refused(_run_model(home, model, out))
    assert line.startswith(f"greenloc: error: {dep}: [live]: unknown key(s) exclud; valid "
                           "keys: "), line
    assert not out.exists()


def test_run_books_an_excluded_camera_always_on_as_serve_does(house: tuple[Path, Path],
                                                              tmp_path: Path) -> None:
    from greenloc.home.deployment import read_deployment

    home, model = house
    dep = home / "deployment.toml"
    assert _run_model(home, model, tmp_path / "switched").exit_code == 0
    dep.write_text(dep.read_text().replace("[live]\n", "[live]\nexclude = [\"camera:cell5\"]\n",
                                           1))
    assert _run_model(home, model, tmp_path / "kept").exit_code == 0
    switched = json.loads((tmp_path / "switched" / "summary.json").read_text())
    kept = json.loads((tmp_path / "kept" / "summary.json").read_text())
    # every other oracle of the example is never switched (PIRs): now all are on throughout
    assert {o.actuator_type for o in read_deployment(home).oracles
            if o.name != "camera:cell5"} == {"never"}
    assert switched["energy_j"] < switched["energy_always_on_j"]
    assert kept["energy_j"] == pytest.approx(kept["energy_always_on_j"])
    assert kept["energy_j"] > switched["energy_j"]


# ------------------------------------------------------------ issue 25: bounded work


def test_em_iterations_are_bounded_in_method_and_in_the_state_file(
        house: tuple[Path, Path], tmp_path: Path) -> None:
    home, model = house
    dep = home / "deployment.toml"
    plain = dep.read_text()
    dep.write_text(plain + "\n[method]\nem_iterations = 1000000000\n")
    out = tmp_path / "out"
    start = time.monotonic()
    _exact(_invoke("run", "--deployment", str(dep), "--train", str(home / "train-1"),
                   "--stream", str(home / "stream"), "--out", str(out), "--no-progress"),
           f"{dep}: [method]: em_iterations must be an integer >= 1 and <= 100, got 1000000000")
    dep.write_text(plain)
    _edit_state(model, lambda a, m: m["method"]["options"].update(em_iterations=10**9))
    _exact(_run_model(home, model, out),
           f"{model / 'localiser.npz'}: em_iterations must be an integer >= 1 and <= 100, got "
           "1000000000")
    assert time.monotonic() - start < QUICK
    assert not out.exists()


def test_a_dask_cluster_that_cannot_run_the_study_leaves_no_folder(tmp_path: Path) -> None:
    out = tmp_path / "o"
    _exact(_invoke("simulate", "--out", str(out), *TINY[:-3], "--dask-scheduler",
                   "tcp://127.0.0.1:1", "--workers", "2"),
           "--workers sets the local worker processes; with --dask-scheduler the cluster's "
           "workers run the tasks: give one of the two")
    line = _refused(_invoke("simulate", "--out", str(out), *TINY[:-3], "--dask-scheduler",
                            "tcp://127.0.0.1:1", "--no-progress"))
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'" in line, line
    assert not out.exists()  # neither config.toml nor identity.json begun


@pytest.mark.parametrize(("case", "line"), [
    ("npy", "{state}: not a localiser state file (an .npz archive, which greenloc fit "
            "writes); fit the model again"),
    ("weak", "{info}: [model] weak_table must be true or false, got 'yes'; fit the model "
             "again"),
    ("smoothing", "{info}: [settings] smoothing must be a number, got 'x'; fit the model "
                  "again"),
])
def test_a_model_folder_with_a_wrong_kind_of_value_is_one_line(
        house: tuple[Path, Path], tmp_path: Path, case: str, line: str) -> None:
    import re

    import numpy as np

    home, model = house
    state, info = model / "localiser.npz", model / "model.toml"
    if case == "npy":
        with state.open("wb") as fh:
            np.save(fh, np.zeros(3))
    elif case == "weak":
        info.write_text(info.read_text().replace("weak_table = true", 'weak_table = "yes"', 1))
    else:
        head, settings = info.read_text().split("[settings]\n")
        info.write_text(head + "[settings]\n" + re.sub(r"(?m)^smoothing = .*$",
                                                       'smoothing = "x"', settings, count=1))
    out = tmp_path / "out"
    _exact(_run_model(home, model, out), line.format(state=state, info=info))
    assert not out.exists()


def test_convert_sphere_into_a_symlink_to_an_empty_folder_writes_into_that_folder(
        tmp_path: Path) -> None:
    root = _sphere_folder(tmp_path / "sphere", ("00001",))
    empty = tmp_path / "empty"
    empty.mkdir()
    link = tmp_path / "dst"
    link.symlink_to(empty)
    result = _invoke("convert-sphere", str(root), str(link))
    assert result.exit_code == 0, result.output
    assert link.is_symlink()
    assert sorted(p.name for p in empty.iterdir()) == ["00001", "deployment.toml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dst", "empty", "sphere"]


def test_example_into_a_broken_link_or_under_a_file_is_refused(tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    broken.symlink_to(tmp_path / "nowhere")
    _exact(_invoke("example", str(broken)),
           f"{broken}: a broken symbolic link (to {tmp_path / 'nowhere'}); remove it, or "
           "choose another folder")
    afile = tmp_path / "afile"
    afile.write_text("x")
    _exact(_invoke("example", str(afile / "sub")), f"{afile / 'sub'}: {afile} is not a folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "broken"]


def test_studies_do_not_write_into_the_sphere_folder(tmp_path: Path) -> None:
    sphere = _sphere_folder(tmp_path / "sphere")
    before = _tree(sphere)
    never = "greenloc never writes into its inputs: choose another output folder"
    inside = sphere / "out"
    _exact(_invoke("validate", "--sphere", str(sphere), "--out", str(inside), "--runs", "1",
                   "--no-progress"),
           f"{inside}: the output folder is inside the SPHERE data folder {sphere}; {never}")
    _exact(_invoke("reproduce", "--sphere", str(sphere), "--out", str(sphere),
                   "--no-progress"),
           f"{sphere}: the output folder is the SPHERE data folder {sphere}; {never}")
    assert _tree(sphere) == before and not inside.exists()


def test_a_nan_method_option_is_refused(house: tuple[Path, Path], tmp_path: Path) -> None:
    home, _ = house
    dep = home / "deployment.toml"
    dep.write_text(dep.read_text() + "\n[method]\noffset_min_dbm = nan\n")
    out = tmp_path / "out"
    _exact(_invoke("run", "--deployment", str(dep), "--train", str(home / "train-1"),
                   "--stream", str(home / "stream"), "--out", str(out), "--no-progress"),
           f"{dep}: [method]: offset_min_dbm must be an RSS in [-130, 0] dBm, got nan")
    assert not out.exists()
