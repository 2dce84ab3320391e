"""Through the engine: a stray reading under a wildcard creates nothing in Home Assistant,
the wearable is announced within seconds of its first readings."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from greenloc.live.publishers import ha_key
from tests.live import synth
from tests.live.test_engine import _Loop

STRAY = "apple:1005:9-26"


def test_a_stray_reading_creates_no_entity_and_the_wearable_shows_at_once(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", ("*",))
    t0 = loop.events[0].t
    loop.engine.handle(f"espresense/devices/{STRAY}/kitchen-node",
                       json.dumps({"rssi": -90, "timestamp": t0}).encode(), False, 0.0)
    loop.run(loop.events)
    loop.engine.publish_stats()
    loop.engine.close()
    assert STRAY in loop.engine.tracks  # tracked all the same
    stray = [t for t, _ in loop.published if STRAY in t or ha_key(STRAY) in t]
    assert stray == []  # no discovery config, no presence, location or counters
    configs = [t for t, _ in loop.published if t.endswith("/config")]
    assert any(ha_key(synth.DEVICE) in t for t in configs)
    shown = [json.loads(p) for t, p in loop.published
             if t == f"greenloc/{synth.DEVICE}/location"]
    first_rss = min(e.t for e in loop.events if e.kind == "rss")
    assert shown[0]["time"] - first_rss < 5.0  # announced within its first seconds
    assert {"x", "y"} <= set(shown[0])
