"""No stall: with an empty numba cache and the wall clock, the service compiles before it
subscribes, so its first play end does not hold the estimates back."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import pytest

from tests.live import synth
from tests.live.conftest import greenloc, replay_args, serve_args, stop

MAX_GAP_S = 2.0
PLAY_S = 10.0
"""The test home's plays on the wall clock (its first play end comes 10 s in)."""
COMPILE_TIMEOUT_S = 240.0
"""A cold compile on a busy 2-core machine takes tens of seconds."""


def test_the_first_play_end_with_a_cold_cache_leaves_no_gap_in_the_estimates(
        make_broker: Any, observe: Any, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the compile at start-up the largest gap was 14.9 s here."""
    home = synth.write_home(tmp_path / "home", play_s=PLAY_S)  # short plays: a quick test
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-cache"))  # empty: cold
    broker = make_broker()
    observer = observe(broker)
    state, log = tmp_path / "state", tmp_path / "serve.log"
    serve = greenloc(*serve_args(home, broker, state, tmp_path, "--clock", "wall"), log=log)
    replay = None
    try:
        observer.wait(lambda: b"online" in observer.messages.get("greenloc/status", [])
                      or serve.poll() is not None, COMPILE_TIMEOUT_S, "the service to be online")
        assert serve.poll() is None, log.read_text()
        assert "the play end's code is ready" in log.read_text()
        rlog = tmp_path / "replay.log"
        replay = greenloc(*replay_args(home, broker, tmp_path, "--speed", "10"), log=rlog)
        topic = f"greenloc/{synth.DEVICE}/location"
        play_s = PLAY_S
        # past the first play end (the wall clock's play is PLAY_S seconds) and a few windows
        observer.wait(lambda: any(json.loads(m)["play"] >= 1 and json.loads(m)["window"] >= 3
                                  for m in observer.messages.get(topic, [])),
                      3 * play_s, "the second play's estimates")
        assert stop(serve, log) == 0, log.read_text()
        replay.kill()
        replay.wait(10)
    finally:  # a failed assertion leaves no service reconnecting for ever
        for proc in (serve, replay):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
    arrived = observer.arrived[topic]
    gaps = [b - a for a, b in itertools.pairwise(arrived)]
    assert len(arrived) >= play_s
    assert max(gaps) < MAX_GAP_S, (max(gaps), log.read_text())
