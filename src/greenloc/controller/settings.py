"""The settings of one deployment's localiser: the one parser of ``[controller]`` and
``[method]``, shared by ``greenloc fit``, ``greenloc run`` and ``greenloc serve``.

``[controller]`` holds the controller (``policy``, ``seed``, ``agent``, ``alpha``,
``gamma``, ``epsilon``, ``tau``), the update method and the settings it shares
with the studies (``method``, ``oracle_weight``, ``label_mode``, ``min_mass``,
``emission_pseudocounts``) and the fit of the starting model (``min_std_db``,
``smoothing``, ``weak_model``, ``weak_hit_prob``; ``pir_model`` and
``pir_hit_prob`` are accepted as their old names; ``missing``, the emission family:
``"hear"``, a missing reading as evidence, or ``"ignore"``, and ``hear_prior``).
``[method]`` holds the update method's own options (for ``method = "adaptive"``: ``room_prior``,
``play_mass_cap``, ...), the keys of the method's settings model
(:class:`~greenloc.reestimate.adaptive_settings.AdaptiveSettings`, the paper's
:class:`~greenloc.reestimate.PaperUpdate`), read by the same layer and passed to
:func:`~greenloc.reestimate.make_update_method`.
Every key is declared once, on the model that owns it (:class:`ControllerTable` holds
the controller's :class:`~greenloc.controller.ControllerSettings`, :class:`MethodKeys` and
the fit's :class:`~greenloc.localiser.FitSettings`), the same keys ``greenloc validate``
reads its config with (:mod:`greenloc.settings`). The defaults are those of the SPHERE
validation (the update method chosen by cross-validation there) and the paper's
recommended policy, epsilon-greedy.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any

from greenloc.controller.policy import ControllerSettings
from greenloc.errors import GreenlocError
from greenloc.localiser import FitSettings, ModelFolder
from greenloc.reestimate import (
    LABEL_MODES,
    UPDATE_METHODS,
    AdaptiveUpdate,
    ReestimationConfig,
    UpdateMethod,
    make_update_method,
    method_options,
)
from greenloc.settings import (
    Composed,
    Interval,
    Key,
    NamesOf,
    OneOf,
    flat_keys,
    flat_values,
    read,
    settings,
)


@settings
class MethodKeys:
    """The update method's name and the settings methods share with the studies (the
    defaults are those of the SPHERE validation)."""

    method: Annotated[str, Key(str, NamesOf(UPDATE_METHODS), "update method: adaptive, the "
                               "MAP adaptation (docs/adaptation.md), or paper, the weighted "
                               "update (oracle_weight, label_mode, min_mass and "
                               "emission_pseudocounts apply to it only)")] = AdaptiveUpdate.name
    oracle_weight: Annotated[float, Key(float, Interval(0.0, 1.0), "re-estimation weight "
                                        "of the oracle samples")] = ReestimationConfig.weight
    label_mode: Annotated[str, Key(str, OneOf(LABEL_MODES), "what the update learns from: "
                                   "hard, the hard oracles' labels; soft, the fused "
                                   "posterior with the weak sensors")] = "soft"
    min_mass: Annotated[float, Key(float, Interval(0.0, 1e6, low_open=True),
                                   "responsibility a (room, AP) pair needs to be "
                                   "updated")] = 1.0
    emission_pseudocounts: Annotated[float, Key(float, Interval(0.0, 1e9), "readings the "
                                                "old Gaussian is worth (kappa_e)")] = 300.0


@settings
class ControllerTable:
    """Every key of a deployment's ``[controller]``: the controller, the update method's
    shared settings and the fit of the starting model, in that order."""

    controller: Annotated[ControllerSettings, Composed()] = ControllerSettings()
    shared: Annotated[MethodKeys, Composed()] = MethodKeys()
    fit: Annotated[FitSettings, Composed()] = FitSettings()


CONTROLLER_RANGES: dict[str, Key] = flat_keys(ControllerSettings)
"""The controller's keys."""
METHOD_RANGES: dict[str, Key] = flat_keys(MethodKeys)
"""The update method's name and the settings methods share with the studies."""
FIT_RANGES: dict[str, Key] = flat_keys(FitSettings)
"""The fit of the starting model (``weak_*``: the weak sensors' evidence model)."""
SETTINGS_RANGES: dict[str, Key] = flat_keys(ControllerTable)
"""Every key of ``[controller]``."""
KEY_ALIASES: dict[str, str] = {"pir_model": "weak_model", "pir_hit_prob": "weak_hit_prob"}
"""Old names of keys, still read (a configuration written before sensor kinds were
generic)."""


@dataclass(frozen=True)
class MethodSettings:
    """An update method by name with its options."""

    name: str = AdaptiveUpdate.name
    options: Mapping[str, Any] = field(default_factory=dict)

    def build(self) -> UpdateMethod:
        """A fresh method (:func:`~greenloc.reestimate.make_update_method`)."""
        return make_update_method(self.name, **dict(self.options))


