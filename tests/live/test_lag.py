"""The published estimate: a fixed lag (``[live] lag_windows``), and a user's correction
shown from the window it arrives in."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.home.deployment import read_deployment
from greenloc.live.config import live_config
from greenloc.live.service import read_setup
from tests.live import synth
from tests.live.conftest import with_live
from tests.live.test_engine import _Loop, _plays, _windows
from tests.live.test_teach import T0, TEACH, _cut

WINDOWS = int(synth.PLAY_S / synth.WINDOW_S)


class _ClockedLoop(_Loop):
    """The engine's loop, each location message kept with the engine's clock."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.located: list[tuple[float, dict[str, Any]]] = []
        super().__init__(*args, **kwargs)

    def _publish(self, topic: str, payload: str, *, retain: bool = False,
                 qos: int = 0) -> None:
        if topic.endswith("/location") and payload:
            clock = self.engine.tracking.times.clock_s
            self.located.append((float("nan") if clock is None else clock,
                                 json.loads(payload)))
        super()._publish(topic, payload, retain=retain, qos=qos)


def _loop(home: dict[str, Path], tmp_path: Path, lag: int) -> _ClockedLoop:
    return _ClockedLoop(with_live(home, tmp_path, lag_windows=lag), tmp_path / "state",
                        (synth.DEVICE,))


@pytest.mark.parametrize("lag", [1, 4])
def test_each_window_is_published_once_lag_windows_late(home: dict[str, Path],
                                                        tmp_path: Path, lag: int) -> None:
    loop = _loop(home, tmp_path, lag)
    loop.run(loop.events)
    loop.engine.close()
    by_play: dict[int, list[int]] = {}
    for clock, doc in loop.located:  # always lag windows late, across the plays' ends
        by_play.setdefault(doc["play"], []).append(doc["window"])
        sent_s = doc["time"] + synth.WINDOW_S + lag * synth.WINDOW_S
        assert clock == pytest.approx(sent_s, abs=1e-6)
    last = max(by_play)
    assert all(windows == list(range(WINDOWS)) for p, windows in by_play.items() if p < last)
    assert by_play[last] == list(range(WINDOWS - lag))  # the recording ends: the rest owed
    # the log's live estimate is the one published
    rows = _windows(tmp_path / "state")
    published = {(d["play"], d["window"]): d["location"] for _, d in loop.located}
    assert all(published[(p, w)] == live for p, w, live in
               zip(rows["play"], rows["window"], rows["live_location"], strict=True)
               if (p, w) in published)


def test_a_lag_of_a_whole_play_publishes_the_plays_smoothed_estimate(
        home: dict[str, Path], tmp_path: Path) -> None:
    loop = _loop(home, tmp_path, WINDOWS)
    loop.run(loop.events)
    loop.engine.close()
    plays, rows = _plays(tmp_path / "state"), _windows(tmp_path / "state")
    s2 = set(plays.loc[plays["mode"] == "S2", "play"])
    assert s2
    rss_only = rows[rows["play"].isin(s2)]  # an S2 play's smoothed estimate is RSS-only
    assert (rss_only["live_location"] == rss_only["location"]).all()
    pd.testing.assert_series_equal(rss_only["live_probability"], rss_only["probability"],
                                   check_names=False, rtol=1e-9)


@pytest.mark.parametrize("lag", [0, 5])
def test_a_correction_is_published_from_the_window_it_arrives_in(
        home: dict[str, Path], tmp_path: Path, lag: int) -> None:
    loop = _loop(home, tmp_path, lag)
    now = T0 + 4 * synth.PLAY_S + 20.5  # inside window 20 of play 4
    cut = _cut(loop, now)
    loop.run(loop.events[:cut])
    shown = loop.located[-1][1]["location"]
    wrong = next(loc for loc in synth.LOCATIONS if loc != shown)
    sent = len(loop.located)
    loop.engine.handle(TEACH, json.dumps({"location": wrong, "timestamp": now}).encode(),
                       False, 0.0)
    loop.run(loop.events[cut:])
    loop.engine.close()
    first = loop.located[sent]  # the message at the end of the window it arrived in
    assert first[0] == pytest.approx(T0 + 4 * synth.PLAY_S + 21.0)
    assert first[1]["location"] == wrong and first[1]["probability"] == 1.0
    assert first[1]["window"] == 20 - lag
    corrected = [d for _, d in loop.located[sent:] if d["play"] == 4 and d["window"] <= 20]
    assert all(d["location"] == wrong and d["probability"] == 1.0 for d in corrected)


def test_lag_windows_is_range_checked(home: dict[str, Path], tmp_path: Path) -> None:
    dep = read_deployment(home["deployment"])
    assert live_config(dep).presence.lag_windows == 5
    for value in (-1, 2.5, "3", 601):
        bad = with_live(home, tmp_path, lag_windows=value)
        with pytest.raises(GreenlocError, match="lag_windows"):
            read_setup(bad["deployment"], bad["model"])
