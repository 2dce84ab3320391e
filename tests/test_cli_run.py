"""`greenloc fit` and `greenloc run` end to end on the example deployment shipped with
greenloc: the outputs, and the energy totals against a hand computation."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from greenloc.cli import main
from greenloc.energy.defaults import AP_W, WEARABLE_W
from greenloc.home.example import example_path

EXAMPLE = example_path()
DEPLOYMENT = str(EXAMPLE / "deployment.toml")


def _run(out: Path, *extra: str) -> pd.DataFrame:
    result = CliRunner().invoke(main, ["run", "--deployment", DEPLOYMENT,
                                       "--train", str(EXAMPLE / "train-1"),
                                       "--train", str(EXAMPLE / "train-2"),
                                       "--stream", str(EXAMPLE / "stream"), "--out", str(out),
                                       "--no-progress", *extra])
    assert result.exit_code == 0, result.output
    assert "% saved" in result.output
    return pd.read_csv(out / "plays.csv")


def test_example_runs_from_a_fresh_install(tmp_path: Path) -> None:
    plays = _run(tmp_path / "run", "--seed", "1")
    windows = pd.read_csv(tmp_path / "run" / "windows.csv", keep_default_na=False)
    assert len(plays) == 5 and len(windows) == 300  # 5 minutes, plays of 60 s
    assert set(windows["location"]) <= {f"cell{i}" for i in range(6)}
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["accuracy"] > 0.8
    assert summary["plays"] == 5 and summary["oracle_seconds"] == plays["oracle_seconds"].sum()
    assert "[run]" in (tmp_path / "run" / "config.toml").read_text()


def test_energy_totals_by_hand(tmp_path: Path) -> None:
    """Oracles always on: 5 plays of 60 s, one switch-on; always off: in S1 for the
    first play only (every run starts there), then standby."""
    always_on_w = WEARABLE_W + 4 * AP_W          # wearable and 4 APs
    camera = (3.5, 0.3, 5.0)                     # active W, standby W, switch-on J
    pir = (0.05, 0.05)                           # the example's two PIRs
    pir_switch_on_j = 0.0                        # never switched (their default actuator)
    active_w = camera[0] + 2 * pir[0]
    standby_w = camera[1] + 2 * pir[1]
    switch_on_j = camera[2] + 2 * pir_switch_on_j
    on = _run(tmp_path / "on", "--policy", "always-on")
    expected_on = 300 * (always_on_w + active_w) + switch_on_j
    assert on["energy_j"].sum() == pytest.approx(expected_on, rel=1e-12)
    assert on["energy_j"].sum() == pytest.approx(on["energy_always_on_j"].sum(), rel=1e-12)
    off = _run(tmp_path / "off", "--policy", "always-off")
    expected_off = (60 * (always_on_w + active_w) + switch_on_j
                    + 240 * (always_on_w + standby_w))
    assert off["energy_j"].sum() == pytest.approx(expected_off, rel=1e-12)
    assert off["energy_rss_only_j"].sum() == pytest.approx(300 * (always_on_w + standby_w),
                                                           rel=1e-12)
    summary = json.loads((tmp_path / "off" / "summary.json").read_text())
    assert summary["saved_vs_always_on_pct"] == pytest.approx(
        100 * (1 - expected_off / expected_on), rel=1e-9)


def test_fit_then_run_from_the_model_folder(tmp_path: Path) -> None:
    fitted = CliRunner().invoke(main, ["fit", "--deployment", DEPLOYMENT,
                                       "--train", str(EXAMPLE / "train-1"),
                                       "--train", str(EXAMPLE / "train-2"),
                                       "--out", str(tmp_path / "model")])
    assert fitted.exit_code == 0, fitted.output
    assert {p.name for p in (tmp_path / "model").iterdir()} == {
        "localiser.npz", "weak_table.npy", "model.toml"}
    direct = _run(tmp_path / "direct", "--seed", "4")
    result = CliRunner().invoke(main, ["run", "--deployment", DEPLOYMENT, "--model",
                                       str(tmp_path / "model"), "--stream",
                                       str(EXAMPLE / "stream"), "--out", str(tmp_path / "m"),
                                       "--seed", "4", "--no-progress"])
    assert result.exit_code == 0, result.output
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "m" / "plays.csv"), direct)


@pytest.mark.parametrize(("args", "message"), [
    (["--train", "nope"], "nope"),
    (["--train", str(EXAMPLE / "stream"), "--model", "m"], "not both"),
    (["--model", "no-model-here"], "greenloc fit"),
    (["--train", str(EXAMPLE / "train-1"), "--policy", "lazy"], "unknown policy"),
    (["--train", str(EXAMPLE / "train-1"), "--label-mode", "psychic"], "label_mode"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: list[str], message: str) -> None:
    result = CliRunner().invoke(main, ["run", "--deployment", DEPLOYMENT, *args, "--stream",
                                       str(EXAMPLE / "stream"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert message in result.output and len(result.output.strip().splitlines()) == 1


def test_example_command_copies_the_shipped_deployment(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["example", str(tmp_path / "house")])
    assert result.exit_code == 0, result.output
    for name in ("deployment.toml", "train-1/rss.csv", "stream/labels.csv"):
        assert (tmp_path / "house" / name).read_bytes() == (EXAMPLE / name).read_bytes()
    again = CliRunner().invoke(main, ["example", str(tmp_path / "house")])
    assert again.exit_code == 2 and "not an empty folder" in again.output


def _example_without_labels(dst: Path, corrections_of: str | None = None) -> Path:
    """The example with its training recordings' labels.csv removed; with
    ``corrections_of``, train-1's labels of that location become its corrections.csv."""
    assert CliRunner().invoke(main, ["example", str(dst)]).exit_code == 0
    for name in ("train-1", "train-2"):
        labels = dst / name / "labels.csv"
        rows = labels.read_text().splitlines()
        if corrections_of is not None and name == "train-1":
            kept = [r for r in rows[1:] if r.endswith(f",{corrections_of}")]
            (dst / name / "corrections.csv").write_text("\n".join([rows[0], *kept]) + "\n")
        labels.unlink()
    return dst