@dataclass(frozen=True)
class Settings:
    """What ``[controller]`` and ``[method]`` (and the command line) ask for.

    ``method_given`` is True when any of them named the update method or one of its
    settings (a model folder's own method is then replaced).
    """

    controller: ControllerSettings = field(default_factory=ControllerSettings)
    method: MethodSettings = field(default_factory=MethodSettings)
    fit: FitSettings = field(default_factory=FitSettings)
    method_given: bool = False
    values: Mapping[str, Any] = field(default_factory=dict)
    """Every ``[controller]`` setting in effect, by key (for ``config.toml``)."""


def read_settings(controller_table: Mapping[str, Any] | None = None,
                  method_table: Mapping[str, Any] | None = None, origin: str = "[controller]",
                  overrides: Mapping[str, Any] | None = None) -> Settings:
    """Check a deployment's ``[controller]`` and ``[method]`` tables (then the command
    line's ``overrides``, None values ignored) and build the settings.

    ``origin`` names where the tables come from in messages (``<file>: [controller]``).
    """
    table = dict(controller_table or {})
    if "policies" in table:  # the studies' list form: one policy for one deployment
        policies = table.pop("policies")
        if not isinstance(policies, list) or len(policies) != 1:
            raise GreenlocError(f"{origin}: policies must list one policy for a deployment, "
                                f"got {policies!r}; write policy = \"...\"")
        table.setdefault("policy", policies[0])
    cli = {k: v for k, v in (overrides or {}).items() if v is not None}
    read_table, given = read(ControllerTable, [(table, origin), (cli, "command line")],
                             aliases=KEY_ALIASES)
    effective = flat_values(read_table)
    name = effective["method"]
    takes = UPDATE_METHODS[name].config_keys
    unused = [k for k in given if k in METHOD_RANGES and k != "method" and k not in takes]
    if unused:
        verb = "does" if len(unused) == 1 else "do"
        raise GreenlocError(f"{given[unused[0]]}: {', '.join(unused)} {verb} not apply to the "
                            f"{name!r} update method (set its own options in [method])")
    own = dict(method_table or {})
    method = MethodSettings(name, {**method_options(name, effective), **own})
    _check_method(method, set(own), origin.replace("[controller]", "[method]"))
    method_given = bool(own) or any(k in METHOD_RANGES for k in given)
    return Settings(read_table.controller, method, read_table.fit, method_given, effective)


def start_from(folder: ModelFolder, settings: Settings, controller_table: Mapping[str, Any],
               origin: str, model_dir: str | os.PathLike[str]) -> ModelFolder:
    """A loaded model folder as the settings ask: its update method replaced by the
    settings' when they name one; a fit setting that ``controller_table`` sets to another
    value than the model was fitted with is refused (it cannot change a fitted model).

    The one rule of ``run --model`` and ``serve`` (``origin`` names the table in
    messages, ``model_dir`` the folder)."""
    fitted = folder.info.get("settings")
    if isinstance(fitted, Mapping):
        given = {KEY_ALIASES.get(k, k) for k in controller_table}
        for key in FIT_RANGES:
            if key in given and key in fitted and fitted[key] != settings.values[key]:
                raise GreenlocError(
                    f"{origin}: {key} = {settings.values[key]!r}, but the model in "
                    f"{model_dir} was fitted with {key} = {fitted[key]!r}; a fit setting "
                    "cannot change a fitted model: fit it again, or remove the key")
    if settings.method_given:
        folder.localiser.method = settings.method.build()
    return folder


def check_method(name: str, options: Mapping[str, Any], origin: str) -> None:
    """Refuse, naming ``origin``, options that method ``name`` does not take or a value
    it refuses."""
    _check_method(MethodSettings(name, dict(options)), set(options), origin)


def _check_method(method: MethodSettings, own: set[str], origin: str) -> None:
    """Refuse an option the method does not take, naming those it takes; then read the
    options with the method's settings model (:func:`~greenloc.settings.read`: a value
    of the wrong type or out of range refused naming ``origin``). A method registered
    without a settings model has each option checked against the type of its default
    and is built once instead, so that a bad option fails before anything runs."""
    model = UPDATE_METHODS[method.name].settings
    defaults = flat_keys(model) if model is not None else \
        make_update_method(method.name).options()
    unknown = sorted(own - set(defaults))
    if unknown:
        raise GreenlocError(f"{origin}: unknown option(s) {', '.join(unknown)} of the "
                            f"{method.name!r} update method; valid options: "
                            f"{', '.join(sorted(defaults))}")
    if model is not None:
        read(model, [(method.options, origin)], parse=False)
        return
    for key in sorted(own):
        _check_option_type(key, method.options[key], defaults[key], origin)
    try:
        method.build()
    except GreenlocError as exc:
        raise GreenlocError(f"{origin}: {exc}") from None


def _check_option_type(key: str, value: Any, default: Any, origin: str) -> None:
    """An option of a method without a settings model, of the type of its default:
    true/false for a flag, a number for a number (or none), text for text."""
    if isinstance(default, bool):
        ok, what = isinstance(value, bool), "true or false"
    elif isinstance(default, int | float) or default is None:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        what = "a number"
    else:
        ok, what = isinstance(value, type(default)), f"a {type(default).__name__}"
    if not ok:
        raise GreenlocError(f"{origin}: {key} must be {what}, got {value!r}")
