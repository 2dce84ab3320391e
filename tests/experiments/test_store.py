"""The result store: a run's identity, checked part files, per-writer temporary files."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from greenloc.atomic import TEMP_SUFFIX, atomic_open, create_text, temp_writer
from greenloc.cli import main
from greenloc.errors import GreenlocError
from greenloc.experiments.config import SimulationConfig, ValidationConfig, build_config
from greenloc.experiments.simulation import run_simulation
from greenloc.experiments.store import (
    IDENTITY_NAME,
    DamagedPartWarning,
    ResultStore,
    input_fingerprint,
    run_identity,
)

TINY = SimulationConfig(aps=(5,), cells=(10,), coverage=(0.5,), layouts=2, plays=3, steps=10,
                        policies=("greedy",))
FRAME = pd.DataFrame({"play": [0, 1, 2], "error_m": [0.5, 1.5, float("nan")]})


def _config(seed: int = 0) -> dict[str, object]:
    return {"simulation": {"seed": seed, "aps": [5], "policies": ["greedy"]}}


def _dead_pid() -> int:
    """The id of a process that has ended."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# ----------------------------------------------------------------------- identity


def test_identity_is_saved_with_what_went_into_it(tmp_path: Path) -> None:
    inputs = {"a.csv": "0" * 64}
    store = ResultStore(tmp_path / "o", _config(), inputs=inputs)
    saved = json.loads((tmp_path / "o" / IDENTITY_NAME).read_text())
    assert saved == {"identity": store.identity, "config": _config(), "inputs": inputs}
    assert store.identity == run_identity(_config(), inputs)
    assert store.identity != run_identity(_config(1), inputs)
    assert store.identity != run_identity(_config(), {"a.csv": "1" * 64})
    assert (tmp_path / "o" / "config.toml").read_text().count("seed = 0") == 1
    # the same run resumes
    assert ResultStore(tmp_path / "o", _config(), inputs=inputs).identity == store.identity


OLD_VALIDATION = Path(__file__).parent / "data" / "validation_identity_135d360.json"
"""identity.json of a one-run validation written at commit 135d360, whose config listed
the fit's keys as its own fields (its config.toml had trust_cameras and annotator
between weak_hit_prob and min_std_db), from this config file's [validation] table:"""
OLD_VALIDATION_TABLE = {"runs": 1, "policies": ["greedy"], "duty_cycles": False,
                        "weak_model": "symmetric", "weak_hit_prob": 0.7, "min_std_db": 2.0,
                        "smoothing": 0.2, "std_prior": 500.0, "trust_cameras": True}


def test_validation_folder_written_before_the_fit_was_composed_resumes(
        tmp_path: Path) -> None:
    old = json.loads(OLD_VALIDATION.read_text())
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / IDENTITY_NAME).write_text(OLD_VALIDATION.read_text())
    config = build_config(ValidationConfig, OLD_VALIDATION_TABLE, {}, "config.toml")
    saved = {"validation": config.to_dict(), "camera_remaps": {}}
    assert saved == old["config"]
    store = ResultStore(tmp_path / "o", saved, inputs=old["inputs"])
    assert store.identity == old["identity"]
    with pytest.raises(GreenlocError, match=r"differs in: validation\.smoothing\)"):
        ResultStore(tmp_path / "o", {**saved, "validation": {**saved["validation"],
                                                             "smoothing": 0.3}},
                    inputs=old["inputs"])


def test_other_seed_is_refused_even_without_config_toml(tmp_path: Path) -> None:
    out = tmp_path / "o"
    ResultStore(out, _config(0)).save_part("t0", FRAME)
    (out / "config.toml").unlink()
    with pytest.raises(GreenlocError) as info:
        ResultStore(out, _config(7))
    message = str(info.value)
    assert "another configuration (differs in: simulation.seed)" in message
    assert "another --out folder or delete" in message and "\n" not in message
    # the refused run changed nothing: the original run still resumes
    assert ResultStore(out, _config(0)).is_done("t0")


def test_parts_without_identity_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "o"
    ResultStore(out, _config()).save_part("t0", FRAME)
    (out / IDENTITY_NAME).unlink()
    with pytest.raises(GreenlocError, match=f"{IDENTITY_NAME} is missing.*delete that one"):
        ResultStore(out, _config())
    assert not (out / IDENTITY_NAME).exists()