def _fit(home: Path, out: Path) -> tuple[str, str]:
    result = CliRunner().invoke(main, ["fit", "--deployment", str(home / "deployment.toml"),
                                       "--train", str(home / "train-1"),
                                       "--train", str(home / "train-2"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return result.stdout, result.stderr


def test_fit_without_labels_from_the_oracles(tmp_path: Path) -> None:
    """The example's camera covers cell5, its PIRs cell0 and cell3: those are fitted
    from the oracles, the other three locations keep the house-wide prior, and fit
    and model.toml say so."""
    home = _example_without_labels(tmp_path / "home")
    stdout, stderr = _fit(home, tmp_path / "model")
    assert "no evidence: cell1, cell2, cell4" in stdout
    assert re.search(r"cell0 \d+ \(oracles\), cell1 0 \(prior\)", stdout), stdout
    assert "no labelled or oracle window with RSS for location(s) cell1, cell2, cell4" in stderr
    info = tomllib.loads((tmp_path / "model" / "model.toml").read_text())
    sources = {e["location"]: e["source"] for e in info["model"]["evidence"]}
    assert sources == {"cell0": "oracles", "cell1": "prior", "cell2": "prior",
                       "cell3": "oracles", "cell4": "prior", "cell5": "oracles"}
    assert all(e["label_windows"] == 0 for e in info["model"]["evidence"])
    # the fit from the oracles has its own smoothing, the settings' priors
    assert info["model"]["fit"] == {"smoothing": 1.0, "hear_prior": 10.0, "std_prior": 1000.0}
    _fit(EXAMPLE, tmp_path / "labelled")
    labelled = tomllib.loads((tmp_path / "labelled" / "model.toml").read_text())
    assert labelled["model"]["fit"] == {"smoothing": 0.1, "hear_prior": 10.0,
                                        "std_prior": 1000.0}
    # run --train takes the same recordings, and run --model the folder
    for how in (["--train", str(home / "train-1"), "--train", str(home / "train-2")],
                ["--model", str(tmp_path / "model")]):
        out = tmp_path / f"run{len(how)}"
        result = CliRunner().invoke(main, ["run", "--deployment", str(home / "deployment.toml"),
                                           *how, "--stream", str(EXAMPLE / "stream"),
                                           "--out", str(out), "--no-progress", "--seed", "2"])
        assert result.exit_code == 0, result.output
    assert (pd.read_csv(tmp_path / "run4" / "windows.csv")["location"]
            == pd.read_csv(tmp_path / "run2" / "windows.csv")["location"]).all()


def test_fit_takes_corrections_as_labels_where_there_are_none(tmp_path: Path) -> None:
    home = _example_without_labels(tmp_path / "home", corrections_of="cell1")
    stdout, _ = _fit(home, tmp_path / "model")
    info = tomllib.loads((tmp_path / "model" / "model.toml").read_text())
    cell1 = next(e for e in info["model"]["evidence"] if e["location"] == "cell1")
    corrected = sum(1 for r in (home / "train-1" / "corrections.csv").read_text().splitlines()[1:])
    assert cell1["source"] == "oracles" and cell1["oracle_windows"] >= corrected
    assert "no evidence: cell2, cell4" in stdout


def _run_home(home: Path, out: Path, policy: str) -> tuple[pd.DataFrame, pd.DataFrame,
                                                             dict[str, object]]:
    """``greenloc run`` of the home's stream from its training recordings: the windows,
    the plays and the summary."""
    result = CliRunner().invoke(main, [
        "run", "--deployment", str(home / "deployment.toml"), "--train",
        str(home / "train-1"), "--train", str(home / "train-2"), "--stream",
        str(home / "stream"), "--out", str(out), "--no-progress", "--policy", policy])
    assert result.exit_code == 0, result.output
    return (pd.read_csv(out / "windows.csv", keep_default_na=False),
            pd.read_csv(out / "plays.csv"), json.loads((out / "summary.json").read_text()))


def test_run_learns_corrections_like_a_camera_and_counts_them(tmp_path: Path) -> None:
    """A correction pins its windows in the plays with the oracles on (the fused
    estimate is the corrected location); it is learned and counted in every play, with
    the oracles on or off."""
    home = tmp_path / "home"
    assert CliRunner().invoke(main, ["example", str(home)]).exit_code == 0
    # windows 10-19 of the first play and 130-139 of the third, corrected to cell2
    (home / "stream" / "corrections.csv").write_text(
        "start,end,location\n10,20,cell2\n130,140,cell2\n")
    summaries = {}
    for policy in ("always-on", "always-off"):
        windows, _, summaries[policy] = _run_home(home, tmp_path / policy, policy)
        corrected = windows["time_s"].between(10, 19) | windows["time_s"].between(130, 139)
        assert summaries[policy]["corrected_windows"] == 20
        if policy == "always-on":
            assert (windows.loc[corrected, "location"] == "cell2").all()
    # always off: the first play (every run starts in S1) and the third (S2) learn theirs
    assert summaries["always-on"]["corrected_windows_learned"] == 20
    assert summaries["always-off"]["corrected_windows_learned"] == 20
    assert "the user's corrections: 20 windows, 20 learned from" in \
        (tmp_path / "always-on" / "summary.md").read_text()


def test_run_learns_corrections_in_plays_with_the_oracles_off(tmp_path: Path) -> None:
    """A correction of an S2 play: the play stays S2 (RSS-only estimates, no oracle
    time, e(t) = e(t-1)), and the model learns it: the later plays differ from a run
    without corrections.csv, the earlier ones do not."""
    home = tmp_path / "home"
    assert CliRunner().invoke(main, ["example", str(home)]).exit_code == 0
    plain_windows, plain_plays, plain = _run_home(home, tmp_path / "plain", "always-off")
    (home / "stream" / "corrections.csv").write_text("start,end,location\n130,140,cell2\n")
    windows, plays, summary = _run_home(home, tmp_path / "taught", "always-off")
    assert list(plays["mode"]) == ["S1", "S2", "S2", "S2", "S2"]
    assert summary["corrected_windows"] == summary["corrected_windows_learned"] == 10
    assert plain["corrected_windows"] == plain["corrected_windows_learned"] == 0
    for column in ("error_t", "reward", "oracle_seconds", "n_oracle_labels", "energy_j"):
        pd.testing.assert_series_equal(plays[column], plain_plays[column])
    upto = windows["play"] <= 2  # the corrected play itself is decoded before it learns
    pd.testing.assert_frame_equal(windows[upto], plain_windows[upto])
    later = ~upto
    assert (windows.loc[later, "probability"] - plain_windows.loc[later, "probability"]
            ).abs().max() > 1e-6


def test_a_pool_left_at_once_leaves_no_python_warnings_after_greenlocs_line() -> None:
    """A second Ctrl-C exits at once and leaves the pool's semaphores to multiprocessing's
    resource tracker: under the command line it removes them without warning about each
    (the flake of a CI run: four such warnings after greenloc's one line)."""
    script = ("import os, multiprocessing as mp\n"
              "from greenloc.cli import _quiet_resource_tracker\n"
              "_quiet_resource_tracker()\n"
              "lock = mp.get_context('spawn').Lock()\n"
              "os._exit(0)\n")
    import subprocess
    import sys

    # the tracker holds the pipe too: run() returns once it has exited (without the
    # quieting its stderr holds "There appear to be 1 leaked semaphore objects")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert done.returncode == 0 and done.stderr == b""
