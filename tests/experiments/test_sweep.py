"""The simulation sweep: identical records whatever the backend, resumable, clear errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from greenloc.cli import main
from greenloc.experiments.config import SimulationConfig
from greenloc.experiments.simulation import run_simulation, simulation_tasks
from greenloc.records import SIMULATION

SMALL = SimulationConfig(aps=(5,), cells=(10,), coverage=(0.5, 1.0),
                         policies=("greedy", "softmax"), layouts=3, plays=6, steps=20, seed=3)


def _records(folder: Path) -> pd.DataFrame:
    return pd.read_parquet(folder / "records.parquet")


def test_records_have_the_documented_columns(tmp_path: Path) -> None:
    records = run_simulation(SMALL, tmp_path / "a", workers=1, progress=False)
    assert list(records.columns) == SIMULATION.names
    assert len(records) == 3 * 2 * 2 * 6
    assert set(records["mode"]) <= {"S1", "S2"}
    pd.testing.assert_frame_equal(records, _records(tmp_path / "a"))
    assert (tmp_path / "a" / "config.toml").read_text().count("layouts = 3") == 1


def test_same_records_with_one_two_workers_and_dask(tmp_path: Path) -> None:
    one = run_simulation(SMALL, tmp_path / "one", workers=1, progress=False)
    two = run_simulation(SMALL, tmp_path / "two", workers=2, progress=False)
    pd.testing.assert_frame_equal(one, two)
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        dask = run_simulation(SMALL, tmp_path / "dask", dask_scheduler=cluster.scheduler_address,
                              progress=False)
    pd.testing.assert_frame_equal(one, dask)


def test_rerun_skips_finished_tasks(tmp_path: Path) -> None:
    out = tmp_path / "r"
    first = run_simulation(SMALL, out, workers=1, progress=False)
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}
    again = run_simulation(SMALL, out, workers=1, progress=False)
    pd.testing.assert_frame_equal(first, again)
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}


def test_killed_sweep_resumes_to_the_same_records(tmp_path: Path) -> None:
    args = ["--aps", "5", "--cells", "10", "--coverage", "0.5,1.0", "--policies", "greedy",
            "--layouts", "12", "--plays", "8", "--steps", "20", "--seed", "5", "--workers", "1",
            "--no-progress"]
    reference = tmp_path / "reference"
    assert CliRunner().invoke(main, ["simulate", "--out", str(reference), *args]).exit_code == 0

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "greenloc", "simulate", "--out", str(out), *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    parts = out / "parts"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        done = list(parts.glob("*.parquet")) if parts.exists() else []
        if len(done) >= 3 or proc.poll() is not None:
            break
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = len(list(parts.glob("*.parquet")))
    assert finished < 12, "the sweep finished before it could be killed; make it longer"
    assert not (out / "records.parquet").exists()

    result = CliRunner().invoke(main, ["simulate", "--out", str(out), *args])
    assert result.exit_code == 0, result.output
    pd.testing.assert_frame_equal(_records(reference), _records(out))
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_task_keys_and_seeds_are_unique() -> None:
    tasks = simulation_tasks(SimulationConfig(layouts=4))
    assert len(tasks) == 4 * 3 * 4
    assert len({t.key for t in tasks}) == len(tasks)
    assert len({t.seed for t in tasks}) == len(tasks)


@pytest.mark.parametrize(("args", "message"), [
    (["--coverage", "0.5,1.5"], "coverage values must be in (0, 1]"),
    (["--coverage", "0"], "coverage values must be in (0, 1]"),
    (["--plays", "0"], "plays must be >= 1"),
    (["--policies", "greedy,lazy"], "unknown policies"),
    (["--aps", "five"], "bad value for 'aps'"),
    (["--dask-scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
])
def test_bad_options_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    result = CliRunner().invoke(main, ["simulate", "--out", str(tmp_path / "x"), "--layouts",
                                       "1", "--plays", "1", "--aps", "5", "--cells", "10",
                                       *args])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.output


def test_bad_config_files(tmp_path: Path) -> None:
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("layouts = 2\nwidgets = 3\n")
    result = CliRunner().invoke(main, ["simulate", "--out", str(tmp_path / "o"),
                                       "--config", str(unknown)])
    assert result.exit_code == 2 and "unknown key(s) widgets" in result.output
    broken = tmp_path / "broken.toml"
    broken.write_text("layouts = [\n")
    result = CliRunner().invoke(main, ["simulate", "--out", str(tmp_path / "o"),
                                       "--config", str(broken)])
    assert result.exit_code == 2 and "not valid TOML" in result.output
    missing = CliRunner().invoke(main, ["simulate", "--out", str(tmp_path / "o"),
                                        "--config", str(tmp_path / "nope.toml")])
    assert missing.exit_code == 2 and "config file not found" in missing.output


def test_config_file_and_options_combine(tmp_path: Path) -> None:
    config = tmp_path / "study.toml"
    config.write_text('[simulation]\naps = [5]\ncells = [10]\ncoverage = [1.0]\n'
                      'policies = ["greedy"]\nlayouts = 1\nplays = 3\nsteps = 10\n')
    out = tmp_path / "o"
    result = CliRunner().invoke(main, ["simulate", "--out", str(out), "--config", str(config),
                                       "--plays", "4", "--workers", "1", "--no-progress"])
    assert result.exit_code == 0, result.output
    records = _records(out)
    assert len(records) == 4 and set(records["policy"]) == {"greedy"}
    assert "plays = 4" in (out / "config.toml").read_text()


def test_other_config_in_same_folder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "o"
    run_simulation(SMALL, out, workers=1, progress=False)
    result = CliRunner().invoke(main, ["simulate", "--out", str(out), "--aps", "5", "--cells",
                                       "10", "--layouts", "1", "--plays", "1"])
    assert result.exit_code == 2
    assert "holds results of another configuration" in result.output
