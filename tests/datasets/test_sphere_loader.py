"""The SPHERE loader on tiny synthetic files written into tmp_path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from greenloc.datasets import (
    ENV_VAR,
    list_sequences,
    load_house,
    load_sphere,
    load_sphere_sequence,
    sphere_root,
)
from greenloc.errors import GreenlocError
from greenloc.home.recording import Recording

from .conftest import APS, SequenceMaker, write_sphere

HOUSE = load_house()
K, L, U, S = range(4)  # AP columns


def idx(name: str) -> int:
    return HOUSE.index(name)


@pytest.fixture
def rec(make_sequence: SequenceMaker) -> Recording:
    return load_sphere_sequence(make_sequence())


def test_windows_cover_the_meta_span(rec: Recording) -> None:
    assert rec.name == "00001"
    assert rec.n_windows == 10
    assert rec.window_s == 1.0
    np.testing.assert_allclose(rec.window_start_s, np.arange(10.0))
    assert rec.ap_names == tuple(APS)


def test_rss_is_the_window_mean_nan_when_missing(rec: Recording) -> None:
    rss = rec.rss_dbm
    assert rss.shape == (10, 4)
    np.testing.assert_allclose(rss[0, [K, L]], [-61.0, -80.0])
    assert np.isnan(rss[0, U])
    assert np.isnan(rss[1, K]) and rss[1, L] == -70.0
    assert np.isnan(rss[2]).all()  # no packet at all in window 2
    np.testing.assert_allclose(rss[3, :3], [-51.0, -90.0, -86.0])
    assert rss[9, K] == -40.0
    assert np.isnan(rss[:, S]).all()  # the AP never heard: an all-NaN column
    np.testing.assert_allclose(np.isfinite(rec.rss_dbm).mean(axis=0), [0.3, 0.3, 0.1, 0.0])


def test_labels_by_window_centre(rec: Recording) -> None:
    expected = [idx("kitchen")] * 2 + [idx("hall")] * 4 + [-1] + [idx("living")] * 2 + [-1]
    np.testing.assert_array_equal(rec.labels, expected)
    assert rec.is_labelled


def test_camera_windows(rec: Recording) -> None:
    kit, hall, liv = (rec.oracle_labels[f"camera:{c}"] for c in ("kitchen", "hallway",
                                                                  "living_room"))
    np.testing.assert_array_equal(np.flatnonzero(kit != -1), [0, 1])
    assert set(kit[kit != -1]) == {idx("kitchen")}
    np.testing.assert_array_equal(np.flatnonzero(hall != -1), [0, 2, 5])
    np.testing.assert_array_equal(np.flatnonzero(liv != -1), [7, 8])  # 12.0 s is outside
    np.testing.assert_array_equal(rec.oracle_frames["camera:kitchen"][:3], [2, 1, 0])
    # window 0: kitchen (2 frames) beats hallway (1 frame)
    expected = np.full(10, -1)
    expected[[0, 1]] = idx("kitchen")
    expected[[2, 5]] = idx("hall")
    expected[[7, 8]] = idx("living")
    np.testing.assert_array_equal(rec.oracle_states(), expected)
    assert rec.camera_remap == {}


def test_pir_windows(rec: Recording) -> None:
    assert set(rec.weak_labels) == {f"pir:{r}" for r in HOUSE.locations}
    kit = rec.weak_labels["pir:kitchen"]
    np.testing.assert_array_equal(np.flatnonzero(kit != -1), [0, 1])
    np.testing.assert_allclose(rec.weak_active_s["pir:kitchen"][:3], [0.5, 0.5, 0.0])
    np.testing.assert_array_equal(np.flatnonzero(rec.weak_labels["pir:hall"] != -1), [3, 4, 5])
    np.testing.assert_array_equal(np.flatnonzero(rec.weak_labels["pir:study"] != -1), [1])
    assert (rec.weak_labels["pir:bath"] == -1).all()
    expected = np.full(10, -1)
    expected[[0, 1]] = idx("kitchen")
    expected[[3, 4, 5]] = idx("hall")
    np.testing.assert_array_equal(rec.weak_states(), expected)


def test_two_second_windows(make_sequence: SequenceMaker) -> None:
    rec = load_sphere_sequence(make_sequence(), window_s=2.0)
    assert rec.n_windows == 5
    np.testing.assert_allclose(rec.rss_dbm[0, :2], [-61.0, -75.0])
    # centres 1, 3, 5, 7, 9 (9 < 9.2: living)
    np.testing.assert_array_equal(
        rec.labels, [idx("kitchen"), idx("hall"), idx("hall"), idx("living"), idx("living")])


def test_start_offset_and_partial_last_window(make_sequence: SequenceMaker) -> None:
    seq = make_sequence(files={"meta.json": json.dumps({"start": 0.5, "end": 9.6})})
    rec = load_sphere_sequence(seq)
    assert rec.n_windows == 10  # [0.5, 1.5) ... [9.5, 10.5) covers 9.6
    np.testing.assert_allclose(rec.window_start_s[:2], [0.5, 1.5])
    np.testing.assert_allclose(rec.rss_dbm[0, [K, L]], [-62.0, -70.0])  # 0.6 and 1.2 s


def test_unlabelled_sequence(make_sequence: SequenceMaker) -> None:
    rec = load_sphere_sequence(make_sequence(files={"location_0.csv": None}))
    assert (rec.labels == -1).all()
    assert not rec.is_labelled
    with pytest.raises(GreenlocError, match=r"location_0\.csv: file not found"):
        load_sphere_sequence(make_sequence(files={"location_0.csv": None}),
                             require_labels=True)


def test_second_annotator(make_sequence: SequenceMaker) -> None:
    seq = make_sequence(files={"location_1.csv": "start,end,name,index\n0,10,bath,0\n"})
    rec = load_sphere_sequence(seq, annotator=1)
    assert (rec.labels == idx("bath")).all()


def test_crlf_blank_lines_and_header_spaces(make_sequence: SequenceMaker) -> None:
    text = "t, x ,y,z,Kitchen_AP,Lounge_AP,Upstairs_AP,Study_AP\r\n" \
           "0.1,0,0,0,-60,,,\r\n\r\n0.4,0,0,0,-70,,,\r\n"
    rec = load_sphere_sequence(make_sequence(files={"acceleration.csv": text}))
    assert rec.rss_dbm[0, K] == -65.0


def test_load_sphere_nested_and_selected(tmp_path: Path) -> None:
    root = tmp_path / "data"
    write_sphere(root, "00001")
    write_sphere(root, "00002", files={"location_0.csv": None})
    assert [p.name for p in list_sequences(root)] == ["00001", "00002"]
    recs = load_sphere(root)
    assert [r.name for r in recs] == ["00001", "00002"]
    assert [r.is_labelled for r in recs] == [True, False]
    assert [r.name for r in load_sphere(root, sequences=["00002"])] == ["00002"]
    with pytest.raises(GreenlocError, match=r"no sequence '00009'.*00001, 00002"):
        load_sphere(root, sequences=["00009"])
    assert list_sequences(root / "train" / "00001") == [root / "train" / "00001"]
    with pytest.raises(GreenlocError, match="no SPHERE sequence found"):
        list_sequences(tmp_path / "data" / "metadata")


def test_explicit_metadata_dir(tmp_path: Path) -> None:
    seq = write_sphere(tmp_path / "a")
    moved = tmp_path / "elsewhere"
    (tmp_path / "a" / "metadata").rename(moved)
    with pytest.raises(GreenlocError, match="metadata folder not found"):
        load_sphere_sequence(seq)
    assert load_sphere_sequence(seq, metadata_dir=moved).n_windows == 10


def test_sphere_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(GreenlocError, match=f"--sphere PATH or set {ENV_VAR}"):
        sphere_root()
    assert sphere_root(tmp_path) == tmp_path
    with pytest.raises(GreenlocError, match="not found"):
        sphere_root(tmp_path / "missing")
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    assert sphere_root() == tmp_path
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "nope"))
    with pytest.raises(GreenlocError, match=ENV_VAR):
        sphere_root()


def test_bad_parameters(make_sequence: SequenceMaker) -> None:
    seq = make_sequence()
    with pytest.raises(GreenlocError, match="window_s"):
        load_sphere_sequence(seq, window_s=0)
    with pytest.raises(GreenlocError, match="annotator"):
        load_sphere_sequence(seq, annotator=-1)
    with pytest.raises(GreenlocError, match="sequence folder not found"):
        load_sphere_sequence(seq.parent / "nope")
