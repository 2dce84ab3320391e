"""The entries of deployment.toml on the settings layer: one declaration per key, read
from the file and checked on a deployment built in Python, in the format's words."""

from __future__ import annotations

import dataclasses
import math
import re

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given

from greenloc.errors import GreenlocError
from greenloc.home.deployment import (
    Deployment,
    Oracle,
    _Locator,
    deployment_from_dict,
)
from greenloc.home.entries import (
    COORD_LIMIT_M,
    POWER_LIMITS,
    AccessPointEntry,
    Finite,
    LocationEntry,
    OracleEntry,
)
from greenloc.settings import flat_keys

TEXT = """\
schema_version = 1
name = "h"

[[locations]]
name = "kitchen"
x = 0.0
y = 1.0
z = 0.0

[[access_points]]
name = "ap1"

[[oracles]]
name = "cam"
kind = "hard"
covers = ["kitchen"]
"""


def _doc(**oracle: object) -> dict[str, object]:
    entry: dict[str, object] = {"name": "cam", "kind": "hard", "covers": ["kitchen"]}
    entry.update(oracle)
    return {"schema_version": 1, "name": "h",
            "locations": [{"name": "kitchen", "x": 0.0, "y": 1.0, "z": 0.0}],
            "access_points": [{"name": "ap1"}], "oracles": [entry]}


def test_the_entries_keys_are_the_formats_in_its_order() -> None:
    assert list(flat_keys(LocationEntry)) == ["name", "x", "y", "z", "floor"]
    assert list(flat_keys(AccessPointEntry)) == ["name", "position"]
    assert list(flat_keys(OracleEntry)) == ["name", "kind", "sensor", "covers", "active_w",
                                             "standby_w", "switch_on_j", "actuator"]


def test_the_oracle_is_declared_once_and_read_as_its_entry() -> None:
    # The entry's keys are the Oracle's fields (its switch comes from the file's actuator).
    assert [f.name for f in dataclasses.fields(Oracle)] == [*flat_keys(OracleEntry), "switch"]
    switch = {"type": "tasmota", "device": "plug1"}
    got = deployment_from_dict(_doc(actuator=switch, sensor="camera", active_w=2)).oracles[0]
    assert type(got) is Oracle
    assert got == Oracle("cam", "hard", ("kitchen",), 2.0, sensor="camera", actuator="switch",
                         switch=switch)
    assert got.switch == switch and got.switch is not switch
    plain = deployment_from_dict(_doc(kind="weak")).oracles[0]
    assert (plain.sensor, plain.actuator, plain.switch) == ("pir", "never", None)


@pytest.mark.parametrize("kind", [[1], {}, ["hard"], {"type": "hard"}])
def test_a_kind_that_is_not_a_name_is_refused_not_a_crash(kind: object) -> None:
    # Before the entries, a list or table for kind raised TypeError (unhashable).
    with pytest.raises(GreenlocError, match=re.escape(
            f"deployment.toml: line 15: [[oracles]] 'cam': kind must be one of 'hard', 'weak', "
            f"got {kind!r}")):
        deployment_from_dict(_doc(kind=kind), "deployment.toml", TEXT)
    with pytest.raises(GreenlocError, match=re.escape(
            f"deployment 'h': [[oracles]] 'cam': kind must be one of 'hard', 'weak', "
            f"got {kind!r}")):
        Deployment("h", ("kitchen",), np.zeros((1, 3)), ap_names=("ap1",),
                   oracles=(Oracle("cam", kind, ("kitchen",)),))  # type: ignore[arg-type]


def test_each_key_is_refused_naming_its_own_line() -> None:
    doc = _doc()
    doc["locations"] = [{"name": "kitchen", "x": 0.0, "y": "one", "z": 0.0}]
    with pytest.raises(GreenlocError, match=re.escape(
            "deployment.toml: line 7: [[locations]] 'kitchen': y (metres) must be a finite "
            "number, got 'one'")):
        deployment_from_dict(doc, "deployment.toml", TEXT)


def test_a_missing_key_names_the_entry() -> None:
    doc = _doc()
    del doc["oracles"][0]["covers"]  # type: ignore[index]
    with pytest.raises(GreenlocError, match=re.escape(
            "deployment.toml: line 13: [[oracles]] 'cam': missing key 'covers' (an oracle "
            "needs name, kind and covers)")):
        deployment_from_dict(doc, "deployment.toml", TEXT)


_NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.integers(-10**9, 10**9), st.booleans(), st.text(max_size=3))


@given(_NUMBERS, st.sampled_from(sorted(POWER_LIMITS)))
def test_a_power_figure_is_taken_exactly_when_finite_and_in_range(value: object,
                                                                  key: str) -> None:
    limit = POWER_LIMITS[key]
    ok = (isinstance(value, int | float) and not isinstance(value, bool)
          and math.isfinite(value) and 0 <= value <= limit)
    try:
        got = deployment_from_dict(_doc(**{key: value})).oracles[0]
    except GreenlocError as exc:
        assert not ok
        assert str(exc).startswith(f"deployment: [[oracles]] 'cam': {key} must be ")
        assert str(exc).endswith(f", got {value!r}")
    else:
        assert ok
        assert getattr(got, key) == float(value)  # type: ignore[arg-type]


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_a_coordinate_is_taken_within_the_limit_and_refused_beyond(x_m: float) -> None:
    rule = Finite("x (metres)", limit=COORD_LIMIT_M)
    if abs(x_m) <= COORD_LIMIT_M:
        assert rule.typed("x", x_m) == x_m
    else:
        with pytest.raises(GreenlocError, match=re.escape(
                f"x (metres) must be in [-100000, 100000], got {x_m!r}")):
            rule.typed("x", x_m)


_KEYS = st.sampled_from(["name", "x", "kind", "zz", "a b", "x=y", "position"])


@given(st.lists(st.sampled_from(["[[oracles]]", "[timing]", "name = 1", " x= 2", "kind =3",
                                 "zz=", "# c = 1", "a b = 1", "x=y = 4", "position = [1]",
                                 ""]), max_size=12), _KEYS)
def test_the_locator_finds_the_first_line_that_sets_a_key(lines: list[str], key: str) -> None:
    text = "\n".join(lines)
    locator, lines = _Locator("f", text), text.splitlines()
    pattern = re.compile(rf"^\s*{re.escape(key)}\s*=")
    for first in range(len(lines) + 1):
        for stop in range(first, len(lines) + 1):
            expected = next((i for i in range(first, stop) if pattern.match(lines[i])), None)
            assert locator._key_line(key, first, stop) == expected
