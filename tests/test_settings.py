"""The settings layer: keys declared once on their models, checked when a model is built,
read from a file's table and the command line with refusals that name their source."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from greenloc.cli import main
from greenloc.controller import (
    CONTROLLER_RANGES,
    KEY_ALIASES,
    SETTINGS_RANGES,
    ControllerSettings,
    ControllerTable,
    read_settings,
)
from greenloc.errors import GreenlocError
from greenloc.experiments.config import (
    OPTION_RANGES,
    RANGES,
    AuditOptions,
    ExecutionOptions,
    SimulationConfig,
    ValidationConfig,
    build_config,
)
from greenloc.home.audit_result import DEFAULT_MIN_SHARE, DEFAULT_MIN_WINDOWS
from greenloc.localiser import FitSettings
from greenloc.localiser.bootstrap import MAX_SECONDS_RANGE, BootstrapRule
from greenloc.settings import flat_keys, flat_values, read


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_a_real_number_is_taken_exactly_when_in_its_range(alpha: float) -> None:
    inside = math.isfinite(alpha) and 0.0 < alpha <= 1.0
    if inside:
        assert ControllerSettings(alpha=alpha).alpha == alpha
    else:
        with pytest.raises(GreenlocError) as info:
            ControllerSettings(alpha=alpha)
        assert str(info.value) == f"alpha must be in (0, 1], got {alpha!r}"


@given(st.integers(min_value=-10**20, max_value=10**20))
def test_an_integer_is_taken_exactly_when_in_its_range(seed: int) -> None:
    if 0 <= seed <= 10**18:
        assert ControllerSettings(seed=seed).seed == seed
    else:
        with pytest.raises(GreenlocError, match=r"^seed must be >= 0 and <= 10\^18, got "):
            ControllerSettings(seed=seed)


@given(st.floats(min_value=0.1, max_value=600.0), st.integers(min_value=1, max_value=100))
def test_text_from_the_command_line_reads_as_the_number_it_writes(
        window_s: float, n: int) -> None:
    play_s = window_s * n
    config = build_config(ValidationConfig, None, {"window_seconds": repr(window_s),
                                                   "play_seconds": f" {play_s!r} "})
    assert (config.window_seconds, config.play_seconds) == (window_s, play_s)


def test_a_study_holds_the_controllers_settings_rather_than_a_copy() -> None:
    names = [f.name for f in fields(ValidationConfig)]
    assert "controller" in names and not {"alpha", "seed", "tau"} & set(names)
    config = build_config(SimulationConfig, {"alpha": 0.2, "seed": 4}, {"tau": "2"})
    assert config.controller == ControllerSettings(seed=4, alpha=0.2, tau=2.0)
    assert config.controller_settings("softmax") == replace(config.controller,
                                                             policy="softmax")
    assert config.seed == 4
    assert {k: config.to_dict()[k] for k in ("seed", "alpha", "tau")} == {
        "seed": 4, "alpha": 0.2, "tau": 2.0}
    assert "policy" not in flat_keys(SimulationConfig)  # a study runs its policies


def test_the_validation_holds_the_fits_settings_rather_than_a_copy() -> None:
    names = [f.name for f in fields(ValidationConfig)]
    assert "fit" in names and not set(flat_keys(FitSettings)) & set(names)
    assert ValidationConfig().fit == FitSettings()
    config = build_config(ValidationConfig, {"min_std_db": 2.0, "pir_model": "symmetric"},
                          {"weak_hit_prob": "0.7", "std_prior": None})
    assert config.fit == FitSettings(min_std_db=2.0, weak_model="symmetric",
                                     weak_hit_prob=0.7)
    assert replace(config, smoothing=0.3).fit == replace(config.fit, smoothing=0.3)
    assert {k: config.to_dict()[k] for k in flat_keys(FitSettings)} == flat_values(config.fit)
    with pytest.raises(GreenlocError, match=r"^min_std_db must be in \[0.01, 100\], got 0.0$"):
        build_config(ValidationConfig, {"min_std_db": 0.0}, {})


def test_each_key_is_declared_once_and_shared_by_the_tables_that_read_it() -> None:
    assert flat_keys(ControllerTable) is flat_keys(ControllerTable)
    assert SETTINGS_RANGES == flat_keys(ControllerTable)
    for name in ("agent", "alpha", "gamma", "epsilon", "tau"):
        assert RANGES[name] is CONTROLLER_RANGES[name]
    for name in flat_keys(FitSettings):
        assert RANGES[name] is SETTINGS_RANGES[name]
    assert all(key.doc for key in {**RANGES, **SETTINGS_RANGES}.values())


def test_read_names_the_source_of_each_refused_value() -> None:
    sources = [({"alpha": 0.5}, "home.toml: [controller]"), ({"gamma": "x"}, "command line")]
    with pytest.raises(GreenlocError, match=r"^command line: bad value for 'gamma': 'x' "):
        read(ControllerTable, sources)
    with pytest.raises(GreenlocError) as info:
        read(ControllerTable, [({"epsilon": 2.0}, "home.toml: [controller]")])
    assert str(info.value) == "home.toml: [controller]: epsilon must be in [0, 1], got 2.0"
    table, origins = read(ControllerTable, [({"pir_model": "none"}, "f"), ({"seed": 2}, "c")],
                          aliases=KEY_ALIASES)
    assert (table.fit.weak_model, table.controller.seed) == ("none", 2)
    assert origins == {"weak_model": "f", "seed": "c"}


def test_the_values_in_effect_are_every_key_of_the_table() -> None:
    settings = read_settings({"policy": "greedy", "min_std_db": 2.0})
    assert list(settings.values) == list(SETTINGS_RANGES)
    assert settings.values == flat_values(ControllerTable(
        controller=ControllerSettings(policy="greedy"), fit=FitSettings(min_std_db=2.0)))


def test_the_options_are_made_from_the_keys() -> None:
    text = CliRunner().invoke(main, ["simulate", "--help"], terminal_width=200).output
    for name in ("alpha", "snr_db", "aps"):
        key = RANGES[name]
        assert f"--{name.replace('_', '-')}" in text
        assert key.doc[1:] in " ".join(text.split()), name
    text = CliRunner().invoke(main, ["validate", "--help"], terminal_width=200).output
    assert "--weak-model, --pir-model" in text and "--trust-cameras" in text


def test_the_execution_and_audit_options_are_made_from_their_models() -> None:
    assert OPTION_RANGES == {"workers": flat_keys(ExecutionOptions)["workers"],
                             "min_windows": flat_keys(AuditOptions)["min_windows"],
                             "min_share": flat_keys(AuditOptions)["min_share"]}
    assert flat_keys(AuditOptions)["window_seconds"] is RANGES["window_seconds"]
    assert (AuditOptions().min_windows, AuditOptions().min_share) == (
        DEFAULT_MIN_WINDOWS, DEFAULT_MIN_SHARE)
    text = " ".join(CliRunner().invoke(main, ["sphere-audit", "--help"],
                                       terminal_width=200).output.split())
    assert f"a remap (default {DEFAULT_MIN_WINDOWS})." in text
    assert f"room needs (default {DEFAULT_MIN_SHARE:g})." in text
    text = " ".join(CliRunner().invoke(main, ["simulate", "--help"],
                                       terminal_width=200).output.split())
    assert "--workers INTEGER Local worker processes (none: one per core)." in text


@given(st.integers(min_value=-10**6, max_value=10**6))
def test_workers_is_taken_exactly_when_in_its_range(workers: int) -> None:
    if 1 <= workers <= 256:
        assert build_config(ExecutionOptions, None, {"workers": workers}).workers == workers
    else:
        with pytest.raises(GreenlocError) as info:
            build_config(ExecutionOptions, None, {"workers": workers})
        assert str(info.value) == f"workers must be >= 1 and <= 256, got {workers}"


def test_the_bootstrap_rule_is_a_model_and_its_options_are_made_from_it() -> None:
    keys = flat_keys(BootstrapRule)
    assert list(keys) == ["min_windows", "max_seconds"]
    serve, run = (" ".join(CliRunner().invoke(main, [command, "--help"],
                                              terminal_width=200).output.split())
                  for command in ("serve", "run"))
    assert f"--bootstrap-windows INTEGER Without --model: {keys['min_windows'].doc}" in serve
    assert f"--bootstrap-seconds FLOAT Without --model: {keys['max_seconds'].doc}" in serve
    assert f"--bootstrap-seconds FLOAT With --bootstrap: {keys['max_seconds'].doc}" in run
    rule = build_config(BootstrapRule, None, {"min_windows": 7, "max_seconds": None})
    assert rule == BootstrapRule(min_windows=7) and rule.weak_windows == 2


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_the_bootstrap_time_limit_is_taken_exactly_when_in_its_range(seconds: float) -> None:
    low, high = MAX_SECONDS_RANGE
    if low <= seconds <= high:
        assert BootstrapRule(max_seconds=seconds).max_seconds == seconds
    else:
        with pytest.raises(GreenlocError) as info:
            BootstrapRule(max_seconds=seconds)
        assert str(info.value) == (f"the bootstrap's max_seconds must be in [{low:g}, "
                                   f"{high:g}] seconds, got {seconds!r}")
