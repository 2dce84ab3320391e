"""The bootstrap's checkpoint (STATE/bootstrap.npz) on its own: written and read back
equal, its meta checked, a damaged or foreign one refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.live.bootstrap_checkpoint import (
    BOOTSTRAP_FILE,
    bootstrap_in_progress,
    checkpoint_arrays,
    load_checkpoint,
    save_checkpoint,
)
from greenloc.localiser.bootstrap import BootstrapEvidence, BootstrapRule
from greenloc.localiser.fitting import FitSettings


def _evidence() -> BootstrapEvidence:
    ev = BootstrapEvidence(3, FitSettings())
    rng = np.random.default_rng(0)
    for device, plays in (("phone", 2), ("watch", 1)):
        for _ in range(plays):
            ev.add(device, rng.normal(-70, 5, (4, 2)), np.array([0, -1, 1, -1]),
                   np.array([-1, -1, -1, 2]))
            ev.play_done(4.0)
    return ev


def test_the_checkpoint_reads_back_the_evidence_and_the_meta(tmp_path: Path) -> None:
    ev, rule = _evidence(), BootstrapRule(min_windows=5)
    path = tmp_path / BOOTSTRAP_FILE
    save_checkpoint(path, checkpoint_arrays(ev, False, 12.5, {"phone": 3, "watch": 2}, rule))
    assert bootstrap_in_progress(tmp_path)
    back = BootstrapEvidence(3, FitSettings())
    meta = load_checkpoint(path, back)
    assert (meta["done"], meta["energy_j"], meta["next_play"]) == (
        False, 12.5, {"phone": 3, "watch": 2})
    assert (meta["min_windows"], meta["max_seconds"]) == (5, rule.max_seconds)
    assert (back.plays, back.seconds) == (ev.plays, ev.seconds) == (3, 12.0)
    np.testing.assert_array_equal(back.counts, ev.counts)
    for part in ("rss_dbm", "hard_states", "weak_states"):
        mine, theirs = getattr(ev, part), getattr(back, part)
        assert sorted(mine) == sorted(theirs) == ["phone", "watch"]
        for device in mine:
            assert len(mine[device]) == len(theirs[device])
            for a, b in zip(mine[device], theirs[device], strict=True):
                np.testing.assert_array_equal(a, b)
    save_checkpoint(path, checkpoint_arrays(ev, True, 12.5, {}, rule))
    assert not bootstrap_in_progress(tmp_path)


def test_a_checkpoint_of_another_deployment_or_a_damaged_one_is_refused(
        tmp_path: Path) -> None:
    path = tmp_path / BOOTSTRAP_FILE
    save_checkpoint(path, checkpoint_arrays(_evidence(), False, 0.0, {}, BootstrapRule()))
    with pytest.raises(GreenlocError, match="not a bootstrap of this deployment"):
        load_checkpoint(path, BootstrapEvidence(4, FitSettings()))
    arrays = checkpoint_arrays(_evidence(), False, 0.0, {}, BootstrapRule())
    meta = json.loads(str(arrays["meta"]))
    arrays["meta"] = np.array(json.dumps({**meta, "done": 1}))
    save_checkpoint(path, arrays)
    with pytest.raises(GreenlocError, match=r"its meta's done missing or of the wrong type"):
        bootstrap_in_progress(tmp_path)
    path.write_bytes(b"not an npz")
    with pytest.raises(GreenlocError, match="unreadable bootstrap checkpoint"):
        load_checkpoint(path, BootstrapEvidence(3, FitSettings()))
