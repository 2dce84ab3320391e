"""The update methods by name: the only way to build one.

A method is registered with the function that builds it from flat options
(plain data: what its :meth:`~greenloc.reestimate.evidence.UpdateMethod.options`
returns), the settings it takes from a study's config or a deployment's
``[controller]`` table (``config_keys``: setting name -> option name) and the
settings model of its options (``settings``: a :func:`~greenloc.settings.settings`
model whose keys are the options, read from a deployment's ``[method]`` table by the
settings layer). The localiser's
state file, the studies and every driver build methods here, so a method
registered here is picked up by all of them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from greenloc.errors import GreenlocError
from greenloc.reestimate.adaptive import AdaptiveUpdate
from greenloc.reestimate.adaptive_settings import AdaptiveSettings
from greenloc.reestimate.evidence import UpdateMethod
from greenloc.reestimate.paper import PaperUpdate


@dataclass(frozen=True)
class MethodEntry:
    """How a registered method is built."""

    build: Callable[..., UpdateMethod]
    config_keys: Mapping[str, str] = field(default_factory=dict)
    settings: type | None = None
    """The settings model of its options (None: the method declares none, and only
    building it checks them)."""


UPDATE_METHODS: dict[str, MethodEntry] = {}
"""Registered update methods by name."""


def register_update_method(name: str, build: Callable[..., UpdateMethod], *,
                           config_keys: Mapping[str, str] | None = None,
                           settings: type | None = None) -> None:
    """Register ``build`` (flat options -> method) under ``name``.

    ``config_keys`` maps the shared settings the method takes (``oracle_weight``,
    ``label_mode``, ...) to its option names; ``settings`` is the settings model whose
    keys are its options (``build`` itself when it is one).
    """
    if not name or not isinstance(name, str):
        raise GreenlocError(f"an update method needs a name, got {name!r}")
    if settings is None and getattr(build, "__greenloc_settings__", False):
        settings = build  # type: ignore[assignment]
    UPDATE_METHODS[name] = MethodEntry(build, dict(config_keys or {}), settings)


def _entry(name: str) -> MethodEntry:
    try:
        return UPDATE_METHODS[name]
    except KeyError:
        raise GreenlocError(
            f"unknown update method {name!r}; choose one of {', '.join(UPDATE_METHODS)}"
        ) from None


def make_update_method(name: str, **options: Any) -> UpdateMethod:
    """The update method ``name`` built with ``options``; an unknown name is refused."""
    entry = _entry(name)
    try:
        return entry.build(**options)
    except TypeError as exc:
        raise GreenlocError(f"update method {name!r}: {exc}") from None


def method_options(name: str, settings: Mapping[str, Any]) -> dict[str, Any]:
    """The options method ``name`` takes from shared ``settings`` (a config's fields),
    renamed to its own option names; settings it does not take are left out."""
    return {option: settings[key] for key, option in _entry(name).config_keys.items()
            if key in settings}


register_update_method(PaperUpdate.name, PaperUpdate.from_options,
                       config_keys={"label_mode": "label_mode", "oracle_weight": "weight",
                                    "min_mass": "min_mass",
                                    "emission_pseudocounts": "emission_pseudocounts"},
                       settings=PaperUpdate)
register_update_method(AdaptiveUpdate.name, AdaptiveUpdate.from_options,
                       settings=AdaptiveSettings)
