"""The update methods' options are settings models of the layer (greenloc.settings): each
option's range refused in its own words, wrong types refused as in a deployment's
[method] table, the dataclass behaviour the code relies on kept."""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.observations import NO_LABEL
from greenloc.reestimate import (
    AdaptiveUpdate,
    PaperUpdate,
    PlayEvidence,
    ReestimationConfig,
    make_update_method,
)
from greenloc.reestimate.adaptive_settings import AdaptiveSettings
from greenloc.settings import flat_keys, flat_values
from tests.helpers_sensing import control_model


@pytest.mark.parametrize(("options", "words"), [
    ({"room_prior": 0}, "room_prior must be positive and finite, got 0"),
    ({"room_prior": math.inf}, "room_prior must be positive and finite, got inf"),
    ({"play_mass_cap": -1.0}, "play_mass_cap must be positive (or inf), got -1.0"),
    ({"hear_room_prior": math.nan}, "hear_room_prior must be positive (or inf), got nan"),
    ({"offset_prior": 0.0}, "offset_prior must be positive and finite, got 0.0"),
    ({"transition_prior": math.inf}, "transition_prior must be finite and >= 0, got inf"),
    ({"weak_weight": -1}, "weak_weight must be finite and >= 0, got -1"),
    ({"offset_min_dbm": -131}, "offset_min_dbm must be an RSS in [-130, 0] dBm, got -131"),
    ({"forget": 0}, "forget must be in (0, 1], got 0"),
    ({"forget_every": "day"}, "forget_every must be one of play, s1-play, got 'day'"),
    ({"gate_forget": 1.1}, "gate_forget must be in [0, 1], got 1.1"),
    ({"new_ap_rooms": 3.0}, "new_ap_rooms must be an integer >= 1, got 3.0"),
    ({"em_iterations": 101}, "em_iterations must be an integer >= 1 and <= 100, got 101"),
    ({"room_prior": "big"}, "room_prior must be a number, got 'big'"),
    ({"new_ap_rooms": True}, "new_ap_rooms must be a number, got True"),
    ({"guard": 1}, "guard must be true or false, got 1"),
    ({"forget_every": 3}, "forget_every must be a str, got 3"),
])
def test_an_adaptive_option_is_refused_in_its_own_words(options: dict[str, Any],
                                                        words: str) -> None:
    with pytest.raises(GreenlocError) as info:
        AdaptiveUpdate(**options)
    assert str(info.value) == words


@pytest.mark.parametrize(("options", "words"), [
    ({"weight": 1.5}, "oracle weight must be in [0, 1], got 1.5"),
    ({"weight": math.nan}, "oracle weight must be in [0, 1], got nan"),
    ({"var_floor_db2": 0}, "var_floor_db2 must be positive, got 0"),
    ({"min_mass": -1}, "min_mass must be positive, got -1"),
    ({"transition_pseudocounts": -1.0}, "transition_pseudocounts must be >= 0, got -1.0"),
    ({"hear_pseudocounts": -1.0},
     "hear_pseudocounts must be >= 0 (inf: hearing kept), got -1.0"),
    ({"weight": "a"}, "weight must be a number, got 'a'"),
    ({"update_transitions": "no"}, "update_transitions must be true or false, got 'no'"),
])
def test_a_paper_option_is_refused_in_its_own_words(options: dict[str, Any],
                                                    words: str) -> None:
    with pytest.raises(GreenlocError) as info:
        ReestimationConfig(**options)
    assert str(info.value) == words
    with pytest.raises(GreenlocError) as info:
        make_update_method("paper", **options)
    assert str(info.value) == words


def test_the_paper_label_mode_and_unknown_options_keep_their_words() -> None:
    with pytest.raises(GreenlocError) as info:
        PaperUpdate(label_mode="x")  # type: ignore[arg-type]
    assert str(info.value) == "label_mode must be 'hard' or 'soft', got 'x'"
    with pytest.raises(GreenlocError) as info:
        make_update_method("paper", colour=1)
    assert str(info.value) == ("paper update: ReestimationConfig.__init__() got an "
                               "unexpected keyword argument 'colour'")
    with pytest.raises(GreenlocError) as info:
        make_update_method("adaptive", colour=1)
    assert str(info.value) == ("adaptive update: AdaptiveUpdate.__init__() got an "
                               "unexpected keyword argument 'colour'")


def test_the_ends_a_range_allows_are_accepted() -> None:
    method = AdaptiveUpdate(play_mass_cap=math.inf, hear_room_prior=math.inf,
                            transition_prior=None, offset_prior=None, new_ap_readings=0,
                            forget=1, gate_forget=0, em_iterations=100, offset_min_dbm=-130)
    assert method.play_mass_cap == math.inf and method.transition_prior is None
    assert method.forget == 1.0 and isinstance(method.forget, float)  # a real number a float
    assert isinstance(method.new_ap_rooms, int) and method.em_iterations == 100
    config = ReestimationConfig(weight=0, min_mass=math.inf, hear_pseudocounts=math.inf,
                                transition_pseudocounts=0)
    assert config.weight == 0.0 and isinstance(config.weight, float)


def test_the_adaptive_update_is_its_settings_with_a_state() -> None:
    method = AdaptiveUpdate(room_prior=12.0, gate=True)
    assert isinstance(method, AdaptiveSettings) and dataclasses.is_dataclass(method)
    assert method.options() == flat_values(method)
    assert set(method.options()) == set(flat_keys(AdaptiveSettings))
    assert "reference" not in method.options()
    again = make_update_method("adaptive", **method.options())
    assert again.options() == method.options()
    with pytest.raises(dataclasses.FrozenInstanceError):
        method.room_prior = 1.0  # type: ignore[misc]
    # the state is the method's own, and moves with it
    ref = control_model()
    x = np.full((6, ref.n_aps), -60.0)
    labels = np.array([0, 0, 1, 1, NO_LABEL, 0])
    method.update(ref, PlayEvidence(x, labels))
    copied = copy.deepcopy(method)
    state, copied_state = method.get_state(), copied.get_state()
    assert state and set(state) == set(copied_state)
    for key in state:
        np.testing.assert_array_equal(state[key], copied_state[key])
    method.set_state({})
    assert method.reference is None and copied.reference is not None


def test_the_paper_update_is_a_frozen_settings_model() -> None:
    method = PaperUpdate(ReestimationConfig(weight=0.5), "soft")
    assert method.options() == {"label_mode": "soft", **dataclasses.asdict(method.config)}
    assert set(method.options()) == set(flat_keys(PaperUpdate))
    assert PaperUpdate(weight=0.5, label_mode="soft") == method  # the config's keys fold in
    changed = dataclasses.replace(method.config, weight=0.25)
    assert changed.weight == 0.25 and method.config.weight == 0.5
    with pytest.raises(GreenlocError, match=r"oracle weight must be in \[0, 1\], got 2"):
        dataclasses.replace(method.config, weight=2)
    assert ReestimationConfig.weight == 0.7  # the class still says its defaults
