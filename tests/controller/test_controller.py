"""The controller module: one Algorithm-1 step, the controller factory, the one parser."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc.agents import SarsaAgent
from greenloc.controller import (
    A1,
    A2,
    DEFAULT_POLICY,
    S1,
    S2,
    Controller,
    ControllerSettings,
    check_method,
    read_settings,
    sensing_step,
)
from greenloc.controller.policy import DutyCycle, duty_cycle_controller
from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.localiser import AdaptiveLocaliser
from greenloc.observations import NO_LABEL
from greenloc.reestimate import AdaptiveUpdate, PaperUpdate, PlayEvidence
from greenloc.seeding import AGENT_STREAM, child_rng
from tests.helpers_sensing import COORDS_M, control_model


def _localiser() -> AdaptiveLocaliser:
    return AdaptiveLocaliser(control_model(), COORDS_M)


def test_step_in_s1_learns_and_rewards_the_error_drop() -> None:
    loc = _localiser()
    rss = np.array([[-50.0], [-52.0], [-80.0]])
    labels = np.array([0, 0, 1])
    step = sensing_step(loc, rss, state=S1, action=A2, oracle_states=labels)
    assert step.oracles_on and step.next_state == A2
    assert step.outcome.error_prev == np.inf and step.outcome.error_t == 0.0
    assert step.boost == 1.0 and step.reward == 0.0 + 1.0  # r(S1, A2) = 0
    assert loc.plays_done == 1
    again = sensing_step(loc, rss, state=S2, action=A2, oracle_states=labels)
    assert not again.oracles_on and again.outcome.n_oracle_labels == 0
    assert again.boost == -1.0 and again.reward == 1.0 - 1.0  # r(S2, A2) = +1, e(t) = e(t-1)


_ = NO_LABEL
RSS = np.array([[-50.0], [-52.0], [-80.0], [-78.0], [-51.0]])
CAMERAS = np.array([0, 0, 1, _, _])
CORRECTED = np.array([_, 1, _, 0, _])
"""A play, its cameras' labels and the user's corrections: one over a camera (step
1), one where no camera saw the person (step 3)."""
WEAK = np.array([[0.0, 2.0]] * 5)


def assert_same_model(a: GaussianHMM, b: GaussianHMM) -> None:
    for name in ("startprob_", "transmat_", "means_", "stds_"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _method_localiser(method: str) -> AdaptiveLocaliser:
    update = PaperUpdate() if method == "paper" else AdaptiveUpdate()
    return AdaptiveLocaliser(control_model(), COORDS_M, method=update)


@pytest.mark.parametrize("method", ["paper", "adaptive"])
def test_corrections_in_s1_win_over_the_cameras(method: str) -> None:
    """In S1 a correction is a hard label in its steps, over the camera's: the step is
    the one the merged labels give (fusion, e(t), the update), and counts it."""
    loc, twin = _method_localiser(method), _method_localiser(method)
    step = sensing_step(loc, RSS, state=S1, action=A1, oracle_states=CAMERAS,
                        weak_loglik=WEAK, corrected_states=CORRECTED)
    merged = np.array([0, 1, 1, 0, _])
    ref = sensing_step(twin, RSS, state=S1, action=A1, oracle_states=merged, weak_loglik=WEAK)
    out = step.outcome
    np.testing.assert_array_equal(out.predicted, [0, 1, 1, 0, 0])  # the labels pin them
    np.testing.assert_array_equal(out.predicted, ref.outcome.predicted)
    np.testing.assert_array_equal(out.predicted_rss, ref.outcome.predicted_rss)
    np.testing.assert_array_equal(out.posterior, ref.outcome.posterior)
    # RSS alone says room 0 at step 1 and room 1 at step 3: 2 of 4 labels 3 m off
    assert out.error_t == ref.outcome.error_t == pytest.approx(1.5)
    assert out.n_oracle_labels == 4 and out.n_corrected_learned == 2
    assert step.reward == ref.reward and step.oracles_on
    assert_same_model(loc.model, twin.model)


@pytest.mark.parametrize("method", ["paper", "adaptive"])
def test_corrections_in_s2_are_learned_alone_and_the_play_stays_s2(method: str) -> None:
    """In S2 the play is decoded from the RSS alone, e(t) = e(t-1), no oracle label is
    counted; the model then changes exactly as one update from the corrected steps
    alone (the cameras' labels and the weak evidence are off)."""
    loc = _method_localiser(method)
    sensing_step(loc, RSS, state=S1, action=A2, oracle_states=CAMERAS)  # e(0) is finite
    twin = loc.copy()
    step = sensing_step(loc, RSS, state=S2, action=A2, oracle_states=CAMERAS,
                        weak_loglik=WEAK, corrected_states=CORRECTED)
    out = step.outcome
    assert not step.oracles_on and not out.oracles_on and step.next_state == A2
    assert out.error_t == out.error_prev == twin.error_prev
    assert step.boost == -1.0 and step.reward == 1.0 - 1.0  # r(S2, A2) + B_t, no e(t)
    assert out.n_oracle_labels == 0 and out.n_corrected_learned == 2
    rss_only, _proba = twin.localise(RSS)
    np.testing.assert_array_equal(out.predicted, rss_only)
    np.testing.assert_array_equal(out.predicted, out.predicted_rss)
    expected = twin.method.update(twin.model, PlayEvidence(RSS, CORRECTED, None))
    assert_same_model(loc.model, expected)
    assert np.abs(loc.model.means_ - twin.model.means_).max() > 0.1  # it learned
    # no correction: an S2 play learns nothing; a method that forgets with time
    # (the adaptive update's default) only lets what it learned fade
    twin = loc.copy()
    elapse = getattr(twin.method, "elapse", None)
    faded = twin.model if elapse is None else elapse(twin.model)
    quiet = sensing_step(loc, RSS, state=S2, action=A2, oracle_states=CAMERAS,
                         corrected_states=np.full(5, NO_LABEL))
    assert quiet.outcome.n_corrected_learned == 0
    assert_same_model(loc.model, faded)
    assert (method == "adaptive") == (elapse is not None)


@given(st.lists(st.integers(-1, 1), min_size=5, max_size=5),
       st.lists(st.integers(-1, 1), min_size=5, max_size=5), st.sampled_from([S1, S2]))
@settings(max_examples=40, deadline=None)
def test_one_rule_for_any_corrections(cameras: list[int], corrected: list[int],
                                      state: int) -> None:
    """For any cameras' labels and corrections: S1 is the step on the merged labels; S2
    decodes as without corrections and learns one update from the corrections alone."""
    cams, fixes = np.array(cameras), np.array(corrected)
    loc, twin = _localiser(), _localiser()
    step = sensing_step(loc, RSS, state=state, action=A1, oracle_states=cams,
                        corrected_states=fixes)
    if state == S1:
        ref = sensing_step(twin, RSS, state=S1, action=A1,
                           oracle_states=np.where(fixes != NO_LABEL, fixes, cams))
        expected = twin.model
    else:
        ref = sensing_step(twin, RSS, state=S2, action=A1, oracle_states=cams)
        expected = (twin.method.update(twin.model, PlayEvidence(RSS, fixes, None))
                    if (fixes != NO_LABEL).any() else twin.model)
    for name in ("predicted", "predicted_rss", "posterior"):
        np.testing.assert_array_equal(getattr(step.outcome, name), getattr(ref.outcome, name))
    assert step.reward == ref.reward
    assert step.outcome.n_corrected_learned == int((fixes != NO_LABEL).sum())
    assert_same_model(loc.model, expected)


@pytest.mark.parametrize("fixes", [np.zeros(4, dtype=np.int64), np.array([0, 1, 2, _, _]),
                                   np.array([0, -2, _, _, _])])
def test_corrections_of_the_wrong_shape_or_location_are_refused(fixes: np.ndarray) -> None:
    with pytest.raises(GreenlocError, match="corrected_states"):
        sensing_step(_localiser(), RSS, state=S2, action=A1, corrected_states=fixes)


@pytest.mark.parametrize(("state", "action"), [(2, 0), (0, -1), (0, 2)])
def test_step_refuses_a_state_or_action_outside_the_mdp(state: int, action: int) -> None:
    with pytest.raises(GreenlocError, match="must be 0"):
        sensing_step(_localiser(), np.zeros((2, 1)), state=state, action=action)


def test_controller_agent_acts_then_learns_as_run_episode_did() -> None:
    settings = ControllerSettings(policy="epsilon-greedy", seed=7)
    controller = settings.make_controller()
    assert isinstance(controller.agent, SarsaAgent)
    twin = SarsaAgent(controller.agent.observation_space, controller.agent.action_space,
                      policy=controller.agent.policy, seed=child_rng(7, AGENT_STREAM))
    a0 = controller.first_action(S1)
    assert a0 == twin.act(S1)
    a1 = controller.next_action(S1, a0, -1.0, a0)
    b1 = twin.act(a0)
    twin.update(S1, a0, -1.0, a0, b1, terminated=False)
    assert a1 == b1
    np.testing.assert_array_equal(controller.agent.q_, twin.q_)


def test_fixed_policy_repeats_its_action() -> None:
    controller = ControllerSettings(policy="always-off").make_controller()
    assert controller.agent is None and controller.fixed_action == A2
    assert controller.first_action(S1) == A2
    assert controller.next_action(S1, A2, 5.0, S2) == A2
    with pytest.raises(GreenlocError, match="exactly one"):
        Controller(None, None)


def test_same_seed_same_decisions_in_every_driver() -> None:
    def decisions(seed: int) -> list[int]:
        controller = ControllerSettings(policy="softmax", seed=seed).make_controller()
        out = [controller.first_action(S1)]
        for _ in range(20):
            out.append(controller.next_action(S1, out[-1], 0.5, out[-1]))
        return out

    assert decisions(3) == decisions(3)
    assert decisions(3) != decisions(4)


# ------------------------------------------------------------------- the parser
def test_defaults_are_epsilon_greedy_and_the_adaptive_update() -> None:
    settings = read_settings()
    assert settings.controller.policy == DEFAULT_POLICY == "epsilon-greedy"
    assert settings.method.name == "adaptive" and not settings.method_given
    assert isinstance(settings.method.build(), AdaptiveUpdate)
    assert settings.fit.weak_model == "train"


def test_paper_method_takes_the_shared_settings() -> None:
    settings = read_settings({"method": "paper", "oracle_weight": 0.5, "label_mode": "hard"})
    method = settings.method.build()
    assert isinstance(method, PaperUpdate) and settings.method_given
    assert method.config.weight == 0.5 and method.label_mode == "hard"


def test_method_table_sets_the_adaptive_update_options() -> None:
    settings = read_settings({}, {"room_prior": 5.0, "guard": True})
    method = settings.method.build()
    assert isinstance(method, AdaptiveUpdate)
    assert method.room_prior == 5.0 and method.guard is True


def test_command_line_overrides_the_table() -> None:
    settings = read_settings({"policy": "greedy", "seed": 3}, None, "d.toml: [controller]",
                             {"policy": "softmax", "seed": None})
    assert settings.controller.policy == "softmax" and settings.controller.seed == 3


@pytest.mark.parametrize(("table", "method", "words"), [
    ({"alpha": 5.0}, None, "d.toml: [controller]: alpha must be in (0, 1], got 5.0"),
    ({"policy": "sometimes"}, None, "unknown policy 'sometimes'"),
    ({"seed": -1}, None, "d.toml: [controller]: seed must be >= 0"),
    ({"colour": "red"}, None, "d.toml: [controller]: unknown key(s) colour; valid keys:"),
    ({"method": "magic"}, None, "method must be one of paper, adaptive, got 'magic'"),
    ({"oracle_weight": 0.5}, None, "oracle_weight does not apply to the 'adaptive' update"),
    ({}, {"room_prior": -1.0}, "d.toml: [method]: room_prior must be positive"),
    ({}, {"bogus": 1}, "d.toml: [method]: unknown option(s) bogus of the 'adaptive'"),
    ({"policies": ["greedy", "softmax"]}, None, "policies must list one policy"),
])
def test_bad_settings_name_the_table(table: dict[str, object], method: dict[str, object] | None,
                                     words: str) -> None:
    with pytest.raises(GreenlocError) as info:
        read_settings(table, method, "d.toml: [controller]")
    assert words in str(info.value)


def test_old_weak_sensor_key_names_are_read() -> None:
    settings = read_settings({"pir_model": "symmetric", "pir_hit_prob": 0.6})
    assert settings.fit.weak_model == "symmetric" and settings.fit.weak_hit_prob == 0.6
    with pytest.raises(GreenlocError, match="give weak_model or its old name pir_model"):
        read_settings({"pir_model": "none", "weak_model": "train"})


def test_validation_config_reads_the_old_names_too() -> None:
    from greenloc.experiments.config import ValidationConfig, build_config

    config = build_config(ValidationConfig, {"pir_model": "none"}, {}, "f.toml")
    assert config.fit.weak_model == "none"


@pytest.mark.parametrize(("method", "words"), [
    ({"room_prior": "big"}, "d.toml: [method]: room_prior must be a number, got 'big'"),
    ({"guard": 1}, "d.toml: [method]: guard must be true or false, got 1"),
    ({"new_ap_rooms": True}, "d.toml: [method]: new_ap_rooms must be a number, got True"),
])
def test_method_options_of_the_wrong_type_are_one_line(method: dict[str, object],
                                                        words: str) -> None:
    with pytest.raises(GreenlocError) as info:
        read_settings({}, method, "d.toml: [controller]")
    assert str(info.value) == words


_ADAPTIVE_OPTIONS = ("em_iterations, forget, forget_every, gate, gate_forget, guard, "
                     "guard_tolerance, hear_room_prior, new_ap_prior, new_ap_readings, "
                     "new_ap_rooms, offset_min_dbm, offset_prior, play_mass_cap, room_prior, "
                     "transition_prior, weak_weight")


@pytest.mark.parametrize(("table", "method", "words"), [
    ({}, {"colour": 1, "reference": 2},
     "d.toml: [method]: unknown option(s) colour, reference of the 'adaptive' update "
     f"method; valid options: {_ADAPTIVE_OPTIONS}"),
    ({"method": "paper"}, {"room_prior": 1.0},
     "d.toml: [method]: unknown option(s) room_prior of the 'paper' update method; valid "
     "options: emission_pseudocounts, hear_pseudocounts, keep_zero_transitions, "
     "label_mode, min_mass, transition_pseudocounts, update_transitions, var_floor_db2, "
     "weight"),
    ({}, {"room_prior": 0}, "d.toml: [method]: room_prior must be positive and finite, "
     "got 0"),
    ({}, {"play_mass_cap": -math.inf},
     "d.toml: [method]: play_mass_cap must be positive (or inf), got -inf"),
    ({}, {"new_ap_rooms": 2.5}, "d.toml: [method]: new_ap_rooms must be an integer >= 1, "
     "got 2.5"),
    ({}, {"forget_every": 3}, "d.toml: [method]: forget_every must be a str, got 3"),
    ({}, {"gate_forget": 2}, "d.toml: [method]: gate_forget must be in [0, 1], got 2"),
    ({"method": "paper"}, {"weight": 1.5},
     "d.toml: [method]: oracle weight must be in [0, 1], got 1.5"),
    ({"method": "paper"}, {"label_mode": "fuzzy"},
     "d.toml: [method]: label_mode must be 'hard' or 'soft', got 'fuzzy'"),
    ({"method": "paper"}, {"keep_zero_transitions": "no"},
     "d.toml: [method]: keep_zero_transitions must be true or false, got 'no'"),
    ({"method": "paper"}, {"hear_pseudocounts": -1.0},
     "d.toml: [method]: hear_pseudocounts must be >= 0 (inf: hearing kept), got -1.0"),
])
def test_the_method_table_is_read_by_the_settings_layer(
        table: dict[str, object], method: dict[str, object], words: str) -> None:
    with pytest.raises(GreenlocError) as info:
        read_settings(table, method, "d.toml: [controller]")
    assert str(info.value) == words


def test_the_method_table_keeps_its_values_as_written_and_builds_typed_options() -> None:
    settings = read_settings({}, {"room_prior": 10, "play_mass_cap": math.inf, "forget": 1})
    assert settings.method.options == {"room_prior": 10, "play_mass_cap": math.inf,
                                       "forget": 1}  # what config.toml records
    method = settings.method.build()
    assert isinstance(method, AdaptiveUpdate)
    assert method.room_prior == 10.0 and isinstance(method.room_prior, float)
    paper = read_settings({"method": "paper", "oracle_weight": 0.3}, {"weight": 0.6})
    built = paper.method.build()
    assert isinstance(built, PaperUpdate) and built.config.weight == 0.6  # [method] wins


def test_study_method_options_are_checked_by_the_same_reading() -> None:
    with pytest.raises(GreenlocError) as info:
        check_method("paper", {"hear_pseudocounts": -3}, "method_options")
    assert str(info.value) == ("method_options: hear_pseudocounts must be >= 0 (inf: "
                               "hearing kept), got -3")
    check_method("adaptive", {"play_mass_cap": math.inf, "em_iterations": 1}, "method_options")


def test_a_command_line_setting_is_named_as_the_command_line_s() -> None:
    with pytest.raises(GreenlocError, match=r"^command line: unknown policy 'sometimes'"):
        read_settings({"policy": "greedy"}, None, "d.toml: [controller]",
                      {"policy": "sometimes"})
    with pytest.raises(GreenlocError, match=r"^d.toml: \[controller\]: unknown policy 'x'"):
        read_settings({"policy": "x"}, None, "d.toml: [controller]")
    with pytest.raises(GreenlocError, match=r"^command line: oracle_weight does not apply"):
        read_settings({}, None, "d.toml: [controller]", {"oracle_weight": 0.5})


def test_the_emission_family_is_a_fit_setting_of_a_deployment() -> None:
    assert read_settings().fit.missing == "hear"
    settings = read_settings({"missing": "ignore", "hear_prior": 5.0})
    assert settings.fit.missing == "ignore" and settings.fit.hear_prior == 5.0
    with pytest.raises(GreenlocError, match=r"missing must be one of ignore, hear"):
        read_settings({"missing": "maybe"}, None, "d.toml: [controller]")


# --------------------------------------------------------------------------- duty cycles


@pytest.mark.parametrize(("on", "every"), [(1, 4), (3, 7), (0, 5), (5, 5), (2, 9)])
def test_a_duty_cycle_holds_m_of_every_n_consecutive_plays(on: int, every: int) -> None:
    for offset in range(every):
        timer = DutyCycle(on, every, offset)
        modes = [timer.mode_of(t) for t in range(1, 4 * every + 1)]
        for start in range(len(modes) - every + 1):
            assert modes[start:start + every].count(A1) == on
        plays_on = [t for t, m in enumerate(modes) if m == A1]
        gaps = np.diff(plays_on)
        if len(gaps):  # evenly spread: gaps of floor(n / m) or ceil(n / m)
            assert set(gaps) <= {every // on, -(-every // on)}
    one_in_four = [DutyCycle(1, 4, 0).mode_of(t) for t in range(1, 9)]
    assert one_in_four == [A2, A2, A2, A1, A2, A2, A2, A1]
    assert DutyCycle(3, 12).share == 0.25


@pytest.mark.parametrize(("on", "every", "offset"), [(2, 1, 0), (-1, 3, 0), (1, 0, 0),
                                                     (1, 3, 3), (1, 3, -1)])
def test_a_duty_cycle_outside_its_range_is_refused(on: int, every: int, offset: int) -> None:
    with pytest.raises(GreenlocError, match="duty cycle"):
        DutyCycle(on, every, offset)
    with pytest.raises(GreenlocError, match="plays 1, 2"):
        DutyCycle(1, 2).mode_of(0)


def test_the_timer_controller_acts_on_the_play_count_never_on_the_reward() -> None:
    controller = duty_cycle_controller(3, 12, seed=5)  # one play in 4
    timer = controller.timer
    assert timer is not None and (timer.on_plays, timer.every_plays) == (1, 4)
    assert timer.offset == int(child_rng(5, AGENT_STREAM).integers(4))  # the seeded phase
    offsets = {duty_cycle_controller(1, 4, seed=s).timer.offset for s in range(40)}
    assert offsets == {0, 1, 2, 3}
    with pytest.raises(GreenlocError, match="first_action"):
        controller.next_action(S1, A2, 0.0, A2)
    actions = [controller.first_action(S1)]
    for reward in (5.0, -5.0, 1.0, 0.0, 2.0, -1.0, 3.0):
        actions.append(controller.next_action(S1, actions[-1], reward, actions[-1]))
    assert actions == [timer.mode_of(t) for t in range(1, 9)]
    assert controller.first_action(S2) == timer.mode_of(1)  # a new episode starts over
    with pytest.raises(GreenlocError, match="exactly one"):
        Controller(None, 0, timer=DutyCycle(1, 2))


@given(every=st.integers(1, 40), data=st.data())
@settings(max_examples=200, deadline=None)
def test_any_window_of_a_duty_cycle_holds_its_share(every: int, data: st.DataObject) -> None:
    on = data.draw(st.integers(0, every))
    timer = DutyCycle(on, every, data.draw(st.integers(0, every - 1)))
    start = data.draw(st.integers(1, 500))
    modes = [timer.mode_of(t) for t in range(start, start + every)]
    assert modes.count(A1) == on
    # a longer window holds the share to within one play
    more = data.draw(st.integers(1, 3 * every))
    count = [timer.mode_of(t) for t in range(start, start + more)].count(A1)
    assert abs(count - more * on / every) < 1.0 + 1e-12
