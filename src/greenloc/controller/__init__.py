"""The controller: the sensing MDP, who decides the next mode, one Algorithm-1 step,
and the settings of a deployment's controller and update method."""

from greenloc.controller.mdp import (
    A1,
    A2,
    MODE_NAMES,
    S1,
    S2,
    base_reward,
    boost,
    mode_space,
)
from greenloc.controller.policy import (
    DEFAULT_POLICY,
    FIXED_POLICIES,
    LEARNING_POLICIES,
    POLICIES,
    Controller,
    ControllerSettings,
    KnownPolicy,
    check_policy,
)
from greenloc.controller.settings import (
    CONTROLLER_RANGES,
    FIT_RANGES,
    KEY_ALIASES,
    METHOD_RANGES,
    SETTINGS_RANGES,
    ControllerTable,
    MethodKeys,
    MethodSettings,
    Settings,
    check_method,
    read_settings,
    start_from,
)
from greenloc.controller.step import SensingStep, sensing_step
from greenloc.controller.warmup import warm_up

__all__ = ["A1", "A2", "CONTROLLER_RANGES", "DEFAULT_POLICY", "FIT_RANGES", "FIXED_POLICIES",
           "KEY_ALIASES", "LEARNING_POLICIES", "METHOD_RANGES", "MODE_NAMES", "POLICIES", "S1",
           "S2", "SETTINGS_RANGES", "Controller", "ControllerSettings", "ControllerTable",
           "KnownPolicy", "MethodKeys", "MethodSettings",
           "SensingStep", "Settings", "base_reward", "boost", "check_method", "check_policy",
           "mode_space",
           "read_settings", "sensing_step", "start_from", "warm_up"]
