"""The registry is the only way to build an update method, and every driver uses it."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import numpy as np
import pytest

from greenloc.controller import read_settings
from greenloc.errors import GreenlocError
from greenloc.experiments.config import ValidationConfig
from greenloc.hmm import GaussianHMM
from greenloc.localiser import AdaptiveLocaliser, LocaliserState, load_state, save_state
from greenloc.reestimate import (
    UPDATE_METHODS,
    AdaptiveUpdate,
    PaperUpdate,
    PlayEvidence,
    make_update_method,
    register_update_method,
)
from greenloc.settings import Interval, Key, settings
from tests.helpers_sensing import COORDS_M, control_model


class _Shifting:
    """A toy method's work: every update moves every mean by ``step_db``; no state."""

    step_db: float

    def update(self, model: GaussianHMM, evidence: PlayEvidence) -> GaussianHMM:
        out = model.copy()
        out.means_ = out.means_ + self.step_db
        return out

    def options(self) -> dict[str, Any]:
        return {"step_db": self.step_db}

    def get_state(self) -> dict[str, np.ndarray]:
        return {}

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        assert not state


@dataclass
class ShiftUpdate(_Shifting):
    """A toy method: every update moves every mean by ``step_db``."""

    step_db: float = 1.0
    name: ClassVar[str] = "shift"


@pytest.fixture
def shift_registered() -> Iterator[None]:
    register_update_method("shift", ShiftUpdate, config_keys={"oracle_weight": "step_db"})
    yield
    del UPDATE_METHODS["shift"]


def test_unknown_name_is_refused() -> None:
    with pytest.raises(GreenlocError, match="unknown update method 'magic'; choose one of"):
        make_update_method("magic")


def test_bad_option_names_the_method() -> None:
    with pytest.raises(GreenlocError, match=r"paper update: .*'colour'"):
        make_update_method("paper", colour="red")


def test_builtin_methods_by_name() -> None:
    assert isinstance(make_update_method("paper"), PaperUpdate)
    assert isinstance(make_update_method("adaptive", room_prior=4.0), AdaptiveUpdate)


def test_a_registered_method_runs_in_the_studies_and_the_deployments(
        shift_registered: None) -> None:
    config = ValidationConfig(method="shift", oracle_weight=0.25)
    method = config.update_method()
    assert isinstance(method, ShiftUpdate) and method.step_db == 0.25
    settings = read_settings({"method": "shift", "oracle_weight": 0.5}, {})
    assert isinstance(settings.method.build(), ShiftUpdate)
    assert settings.method.build().step_db == 0.5
    loc = AdaptiveLocaliser(control_model(), COORDS_M, method=method)
    loc.process(np.array([[-50.0], [-80.0]]), oracles_on=True,
                oracle_states=np.array([0, 1]))
    np.testing.assert_allclose(loc.model.means_, control_model().means_ + 0.25)


def test_a_registered_method_round_trips_the_state_file(shift_registered: None,
                                                         tmp_path: Any) -> None:
    loc = AdaptiveLocaliser(control_model(), COORDS_M, method=ShiftUpdate(3.0))
    save_state(tmp_path / "s.npz", LocaliserState(loc))
    back = load_state(tmp_path / "s.npz").localiser
    assert isinstance(back.method, ShiftUpdate) and back.method.step_db == 3.0


@settings
class DampedShift(_Shifting):
    """A toy method whose options are a settings model: its [method] table is read by
    the layer."""

    step_db: Annotated[float, Key(float, Interval(-10.0, 10.0), "dB added to every mean")
                       ] = 1.0
    name: ClassVar[str] = "damped-shift"


def test_a_method_that_is_a_settings_model_has_its_method_table_read_by_the_layer() -> None:
    register_update_method(DampedShift.name, DampedShift)
    try:
        assert UPDATE_METHODS[DampedShift.name].settings is DampedShift
        settings = read_settings({"method": "damped-shift"}, {"step_db": -2.5})
        method = settings.method.build()
        assert isinstance(method, DampedShift) and method.step_db == -2.5
        with pytest.raises(GreenlocError) as info:
            read_settings({"method": "damped-shift"}, {"step_db": 20}, "d.toml: [controller]")
        assert str(info.value) == "d.toml: [method]: step_db must be in [-10, 10], got 20.0"
        with pytest.raises(GreenlocError) as info:
            read_settings({"method": "damped-shift"}, {"step": 2}, "d.toml: [controller]")
        assert str(info.value) == ("d.toml: [method]: unknown option(s) step of the "
                                   "'damped-shift' update method; valid options: step_db")
    finally:
        del UPDATE_METHODS[DampedShift.name]


def test_a_method_without_a_settings_model_is_checked_by_building_it(
        shift_registered: None) -> None:
    assert UPDATE_METHODS["shift"].settings is None
    with pytest.raises(GreenlocError) as info:
        read_settings({"method": "shift"}, {"step": 2}, "d.toml: [controller]")
    assert str(info.value) == ("d.toml: [method]: unknown option(s) step of the 'shift' "
                               "update method; valid options: step_db")
    with pytest.raises(GreenlocError) as info:
        read_settings({"method": "shift"}, {"step_db": "x"}, "d.toml: [controller]")
    assert str(info.value) == "d.toml: [method]: step_db must be a number, got 'x'"
    assert read_settings({"method": "shift"}, {"step_db": 3.0}).method.build().options() == {
        "step_db": 3.0}