def test_changed_input_file_is_refused_and_named(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (data / "seq1").mkdir(parents=True)
    (data / "seq1" / "rss.csv").write_text("t,ap\n0,-70\n")
    (data / "rooms.json").write_text('["kitchen"]')
    out = tmp_path / "o"
    ResultStore(out, _config(), inputs=input_fingerprint([data], root=data)).save_part("t0", FRAME)
    (data / "seq1" / "rss.csv").write_text("t,ap\n0,-71\n")
    (data / "seq2").mkdir()
    (data / "seq2" / "rss.csv").write_text("t,ap\n")
    with pytest.raises(GreenlocError) as info:
        ResultStore(out, _config(), inputs=input_fingerprint([data], root=data))
    message = str(info.value)
    assert "other input data (seq1/rss.csv changed, seq2/rss.csv new)" in message
    assert "configuration" not in message


def test_validate_refuses_to_resume_on_edited_data(sphere_dir: Path, tmp_path: Path) -> None:
    """The command line fingerprints the SPHERE files it reads (not the others)."""
    data = tmp_path / "sphere"
    for file in sphere_dir.rglob("*"):
        if file.is_file() and file.parent.name != "supplementary":
            (data / file.relative_to(sphere_dir)).parent.mkdir(parents=True, exist_ok=True)
            (data / file.relative_to(sphere_dir)).symlink_to(file)
    meta = data / "train" / "00007" / "meta.json"
    meta.unlink()
    meta.write_text((sphere_dir / "train" / "00007" / "meta.json").read_text())
    (data / "notes.txt").write_text("not read by the loader")
    out = tmp_path / "val"
    args = ["validate", "--sphere", str(data), "--out", str(out), "--runs", "1", "--policies",
            "greedy", "--workers", "1", "--no-progress"]
    assert CliRunner().invoke(main, args).exit_code == 0
    saved = json.loads((out / IDENTITY_NAME).read_text())["inputs"]
    assert "train/00007/meta.json" in saved and "metadata/rooms.json" in saved
    assert "notes.txt" not in saved
    (data / "notes.txt").write_text("edited: the run still resumes")
    assert CliRunner().invoke(main, args).exit_code == 0
    meta.write_text(meta.read_text() + "\n")  # the same values, another file
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2
    assert result.output.strip().splitlines()[-1] == (  # after the camera audit's lines
        f"greenloc: error: {out} holds results of other input data (train/00007/meta.json "
        "changed); use another --out folder or delete that one")


def test_input_fingerprint(tmp_path: Path) -> None:
    (tmp_path / "d" / "sub").mkdir(parents=True)
    (tmp_path / "d" / "a.txt").write_bytes(b"abc")
    (tmp_path / "d" / "sub" / "b.txt").write_bytes(b"xyz")
    (tmp_path / "single.txt").write_bytes(b"abc")
    prints = input_fingerprint([tmp_path / "d", tmp_path / "single.txt"])
    assert list(prints) == ["d/a.txt", "d/sub/b.txt", "single.txt"]
    assert prints["d/a.txt"] == prints["single.txt"] != prints["d/sub/b.txt"]
    assert list(input_fingerprint([tmp_path / "d"], root=tmp_path / "d")) == ["a.txt",
                                                                             "sub/b.txt"]
    (tmp_path / "d" / "a.txt").write_bytes(b"abd")  # same size, other content
    assert input_fingerprint([tmp_path / "d"])["d/a.txt"] != prints["d/a.txt"]
    with pytest.raises(GreenlocError, match="not found"):
        input_fingerprint([tmp_path / "nope"])
    with pytest.raises(GreenlocError, match="outside"):
        input_fingerprint([tmp_path / "single.txt"], root=tmp_path / "d")


# ----------------------------------------------------------------------- part files


def test_part_round_trip(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "o", _config())
    assert not store.is_done("t0") and store.load_part("t0") is None
    store.save_part("t0", FRAME)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pd.testing.assert_frame_equal(store.load_part("t0"), FRAME)
        assert store.is_done("t0")
    pd.testing.assert_frame_equal(pd.read_parquet(store.part_path("t0")), FRAME)


@pytest.mark.parametrize("damage", ["cut in half", "flipped byte", "emptied", "other task",
                                    "other run"])
def test_damaged_part_is_removed_with_a_warning(tmp_path: Path, damage: str) -> None:
    store = ResultStore(tmp_path / "o", _config())
    store.save_part("t0", pd.DataFrame({"x": range(1000), "y": [0.25] * 1000}))
    path = store.part_path("t0")
    raw = path.read_bytes()
    if damage == "cut in half":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "flipped byte":
        at = 100  # inside the first data page: its checksum fails
        path.write_bytes(raw[:at] + bytes([raw[at] ^ 0xFF]) + raw[at + 1:])
    elif damage == "emptied":
        path.write_bytes(b"")
    elif damage == "other task":
        store.save_part("t1", FRAME)
        store.part_path("t1").replace(path)
    else:
        ResultStore(tmp_path / "p", _config(9)).save_part("t0", FRAME)
        (tmp_path / "p" / "parts" / "t0.parquet").replace(path)
    with pytest.warns(DamagedPartWarning, match="damaged result file.*runs again"):
        assert not store.is_done("t0")
    assert not path.exists()


def test_cut_part_is_recomputed_on_rerun(tmp_path: Path) -> None:
    out = tmp_path / "o"
    reference = run_simulation(TINY, out, workers=1, progress=False)
    part = out / "parts" / "aps5-cells10-layout0001.parquet"
    part.write_bytes(part.read_bytes()[:100])
    with pytest.warns(DamagedPartWarning, match="layout0001"):
        again = run_simulation(TINY, out, workers=1, progress=False)
    pd.testing.assert_frame_equal(reference, again, check_exact=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # repaired: no warning any more
        pd.testing.assert_frame_equal(reference, run_simulation(TINY, out, workers=1,
                                                                progress=False))


def test_gather_takes_this_runs_frames_as_their_files_read_back(tmp_path: Path) -> None:
    frames = {f"t{i}": pd.DataFrame({
        "policy": pd.Series(["greedy", "softmax", "always-on"][i:] + ["greedy"] * i),
        "play": [2 - i, 1, i], "oracles_on": [True, False, i == 1],
        "error_m": [0.5 + i, float("nan"), -0.0]}) for i in range(3)}
    store = ResultStore(tmp_path / "o", _config(), keep_saved=True)
    for key, frame in frames.items():
        store.save_part(key, frame)
    kept = store.gather(list(frames), ["play", "policy"])  # this run's frames
    read = ResultStore(tmp_path / "o", _config()).gather(list(frames), ["play", "policy"])
    pd.testing.assert_frame_equal(kept, read, check_exact=True)
    assert (pd.util.hash_pandas_object(kept) == pd.util.hash_pandas_object(read)).all()
    # gathered once: a second gather reads the files
    pd.testing.assert_frame_equal(store.gather(list(frames), ["play", "policy"]), read,
                                  check_exact=True)


def test_gather_names_a_missing_part(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "o", _config())
    store.save_part("t0", FRAME)
    with pytest.raises(GreenlocError, match=r"task t1 are missing.*run the same command again"):
        store.gather(["t0", "t1"], ["play"])


# ----------------------------------------------------------------------- temporary files


def test_temp_files_name_their_writer(tmp_path: Path) -> None:
    import os

    with atomic_open(tmp_path / "x.parquet", "wb") as fh:
        (temp,) = list(tmp_path.glob(f".*{TEMP_SUFFIX}"))
        assert temp_writer(temp) == (os.getpid(), True)
        fh.write(b"1")
    assert temp_writer(tmp_path / "x.parquet") is None
    assert temp_writer(tmp_path / ".x.parquet.abc.tmp") is None  # not ours: never touched


def test_store_removes_only_dead_writers_temp_files(tmp_path: Path) -> None:
    import os

    out = tmp_path / "o"
    ResultStore(out, _config())
    parts = out / "parts"
    dead = parts / f".t0.parquet.{_dead_pid()}-{_host(tmp_path)}.k2j4_x{TEMP_SUFFIX}"
    live = parts / f".t1.parquet.{os.getpid()}-{_host(tmp_path)}.a8b9cc{TEMP_SUFFIX}"
    foreign = parts / f".t2.parquet.{_dead_pid()}-00000000.zzzzzz{TEMP_SUFFIX}"
    unnamed = out / f".records.parquet.q1w2e3{TEMP_SUFFIX}"
    for path in (dead, live, foreign, unnamed):
        path.write_bytes(b"partial")
    ResultStore(out, _config())
    assert not dead.exists()
    assert live.exists() and foreign.exists() and unnamed.exists()


def _host(tmp_path: Path) -> str:
    """This host's tag in temporary file names, as atomic_open writes it."""
    with atomic_open(tmp_path / "probe", "w"):
        (temp,) = list(tmp_path.glob(f".probe.*{TEMP_SUFFIX}"))
    return temp.name.split(".")[2].split("-")[1]


def test_create_text_is_exclusive(tmp_path: Path) -> None:
    target = tmp_path / "claim.json"
    assert create_text(target, "first")
    assert not create_text(target, "second")
    assert target.read_text() == "first"
    assert not list(tmp_path.glob(f".*{TEMP_SUFFIX}"))
