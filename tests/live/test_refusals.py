"""Refusals of the live service's inputs as a careless or hostile user gives them: every
``[live]`` number bounded (NaN refused), and the teach topic's payloads."""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.cli import main
from greenloc.datasets.deployment import write_deployment
from greenloc.errors import GreenlocError
from greenloc.live.config import NUMBER_RANGES, LiveConfig, live_config
from tests.live import synth
from tests.live.conftest import free_port

DEP = synth.deployment()
NUMBERS = sorted(k for k in NUMBER_RANGES if k in {f.name for f in fields(LiveConfig)})
WHOLE = {"max_devices", "confirm_tries", "teach_per_minute", "announce_nodes"}


def _config(key: str, value: object) -> LiveConfig:
    live = {**DEP.live, key: value}
    if key == "away_seconds":  # forget_seconds must be at least away_seconds
        live["forget_seconds"] = NUMBER_RANGES["forget_seconds"][1]
    if key == "forget_seconds":
        live["away_seconds"] = NUMBER_RANGES["away_seconds"][0]
    return live_config(replace(DEP, live=live), "deployment.toml")


def test_every_live_number_has_a_range_holding_its_default() -> None:
    numeric = [f.name for f in fields(LiveConfig) if f.type in ("int", "float")]
    assert sorted(numeric) == NUMBERS
    for key in NUMBERS:
        lo, hi = NUMBER_RANGES[key]
        assert lo <= getattr(LiveConfig(), key) <= hi, key
        assert getattr(_config(key, lo), key) == lo


@pytest.mark.parametrize("key", NUMBERS)
def test_live_numbers_outside_their_range_are_refused(key: str) -> None:
    lo, hi = NUMBER_RANGES[key]
    for value in (math.nan, math.inf, -math.inf, 0, -1, hi * 10, 1e15, lo / 10):
        if value == 0 and lo <= 0:
            continue
        with pytest.raises(GreenlocError) as info:
            _config(key, value)
        text = str(info.value)
        assert text.startswith(f"deployment.toml: [live]: {key} must be a number in ") \
            and "\n" not in text, text


@settings(max_examples=60, deadline=None)
@given(key=st.sampled_from([k for k in NUMBERS if k not in WHOLE]),
       value=st.floats(allow_nan=True, allow_infinity=True))
def test_a_live_seconds_key_is_taken_exactly_when_in_its_range(key: str, value: float) -> None:
    lo, hi = NUMBER_RANGES[key]
    if lo <= value <= hi:
        try:
            config = _config(key, value)
        except GreenlocError as exc:  # a rule between two keys, not the range
            assert "at least" in str(exc)
        else:
            assert getattr(config, key) == value
    else:
        with pytest.raises(GreenlocError, match=f"{key} must be a number in"):
            _config(key, value)


def test_serve_refuses_confirm_tries_1e15_before_connecting(home: dict[str, Path],
                                                            tmp_path: Path) -> None:
    path = write_deployment(replace(DEP, live={**DEP.live, "confirm_tries": 1e15}),
                            tmp_path / "deployment.toml")
    result = CliRunner().invoke(main, [
        "serve", "--deployment", str(path), "--model", str(home["model"]),
        "--broker", f"mqtt://127.0.0.1:{free_port()}", "--state", str(tmp_path / "state"),
        "--device", synth.DEVICE, "--insecure"])
    assert result.exit_code == 2, result.output
    assert result.output.strip() == (f"greenloc: error: {path}: [live]: confirm_tries must be "
                                     "a number in [1, 100], got 1000000000000000.0")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deployment.toml"]
