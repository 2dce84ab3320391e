"""The options of ``greenloc serve`` and ``greenloc replay`` are settings models: the
click options are made from their keys, a value out of range is refused when the
options are built (in Python or from the command line), and the command line imports
them without the service."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import pytest

import greenloc.live
from greenloc.cli import main
from greenloc.errors import GreenlocError
from greenloc.experiments.config import build_config
from greenloc.live.options import BROKER_KEYS, ReplayOptions, ServeOptions
from greenloc.localiser.bootstrap import BootstrapRule
from greenloc.settings import flat_keys
from tests.test_architecture import loaded_by

_REPLAY = dict(recording="rec", deployment="home.toml", broker="mqtt://h:1", device="phone")
_SERVE = dict(deployment="home.toml", broker="mqtt://h:1", state="state")
_RENAMED = {"devices": "device", "min_windows": "bootstrap_windows",
            "max_seconds": "bootstrap_seconds"}
"""serve's keys whose parameter is named otherwise."""


def _params(command: str) -> dict[str, click.Option]:
    return {p.name: p for p in main.commands[command].params
            if isinstance(p, click.Option) and p.name is not None}


def _parsed(command: str, *args: str) -> dict[str, Any]:
    """The values the command's options give it."""
    return dict(main.commands[command].make_context(command, list(args)).params)


@pytest.mark.parametrize(("command", "model"), [("replay", ReplayOptions),
                                                ("serve", ServeOptions)])
def test_each_key_is_an_option_with_its_doc(command: str, model: type) -> None:
    params = _params(command)
    for name, key in flat_keys(model).items():
        option = params[_RENAMED.get(name, name) if command == "serve" else name]
        assert key.doc[1:] in " ".join((option.help or "").split()), name
        assert option.required == (name in ("recording", "deployment", "broker", "device",
                                            "state")), name
    assert params["sync" if command == "replay" else "insecure"].is_flag


def test_the_broker_keys_are_the_same_in_both_models() -> None:
    for name, key in BROKER_KEYS.items():
        assert flat_keys(ReplayOptions)[name] is key and flat_keys(ServeOptions)[name] is key
    assert _params("replay")["broker"].opts == _params("serve")["broker"].opts == ["--broker"]
    assert _params("replay")["broker"].metavar == "URL"


def test_flags_on_by_default_are_turned_off_by_no_options() -> None:
    assert _params("replay")["sync"].opts == ["--no-sync"]
    assert _params("replay")["answer"].opts == ["--no-answer"]
    base = ["--recording", "rec", "--deployment", "home.toml", "--broker", "mqtt://h:1",
            "--device", "phone"]
    plain = build_config(ReplayOptions, None, _parsed("replay", *base))
    off = build_config(ReplayOptions, None, _parsed("replay", *base, "--no-sync",
                                                    "--no-answer", "--insecure"))
    assert (plain.sync, plain.answer, plain.insecure) == (True, True, False)
    assert (off.sync, off.answer, off.insecure) == (False, False, True)
    assert plain == ReplayOptions(**_REPLAY)  # type: ignore[arg-type]
    assert isinstance(plain.recording, Path) and plain.speed == 1.0


@pytest.mark.parametrize(("values", "message"), [
    ({"speed": 0.0}, "--speed must be in [0.001, 1e+06] times real time, got 0.0"),
    ({"speed": float("nan")}, "--speed must be in [0.001, 1e+06] times real time, got nan"),
    ({"speed": 2e6}, "--speed must be in [0.001, 1e+06] times real time, got 2000000.0"),
    ({"sync_timeout": 0.0}, "--sync-timeout must be in (0, 3600] seconds, got 0.0"),
    ({"sync_timeout": float("inf")}, "--sync-timeout must be in (0, 3600] seconds, got inf"),
])
def test_a_replay_out_of_range_is_refused_when_built(values: dict[str, Any],
                                                     message: str) -> None:
    with pytest.raises(GreenlocError) as info:
        ReplayOptions(**_REPLAY, **values)  # type: ignore[arg-type]
    assert str(info.value) == message
    with pytest.raises(GreenlocError) as info:
        build_config(ReplayOptions, None, {**_REPLAY, **values})
    assert str(info.value) == message


def test_a_replay_option_of_another_type_is_refused() -> None:
    with pytest.raises(GreenlocError) as info:
        ReplayOptions(**_REPLAY, speed=True)  # type: ignore[arg-type]
    assert str(info.value) == "--speed must be in [0.001, 1e+06] times real time, got True"
    with pytest.raises(GreenlocError) as info:
        build_config(ReplayOptions, None, {**_REPLAY, "speed": "fast"})
    assert str(info.value) == ("command line: bad value for 'speed': 'fast' (could not "
                               "convert string to float: 'fast')")


def test_the_bounds_are_taken() -> None:
    options = ReplayOptions(**_REPLAY, speed=1e-3, sync_timeout=3600)  # type: ignore[arg-type]
    assert (options.speed, options.sync_timeout) == (1e-3, 3600.0)
    assert ReplayOptions(**_REPLAY, speed=1e6, sync_timeout=1e-9).speed == 1e6  # type: ignore[arg-type]


def test_serve_reads_its_devices_repeated_or_comma_separated() -> None:
    params = _parsed("serve", "--deployment", "d", "--state", "s", "--broker", "mqtt://h:1",
                     "--device", "a, b,,", "--device", "c", "--clock", "payload")
    assert params["device"] == "a, b,,,c"
    options = build_config(ServeOptions, None, {
        k: v for k, v in params.items() if k not in ("forget_devices", *_RENAMED.values())}
        | {"devices": params["device"]})
    assert options.devices == ("a", "b", "c") and options.clock == "payload"
    assert options.model is None and options.bootstrap == BootstrapRule()
    assert ServeOptions(**_SERVE).devices == ()  # type: ignore[arg-type]
    assert ServeOptions(**_SERVE, devices=("x", " y,z")).devices == ("x", "y", "z")  # type: ignore[arg-type]
    with pytest.raises(GreenlocError, match="clock must be one of wall, payload, got 'x'"):
        ServeOptions(**_SERVE, clock="x")  # type: ignore[arg-type]
    with pytest.raises(GreenlocError, match="state must be a path, got 3"):
        ServeOptions(deployment="d", broker="b", state=3)  # type: ignore[arg-type]


def test_the_command_line_imports_the_options_without_the_service() -> None:
    assert loaded_by("import greenloc.cli", ("greenloc.live.service", "greenloc.live.engine",
                                             "greenloc.live.replay", "greenloc.live.mqtt",
                                             "paho")) == []


def test_the_package_names_are_imported_when_used() -> None:
    from greenloc.live.replay import replay_recording
    from greenloc.live.service import serve

    for name in greenloc.live.__all__:
        assert getattr(greenloc.live, name) is not None, name
        assert name in dir(greenloc.live)
    assert greenloc.live.serve is serve and greenloc.live.replay_recording is replay_recording
    assert greenloc.live.ServeOptions is ServeOptions
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        greenloc.live.nothing  # noqa: B018
