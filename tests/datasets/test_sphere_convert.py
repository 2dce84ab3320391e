"""The SPHERE converter: SPHERE folders -> deployment.toml + recording folders, read back
into exactly the arrays the SPHERE loader gives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from greenloc.datasets import convert_sphere, load_house, load_sphere, load_sphere_sequence
from greenloc.errors import GreenlocError
from greenloc.home.deployment import read_deployment
from greenloc.home.folder import read_recording
from greenloc.home.recording import Recording

from .conftest import ROOMS, SequenceMaker, write_sphere
from .test_audit import swapped_files

SWAP = {"camera:kitchen": "living", "camera:living_room": "kitchen"}


def assert_same_windows(a: Recording, b: Recording) -> None:
    assert a.name == b.name and a.ap_names == b.ap_names and a.window_s == b.window_s
    np.testing.assert_array_equal(a.window_start_s, b.window_start_s)
    np.testing.assert_array_equal(a.rss_dbm, b.rss_dbm)  # NaN where NaN
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.oracle_states(), b.oracle_states())
    np.testing.assert_array_equal(a.weak_states(), b.weak_states())


def test_the_sphere_deployment(tmp_path: Path) -> None:
    write_sphere(tmp_path / "sphere")
    convert_sphere(tmp_path / "sphere", tmp_path / "out")
    d = read_deployment(tmp_path / "out" / "deployment.toml")
    house = load_house()
    assert d.name == "sphere"
    assert d.locations == house.locations == tuple(ROOMS)
    np.testing.assert_array_equal(d.coords_m, house.centroids_m)
    assert d.floors == house.floors
    assert d.ap_names == ("Kitchen_AP", "Lounge_AP", "Upstairs_AP", "Study_AP")
    assert [(o.name, o.covers) for o in d.hard_oracles] == [
        ("camera:hallway", ("hall",)), ("camera:kitchen", ("kitchen",)),
        ("camera:living_room", ("living",))]
    assert [(o.name, o.covers) for o in d.weak_oracles] == [(f"pir:{r}", (r,)) for r in ROOMS]
    assert d.house.oracle_locations == house.oracle_locations


@pytest.mark.parametrize("window_s", [1.0, 0.5, 0.7, 2.0])
def test_converted_folder_reads_as_the_loader_loads(make_sequence: SequenceMaker,
                                                   tmp_path: Path, window_s: float) -> None:
    seq = make_sequence()
    (out,) = convert_sphere(seq.parent.parent, tmp_path / "out")
    assert out.name == "00001" and out.folder == tmp_path / "out" / "00001"
    assert sorted(p.name for p in out.folder.iterdir()) == [
        "conversion.json", "labels.csv", "oracles.csv", "recording.toml", "rss.csv"]
    dep = read_deployment(tmp_path / "out")
    assert_same_windows(read_recording(out.folder, dep, window_s=window_s),
                        load_sphere_sequence(seq, window_s=window_s))


def test_camera_frames_become_zero_length_detections(make_sequence: SequenceMaker,
                                                     tmp_path: Path) -> None:
    seq = make_sequence()
    (out,) = convert_sphere(seq.parent.parent, tmp_path / "out")
    lines = (out.folder / "oracles.csv").read_text().splitlines()
    assert lines[0] == "sensor,start,end,location"
    assert "camera:hallway,0.25,0.25," in lines  # video_hallway.csv, t = 0.25
    assert "pir:study,1.2,1.4," in lines
    rss = (out.folder / "rss.csv").read_text().splitlines()
    assert rss[:3] == ["t,Kitchen_AP,Lounge_AP,Upstairs_AP,Study_AP", "0.1,-60,-80,,", "0.6,-62,,,"]
    assert (out.folder / "recording.toml").read_text().splitlines()[1:] == ["start = 0.0",
                                                                             "end = 10.0"]


def test_audit_remap_is_written_into_the_oracle_rows(make_sequence: SequenceMaker,
                                                     tmp_path: Path) -> None:
    seq = make_sequence(files=swapped_files(), name="00042")
    (out,) = convert_sphere(seq.parent.parent, tmp_path / "out")
    assert out.camera_audit is not None and out.camera_audit.status == "remap"
    assert out.camera_audit.remap == SWAP
    assert out.sensor_renames == {"camera:kitchen": "camera:living_room",
                                  "camera:living_room": "camera:kitchen"}
    record = json.loads((out.folder / "conversion.json").read_text())
    assert record["camera_audit"]["status"] == "remap"
    assert record["camera_audit"]["remap"] == SWAP
    assert record["sensor_renames"] == out.sensor_renames
    assert record["labels"] == "location_0.csv" and record["span_s"] == [0.0, 100.0]
    # video_kitchen.csv saw the living room (50-100 s): its frames are written as that camera
    rows = [r.split(",") for r in (out.folder / "oracles.csv").read_text().splitlines()[1:]]
    living = [float(r[1]) for r in rows if r[0] == "camera:living_room"]
    assert living and min(living) > 50
    rec = read_recording(out.folder, read_deployment(tmp_path / "out"))
    assert rec.camera_remap == {}  # the written data need no remap
    seen = rec.oracle_states() != -1
    assert (rec.oracle_states()[seen] == rec.labels[seen]).all()
    assert_same_windows(rec, load_sphere_sequence(seq))


def test_without_audit_the_files_are_kept(make_sequence: SequenceMaker, tmp_path: Path) -> None:
    seq = make_sequence(files=swapped_files(), name="00042")
    (out,) = convert_sphere(seq.parent.parent, tmp_path / "out", audit=False)
    assert out.camera_audit is None and out.sensor_renames == {}
    record = json.loads((out.folder / "conversion.json").read_text())
    assert record["camera_audit"] is None and record["sensor_renames"] == {}
    rec = read_recording(out.folder, read_deployment(tmp_path / "out"))
    assert_same_windows(rec, load_sphere_sequence(seq, audit_cameras=False))


def test_unlabelled_sequence(make_sequence: SequenceMaker, tmp_path: Path) -> None:
    seq = make_sequence(files={"location_0.csv": None})
    (out,) = convert_sphere(seq.parent.parent, tmp_path / "out")
    assert not (out.folder / "labels.csv").exists()
    assert out.camera_audit is not None and out.camera_audit.status == "unlabelled"
    rec = read_recording(out.folder, read_deployment(tmp_path / "out"))
    assert not rec.is_labelled
    with pytest.raises(GreenlocError, match=r"labels\.csv: file not found"):
        read_recording(out.folder, read_deployment(tmp_path / "out"), require_labels=True)


def test_selected_sequences_and_second_annotator(tmp_path: Path) -> None:
    root = tmp_path / "sphere"
    write_sphere(root, "00001")
    write_sphere(root, "00002", files={"location_1.csv": "start,end,name\n0,10,bath\n"})
    out = convert_sphere(root, tmp_path / "out", sequences=["00002"], annotator=1)
    assert [c.name for c in out] == ["00002"]
    assert not (tmp_path / "out" / "00001").exists()
    rec = read_recording(tmp_path / "out" / "00002", read_deployment(tmp_path / "out"))
    assert (rec.labels == load_house().index("bath")).all()
    with pytest.raises(GreenlocError, match=r"no sequence '00009'"):
        convert_sphere(root, tmp_path / "out", sequences=["00009"])


def test_bad_sphere_input_names_the_sphere_file(make_sequence: SequenceMaker,
                                                tmp_path: Path) -> None:
    seq = make_sequence(files={"pir.csv": "start,end,name\n0.5,1.5,hall\n2,1,hall\n"})
    with pytest.raises(GreenlocError, match=r"pir\.csv: line 3: timestamps go backwards"):
        convert_sphere(seq.parent.parent, tmp_path / "out")
    assert not (tmp_path / "out" / "00001").exists()  # checked before anything is written


# ----------------------------------------------------------------------- the real data


@pytest.fixture(scope="module")
def converted(sphere_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sphere-format")
    convert_sphere(sphere_dir, out)
    return out


@pytest.mark.parametrize("window_s", [1.0, 0.7])
def test_real_data_convert_then_read_equals_the_loader(sphere_dir: Path, converted: Path,
                                                       window_s: float) -> None:
    dep = read_deployment(converted)
    loaded = load_sphere(sphere_dir, window_s=window_s)
    assert [r.name for r in loaded] == [f"{i:05d}" for i in range(1, 9)]
    for rec in loaded:
        assert_same_windows(read_recording(converted / rec.name, dep, window_s=window_s), rec)


def test_real_data_conversion_record(converted: Path) -> None:
    for name in ("00001", "00007"):
        record = json.loads((converted / name / "conversion.json").read_text())
        if name == "00007":
            assert record["camera_audit"]["remap"] == SWAP
            assert record["sensor_renames"] == {"camera:kitchen": "camera:living_room",
                                                "camera:living_room": "camera:kitchen"}
        else:
            assert record["camera_audit"]["status"] == "ok"
            assert record["sensor_renames"] == {}


def test_real_data_without_audit_equals_trusting_the_cameras(
        sphere_dir: Path, tmp_path: Path) -> None:
    (out,) = convert_sphere(sphere_dir, tmp_path, sequences=["00008"], audit=False)
    rec = read_recording(out.folder, read_deployment(tmp_path))
    (raw,) = load_sphere(sphere_dir, sequences=["00008"], audit_cameras=False)
    assert_same_windows(rec, raw)
