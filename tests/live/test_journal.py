"""The journal and the checkpoints: entries round-trip, a redelivery is known, a state
folder of the version before generic sensor kinds resumes, another deployment's is
refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment
from greenloc.live.checkpoint import StateDir
from greenloc.live.journal import DEDUP_WINDOW, Dedup, decode, digest, encode
from greenloc.live.messages import ClockTick, HardDetection, RssReading, WeakState
from greenloc.live.windowing import OracleTracker
from tests.live import synth
from tests.live.test_broker import assert_same_as_batch
from tests.live.test_engine import _Loop, _plays


def test_entries_round_trip_and_the_version_before_is_read() -> None:
    for message in (RssReading(1.5, "irk:1", 2, -61.0, "hall-node"),
                    HardDetection(2.0, 0, "ev-1", 1.5, None),
                    HardDetection(3.0, 1, "ev-2", 1.5, 2.5),
                    WeakState(4.0, 2, True, 3), WeakState(5.0, 3, False, 2, 10.0),
                    ClockTick(6.0)):
        assert decode(json.loads(json.dumps(encode(message)))) == message
    assert decode(["c", 2.0, 0, "ev-1", 1.5, None]) == HardDetection(2.0, 0, "ev-1", 1.5, None)
    assert decode(["p", 4.0, 2, True, 3]) == WeakState(4.0, 2, True, 3)
    with pytest.raises(GreenlocError, match="new --state folder"):
        decode(["x", 1.0])


def test_dedup_remembers_the_last_messages() -> None:
    dedup = Dedup()
    keys = [digest("t", str(i).encode()) for i in range(DEDUP_WINDOW + 1)]
    assert len(set(keys)) == len(keys) and digest("a", b"b") != digest("a\0", b"b")
    for key in keys:
        dedup.remember(key)
    assert keys[0] not in dedup and keys[1] in dedup and keys[-1] in dedup


def test_the_oracle_tracker_restores_its_snapshot_and_the_one_before() -> None:
    dep = synth.deployment(door=True)
    tracker = OracleTracker(dep)
    tracker.hard(HardDetection(1.0, 0, "a", 1.0, None))
    tracker.weak(WeakState(2.0, 2, True, 3))
    tracker.weak(WeakState(2.5, 3, False, 2, 10.0))  # the door's first state: no mark
    tracker.weak(WeakState(3.0, 3, False, 2, 10.0))  # the same again: no mark
    tracker.weak(WeakState(4.0, 3, True, 2, 10.0))   # opened: 10 s in the hall
    assert tracker.intervals(3, 20.0)[0].tolist() == [4.0]
    assert tracker.intervals(3, 20.0)[1].tolist() == [14.0]
    again = OracleTracker(dep)
    again.restore(json.loads(json.dumps(tracker.snapshot())))
    assert again.snapshot() == tracker.snapshot()
    old = [[[["a", 1.0, 0]], []], [[], []], [[["pir", 2.0, 3]], []], [[], []]]
    again.restore(old)  # the version before: PIRs keyed "pir", no door level
    again.weak(WeakState(5.0, 2, False, 3))
    assert again.intervals(2, 20.0)[1].tolist() == [5.0]
    with pytest.raises(GreenlocError, match="new state folder"):
        again.restore(old[:2])


def _to_previous_version(state: Path) -> None:
    """Rewrite a journal as the version before generic sensor kinds wrote it."""
    for path in (state / "journal").glob("*.jsonl"):
        lines = []
        for line in path.read_text().splitlines():
            item = json.loads(line)
            if item[0] == "h":
                head = item[1]
                head["last_t"] = {("p/" + k[2:] if k == "o/2" else "c/" + k[2:])
                                  if k.startswith("o/") else k: v
                                  for k, v in head["last_t"].items()}
                head["tracker"] = [[[["pir" if k == "weak" else k, s, loc]
                                     for k, s, loc in opened], closed]
                                   for opened, closed, _ in head["tracker"]]
            else:
                kind = item[1][0]
                item[1] = {"d": ["c", *item[1][1:]], "w": ["p", *item[1][1:5]]}.get(
                    kind, item[1])
            lines.append(json.dumps(item, separators=(",", ":")))
        path.write_text("\n".join(lines) + "\n")


def test_a_journal_of_the_version_before_resumes(home: dict[str, Path],
                                                 batch: list[dict[str, object]],
                                                 tmp_path: Path) -> None:
    state = tmp_path / "state"
    loop = _Loop(home, state, (synth.DEVICE,))
    half = len(loop.events) // 2  # a cut just after a PIR switched on, inside a play
    cut = next(i for i, e in enumerate(loop.events) if i > half and e.kind == "on") + 2
    loop.run(loop.events[:cut])
    loop.engine.writer.flush()
    loop.engine.state.release()  # the process dies
    text = "".join(p.read_text() for p in (state / "journal").glob("*.jsonl"))
    assert '"o/2"' in text and '["w",' in text
    _to_previous_version(state)
    loop.engine = loop.make(state, (synth.DEVICE,))
    loop.run(loop.events[cut:])
    loop.engine.close()
    assert_same_as_batch(_plays(state), batch)  # type: ignore[arg-type]


def test_a_state_folder_of_another_deployment_is_refused(tmp_path: Path) -> None:
    dep = synth.deployment()
    state = StateDir(tmp_path / "state")
    doc = state.open_service(dep)
    assert doc["origin_s"] is None and doc["client_id"].startswith("greenloc-")
    state.set_origin(12.0)
    assert state.open_service(dep)["origin_s"] == 12.0
    other = Deployment(name="elsewhere", locations=dep.locations, coords_m=dep.coords_m,
                       ap_names=dep.ap_names, oracles=dep.oracles, timing=dep.timing)
    with pytest.raises(GreenlocError, match="deployment differ"):
        state.open_service(other)
