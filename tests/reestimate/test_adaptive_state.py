"""The adaptive update's state file against one written before its split by role.

``data/adaptive_state.json`` was written by greenloc at commit 6897015 (AdaptiveUpdate in
one class): the state after two plays of a reference with hearing (gate and guard on),
the next play's evidence and the model that play gave, every number as ``float.hex``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.reestimate import AdaptiveUpdate, PlayEvidence, make_update_method

WRITTEN_BEFORE = Path(__file__).parent / "data" / "adaptive_state.json"


def _array(entry: dict[str, Any]) -> NDArray[np.float64]:
    values = [float.fromhex(v) for v in entry["hex"]]
    return np.array(values, dtype=np.float64).reshape(entry["shape"])


def _written() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(WRITTEN_BEFORE.read_text(encoding="utf-8"))
    return doc


def _restored(doc: dict[str, Any]) -> AdaptiveUpdate:
    method = make_update_method("adaptive", **doc["options"])
    assert isinstance(method, AdaptiveUpdate)
    method.set_state({k: _array(v) for k, v in doc["state"].items()})
    return method


def test_a_state_written_before_reads_back_bit_for_bit() -> None:
    doc = _written()
    state = _restored(doc).get_state()
    assert sorted(state) == sorted(doc["state"])
    for key, entry in doc["state"].items():
        assert state[key].dtype == np.float64, key
        assert state[key].tobytes() == _array(entry).tobytes(), key


def test_a_state_written_before_gives_the_same_next_model() -> None:
    doc = _written()
    method = _restored(doc)
    ev = doc["evidence"]
    evidence = PlayEvidence(rss_dbm=_array(ev["rss_dbm"]),
                            oracle_states=np.array(ev["oracle_states"], dtype=np.int64),
                            weak_loglik=_array(ev["weak_loglik"]))
    after = method.update(method.current_model(), evidence)
    for key, entry in doc["after"].items():
        assert getattr(after, key).tobytes() == _array(entry).tobytes(), key
