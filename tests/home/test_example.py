"""The example deployment shipped with the package."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from greenloc.experiments.example import RECORDINGS, write_example
from greenloc.hmm import GaussianHMM
from greenloc.home.deployment import read_deployment
from greenloc.home.example import example_path
from greenloc.home.folder import list_recordings, read_recording


def files_under(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_regenerating_gives_the_shipped_files_byte_for_byte(tmp_path: Path) -> None:
    shipped = files_under(example_path())
    regenerated = files_under(write_example(tmp_path / "example", seed=0))
    assert sorted(regenerated) == sorted(shipped)
    for name, content in shipped.items():
        assert regenerated[name] == content, name


def test_another_seed_gives_another_example(tmp_path: Path) -> None:
    a = files_under(write_example(tmp_path / "a", seed=1))
    b = files_under(write_example(tmp_path / "b", seed=1))
    assert a == b
    assert a["stream/rss.csv"] != files_under(example_path())["stream/rss.csv"]


def test_the_example_is_small_and_complete() -> None:
    root = example_path()
    assert sum(len(b) for b in files_under(root).values()) < 200_000
    d = read_deployment(root)
    assert d.n_locations == 6 and len(d.ap_names) == 4
    assert all(p is not None for p in d.ap_positions_m)
    (cam,) = d.hard_oracles
    assert len(cam.covers) == 1 and cam.active_w is not None
    assert len(d.weak_oracles) == 2
    assert {o.covers[0] for o in d.oracles} <= set(d.locations)
    assert d.live["node_ap"] and set(d.live["node_ap"].values()) == set(d.ap_names)
    assert [p.name for p in list_recordings(root)] == sorted(name for name, _ in RECORDINGS)


def test_the_example_localises() -> None:
    root = example_path()
    d = read_deployment(root)
    train = [read_recording(root / n, d, require_labels=True) for n in ("train-1", "train-2")]
    stream = read_recording(root / "stream", d)
    assert stream.n_windows == dict(RECORDINGS)["stream"]
    assert np.isnan(stream.rss_dbm).mean() > 0.05  # some packets not heard
    model = GaussianHMM().fit([r.rss_dbm for r in train], [r.labels for r in train],
                              n_states=d.n_locations)
    accuracy = (model.predict(stream.rss_dbm) == stream.labels).mean()
    assert accuracy > 3 / d.n_locations  # far better than chance
    # the camera sees its own location only; the PIRs mostly theirs
    seen = stream.oracle_states() != -1
    assert seen.any() and (stream.oracle_states()[seen] == stream.labels[seen]).all()
    weak = stream.weak_states() != -1
    assert (stream.weak_states()[weak] == stream.labels[weak]).mean() > 0.7
