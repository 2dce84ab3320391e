"""Fixtures for the dataset tests: a tiny synthetic SPHERE-layout folder written
into tmp_path, and the real SPHERE data when it is available."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest

from greenloc.datasets import load_sphere
from greenloc.home.recording import Recording

ROOMS = ["bath", "bed1", "bed2", "hall", "kitchen", "living", "stairs", "study", "toilet"]
APS = ["Kitchen_AP", "Lounge_AP", "Upstairs_AP", "Study_AP"]
CAMERAS = ["hallway", "kitchen", "living_room"]

# A 10 s sequence, 1 s windows. Study_AP never hears the wearable.
BASE_FILES: dict[str, str] = {
    "acceleration.csv": (
        "t,x,y,z,Kitchen_AP,Lounge_AP,Upstairs_AP,Study_AP\n"
        "0.1,0.9,-0.2,0.1,-60.0,-80.0,,\n"        # line 2, window 0
        "0.6,0.9,-0.2,0.1,-62.0,,,\n"             # line 3, window 0
        "1.2,0.9,-0.2,0.1,,-70.0,,\n"             # line 4, window 1
        "3.5,0.9,-0.2,0.1,-50.0,-90.0,-85.0,\n"   # line 5, window 3
        "3.7,0.9,-0.2,0.1,-52.0,,-87.0,\n"        # line 6, window 3
        "9.9,0.9,-0.2,0.1,-40.0,,,\n"             # line 7, window 9
    ),
    "location_0.csv": (
        "start,end,name,index\n"
        "0.0,2.5,kitchen,4\n"      # windows 0, 1 (centres 0.5, 1.5)
        "2.5,6.0,hall,3\n"         # windows 2..5
        "7.0,9.2,living,5\n"       # windows 7, 8; 6 and 9 unlabelled
    ),
    "video_hallway.csv": "t,centre_2d_x,centre_2d_y\n0.25,1.0,2.0\n2.2,1.0,2.0\n5.5,1.0,2.0\n",
    "video_kitchen.csv": "t,centre_2d_x,centre_2d_y\n0.2,1.0,2.0\n0.3,1.0,2.0\n1.1,1.0,2.0\n",
    "video_living_room.csv": (
        "t,centre_2d_x,centre_2d_y\n7.1,1.0,2.0\n7.2,1.0,2.0\n8.9,1.0,2.0\n12.0,1.0,2.0\n"),
    "pir.csv": (
        "start,end,name,index\n"
        "0.5,1.5,kitchen,4\n"      # windows 0, 1 (0.5 s each)
        "3.0,3.0,hall,3\n"         # zero length: window 3
        "1.2,1.4,study,7\n"        # window 1 (0.2 s): kitchen wins window 1
        "4.0,6.0,hall,3\n"         # windows 4, 5
    ),
    "meta.json": json.dumps({"annotators": [1], "end": 10.0, "start": 0}),
}

BASE_METADATA: dict[str, list[str]] = {
    "rooms.json": ROOMS,
    "access_point_names.json": APS,
    "video_locations.json": CAMERAS,
    "pir_locations.json": ROOMS,
}

SequenceMaker = Callable[..., Path]


def write_sphere(root: Path, name: str = "00001", files: dict[str, str | None] | None = None,
                 metadata: dict[str, object | None] | None = None) -> Path:
    """Write a SPHERE-layout folder ``root/train/<name>`` + ``root/metadata``.

    ``files`` / ``metadata`` override the base contents (None deletes a file;
    metadata values are JSON-encoded unless they are strings).
    """
    seq = root / "train" / name
    seq.mkdir(parents=True, exist_ok=True)
    content: dict[str, str | None] = {**BASE_FILES, **(files or {})}
    for fname, text in content.items():
        if text is not None:
            (seq / fname).write_text(text)
    meta_dir = root / "metadata"
    meta_dir.mkdir(exist_ok=True)
    meta: dict[str, object | None] = {**BASE_METADATA, **(metadata or {})}
    for fname, value in meta.items():
        if value is None:
            continue
        text = value if isinstance(value, str) else json.dumps(value)
        (meta_dir / fname).write_text(text)
    return seq


@pytest.fixture
def make_sequence(tmp_path: Path) -> SequenceMaker:
    """Factory: ``make_sequence(files={...}, metadata={...}, name=...)`` -> sequence folder."""

    def make(files: dict[str, str | None] | None = None,
             metadata: dict[str, object | None] | None = None, name: str = "00001") -> Path:
        return write_sphere(tmp_path / "sphere", name=name, files=files, metadata=metadata)

    return make


@pytest.fixture(scope="session")
def sphere_loaded(sphere_dir: Path) -> tuple[dict[str, Recording], list[str]]:
    """All real sequences loaded with the default camera audit, and any warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recs = load_sphere(sphere_dir)
    return {r.name: r for r in recs}, [str(w.message) for w in caught]


@pytest.fixture(scope="session")
def sphere_raw(sphere_dir: Path) -> dict[str, Recording]:
    """All real sequences with the camera files as they are (--trust-cameras)."""
    return {r.name: r for r in load_sphere(sphere_dir, audit_cameras=False)}
