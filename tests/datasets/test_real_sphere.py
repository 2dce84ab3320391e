"""The loader and the camera audit on the real SPHERE data (skipped if absent)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from greenloc.datasets import audit_cameras, format_audit
from greenloc.home.recording import Recording

SEQUENCES = [f"{i:05d}" for i in range(1, 9)]
PRESENT = {
    **{s: {"Kitchen_AP", "Lounge_AP", "Upstairs_AP"} for s in SEQUENCES[:5]},
    "00006": {"Kitchen_AP", "Upstairs_AP"},
    "00007": {"Kitchen_AP", "Upstairs_AP", "Study_AP"},
    "00008": {"Kitchen_AP", "Upstairs_AP", "Study_AP"},
}
SWAP = {"camera:kitchen": "living", "camera:living_room": "kitchen"}

Loaded = tuple[dict[str, Recording], list[str]]


def test_all_eight_sequences_load(sphere_loaded: Loaded, sphere_dir: Path) -> None:
    recs, _ = sphere_loaded
    assert sorted(recs) == SEQUENCES
    for name, rec in recs.items():
        meta = json.loads((sphere_dir / "train" / name / "meta.json").read_text())
        assert rec.n_windows == int(np.ceil(meta["end"] - meta["start"]))
        assert rec.ap_names == ("Kitchen_AP", "Lounge_AP", "Upstairs_AP", "Study_AP")
        assert rec.rss_dbm.shape == (rec.n_windows, 4)
        assert 0.8 < (rec.labels >= 0).mean() < 1.0
        assert set(rec.oracle_labels) == {"camera:hallway", "camera:kitchen",
                                          "camera:living_room"}
        assert len(rec.weak_labels) == 9
        finite = rec.rss_dbm[np.isfinite(rec.rss_dbm)]
        assert -110 < finite.min() and finite.max() < -20


def test_ap_presence_matches_the_readme(sphere_loaded: Loaded) -> None:
    recs, _ = sphere_loaded
    for name, rec in recs.items():
        cover = dict(zip(rec.ap_names, np.isfinite(rec.rss_dbm).mean(axis=0), strict=True))
        present = {ap for ap, c in cover.items() if c > 0}
        assert present == PRESENT[name], name
        for ap in present:
            assert cover[ap] > 0.3, (name, ap)


def test_audit_finds_the_swap_in_00007_and_00008_only(sphere_raw: dict[str, Recording]) -> None:
    audits = {name: audit_cameras(rec) for name, rec in sphere_raw.items()}
    for name, a in audits.items():
        if name in ("00007", "00008"):
            assert a.status == "remap", format_audit([a])
            assert a.remap == SWAP
            assert a.camera("kitchen").agreement < 0.05
            assert a.camera("living_room").agreement < 0.05
        else:
            assert a.status == "ok" and a.remap == {}, format_audit([a])
            assert a.camera("kitchen").agreement > 0.95
            assert a.camera("living_room").agreement > 0.95
    # the README's counts (1 s windows)
    assert audits["00001"].camera("kitchen").room_windows["kitchen"] == 378
    assert audits["00001"].camera("living_room").room_windows["living"] == 616
    assert audits["00007"].camera("kitchen").room_windows["living"] == 584
    assert audits["00007"].camera("living_room").room_windows["kitchen"] == 257
    assert audits["00008"].camera("kitchen").room_windows["living"] == 323
    assert audits["00008"].camera("living_room").room_windows["kitchen"] == 387


def test_loader_remaps_00007_and_00008_and_keeps_the_audits(sphere_loaded: Loaded) -> None:
    recs, messages = sphere_loaded
    assert messages == []  # the audit is data on each recording, never a warning
    for name, rec in recs.items():
        assert rec.camera_remap == (SWAP if name in ("00007", "00008") else {}), name
        assert rec.camera_audit is not None and rec.camera_audit.sequence == name
        assert rec.camera_audit.status == ("remap" if name in ("00007", "00008") else "ok")
        assert rec.camera_audit.remap == rec.camera_remap
        # the audit the loader ran is the one a caller would get by re-running it
        assert audit_cameras(rec) == rec.camera_audit


def test_after_the_remap_cameras_agree_with_the_labels(sphere_loaded: Loaded) -> None:
    recs, _ = sphere_loaded
    house = next(iter(recs.values())).house
    pooled = {"camera:hallway": [0, 0, 0]}  # hall, hall or stairs, labelled
    for name, rec in recs.items():
        for sensor in ("camera:kitchen", "camera:living_room"):
            lab = rec.oracle_labels[sensor]
            m = (lab != -1) & (rec.labels != -1)
            if m.sum() >= 30:
                assert (lab[m] == rec.labels[m]).mean() > 0.8, (name, sensor)
        hall = rec.oracle_labels["camera:hallway"]
        m = (hall != -1) & (rec.labels != -1)
        truth = rec.labels[m]
        pooled["camera:hallway"][0] += int((truth == house.index("hall")).sum())
        pooled["camera:hallway"][1] += int(np.isin(truth, [house.index("hall"),
                                                           house.index("stairs")]).sum())
        pooled["camera:hallway"][2] += int(m.sum())
        states = rec.oracle_states()
        m = (states != -1) & (rec.labels != -1)
        assert (states[m] == rec.labels[m]).mean() > 0.9, name
    hall_n, hall_or_stairs_n, n = pooled["camera:hallway"]
    assert hall_n / n > 0.5  # the hallway camera also fires on the stairs
    assert hall_or_stairs_n / n > 0.7


def test_trusting_the_cameras_keeps_the_swap(sphere_raw: dict[str, Recording]) -> None:
    rec = sphere_raw["00007"]
    assert rec.camera_remap == {}
    lab = rec.oracle_labels["camera:kitchen"]
    m = (lab != -1) & (rec.labels != -1)
    assert (lab[m] == rec.labels[m]).mean() < 0.05


@pytest.mark.parametrize("window_s", [2.0, 5.0])
def test_other_window_lengths(sphere_dir: Path, window_s: float) -> None:
    from greenloc.datasets import load_sphere

    (rec,) = load_sphere(sphere_dir, sequences=["00008"], window_s=window_s)
    assert rec.window_s == window_s
    assert rec.camera_remap == SWAP
    assert rec.camera_audit is not None and rec.camera_audit.status == "remap"
