"""The bootstrap's checkpoint, ``STATE/bootstrap.npz``: its evidence (each device's
plays: RSS, hard and weak oracles' states), the windows counted per location, and a
JSON meta (``done``, the plays and seconds of evidence, the oracles' joules, each
device's next play, the rule it ran under). Written after each bootstrap play and kept
once the bootstrap is done (:class:`~greenloc.live.bootstrap.Bootstrap`); a restart
mid-bootstrap reads it back.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from greenloc.atomic import write_with
from greenloc.errors import GreenlocError
from greenloc.localiser.bootstrap import BootstrapEvidence, BootstrapRule

BOOTSTRAP_FILE = "bootstrap.npz"
"""The bootstrap's checkpoint, in the state folder."""

_META_KINDS: dict[str, type | tuple[type, ...]] = {
    "done": bool, "plays": int, "seconds": (int, float), "energy_j": (int, float),
    "devices": list, "next_play": dict}
"""The type of each entry of a bootstrap checkpoint's meta (a bool is no number)."""


def bootstrap_in_progress(root: Path) -> bool:
    """Whether the state folder ``root`` holds a bootstrap that is not over."""
    path = root / BOOTSTRAP_FILE
    if not path.is_file():
        return False
    return not read_meta(path)["done"]


def read_meta(path: Path) -> dict[str, Any]:
    """The meta of the bootstrap checkpoint ``path``: a JSON object with ``done``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise GreenlocError(f"{path}: unreadable bootstrap checkpoint ({exc}); the state "
                            "folder is damaged") from None
    if not isinstance(meta, dict) or meta.get("format") != "greenloc-bootstrap":
        wrong = ["format"]
    else:
        wrong = [k for k, kind in _META_KINDS.items() if not isinstance(meta.get(k), kind)
                 or isinstance(meta.get(k), bool) != (kind is bool)
                 or (isinstance(meta[k], float) and not np.isfinite(meta[k]))]
        if not wrong and not (all(isinstance(d, str) for d in meta["devices"]) and all(
                isinstance(p, int) and not isinstance(p, bool)
                for p in meta["next_play"].values())):
            wrong = ["devices", "next_play"]
    if wrong:
        raise GreenlocError(f"{path}: not a bootstrap checkpoint (its meta's "
                            f"{', '.join(wrong)} missing or of the wrong type); the state "
                            "folder is damaged: use a new --state folder")
    return meta


def checkpoint_arrays(evidence: BootstrapEvidence, done: bool, energy_j: float,
                      next_play: dict[str, int], rule: BootstrapRule) -> dict[str, Any]:
    """The checkpoint's arrays (copied: for the writer thread) of the ``evidence`` so far,
    the bootstrap's ``done``, its oracles' ``energy_j`` and each device's ``next_play``."""
    ev = evidence
    meta: dict[str, Any] = {
        "format": "greenloc-bootstrap", "version": 1, "done": done,
        "plays": ev.plays, "seconds": ev.seconds, "energy_j": energy_j,
        "next_play": dict(next_play), "devices": sorted(ev.rss_dbm),
        "min_windows": rule.min_windows, "max_seconds": rule.max_seconds}
    arrays: dict[str, Any] = {"meta": np.array(json.dumps(meta)), "counts": ev.counts.copy()}
    for i, device in enumerate(meta["devices"]):
        for j, (x, h, w) in enumerate(zip(ev.rss_dbm[device], ev.hard_states[device],
                                          ev.weak_states[device], strict=True)):
            arrays[f"rss_{i}_{j}"], arrays[f"hard_{i}_{j}"] = x, h
            arrays[f"weak_{i}_{j}"] = w
    return arrays


def save_checkpoint(path: Path, arrays: dict[str, Any]) -> None:
    """Write :func:`checkpoint_arrays`' arrays to ``path`` atomically."""
    write_with(path, lambda fh: np.savez(fh, **arrays), binary=True)


def load_checkpoint(path: Path, evidence: BootstrapEvidence) -> dict[str, Any]:
    """The checkpoint ``path`` read into ``evidence`` (empty, of the deployment's
    locations); its meta (``done``, ``energy_j``, ``next_play``, checked)."""
    try:
        meta = read_meta(path)
        with np.load(path, allow_pickle=False) as data:
            counts = np.asarray(data["counts"], dtype=np.int64)
            files = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError, KeyError) as exc:
        raise GreenlocError(f"{path}: unreadable bootstrap checkpoint ({exc}); the "
                            "state folder is damaged") from None
    if counts.shape != evidence.counts.shape:
        raise GreenlocError(f"{path}: not a bootstrap of this deployment; use a new "
                            "--state folder")
    ev = evidence
    for i, device in enumerate(meta["devices"]):
        j = 0
        while f"rss_{i}_{j}" in files:
            ev.rss_dbm.setdefault(device, []).append(files[f"rss_{i}_{j}"])
            ev.hard_states.setdefault(device, []).append(files[f"hard_{i}_{j}"])
            ev.weak_states.setdefault(device, []).append(files[f"weak_{i}_{j}"])
            j += 1
    ev.counts, ev.plays, ev.seconds = counts, int(meta["plays"]), float(meta["seconds"])
    return meta
