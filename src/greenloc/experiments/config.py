"""Configurations of the studies: defaults, ranges, validation, TOML in and out.

Every key of the three configs (:class:`ControllerConfig`,
:class:`SimulationConfig`, :class:`ValidationConfig`) has its type and range in
one table, :data:`RANGES`; constructing a config checks every field against it,
then the checks between fields and the size of the work (:data:`MAX_RECORDS`,
:data:`MAX_PLAY_VALUES`, :data:`MAX_CALIBRATION_VALUES`). A value out of range,
a repeated list item or a study too big to hold raises
:class:`~greenloc.errors.GreenlocError` before anything is computed or written.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import tomli_w

from greenloc.controller import (
    CONTROLLER_RANGES,
    FIT_RANGES,
    KEY_ALIASES,
    LEARNING_POLICIES,
    METHOD_RANGES,
    POLICIES,
    ControllerSettings,
    check_method,
)
from greenloc.errors import GreenlocError
from greenloc.home.deployment import TIMING_RANGES
from greenloc.home.deployment import play_windows as play_windows_of
from greenloc.localiser import FitSettings
from greenloc.ranges import Flag, Interval, Key, Name, OneOf, Options, shown
from greenloc.ranges import coerce as coerce_keys
from greenloc.reestimate import (
    AdaptiveUpdate,
    PaperUpdate,
    ReestimationConfig,
    UpdateMethod,
    make_update_method,
    method_options,
)
from greenloc.sim.radio import SENSITIVITY_RANGE_DBM

__all__ = ["MAX_CALIBRATION_VALUES", "MAX_PLAY_VALUES", "MAX_RECORDS", "OPTION_RANGES",
           "RANGES", "ControllerConfig", "Flag", "Interval", "Key", "Name",
           "OneOf", "SimulationConfig", "ValidationConfig", "build_config", "check_value",
           "coerce", "read_section", "read_toml", "to_toml"]

RANGES: dict[str, Key] = {
    # ControllerConfig: both studies and greenloc fit / run (the controller's own keys)
    "policies": Key(str, OneOf(POLICIES), many=True),
    **{k: v for k, v in CONTROLLER_RANGES.items() if k != "policy"},
    **METHOD_RANGES,
    "method_options": Key(dict, Options("the update method's own options")),
    # SimulationConfig
    "aps": Key(int, Interval(1, 64), many=True),
    "cells": Key(int, Interval(1, 2000), many=True),
    "coverage": Key(float, Interval(0.0, 1.0, low_open=True), many=True),
    "layouts": Key(int, Interval(1, 10_000)),
    "plays": Key(int, Interval(1, 10**6)),
    "steps": Key(int, Interval(1, 10**6)),
    "snr_db": Key(float, Interval(-50.0, 100.0)),
    "calibration_draws": Key(int, Interval(2, 10_000)),
    "sensitivity_dbm": Key(float, Interval(*SENSITIVITY_RANGE_DBM)),
    # ValidationConfig
    "scenario": Key(str, Name(32)),
    "runs": Key(int, Interval(1, 10**5)),
    "train_count": Key(int, Interval(1, 1000)),
    "train_sequences": Key(str, Name(64, "."), many=True, min_items=0),
    "test_sequences": Key(str, Name(64, "."), many=True, min_items=0),
    "play_seconds": TIMING_RANGES["play_seconds"],
    "window_seconds": TIMING_RANGES["window_seconds"],
    "trust_cameras": Key(bool, Flag()),
    "annotator": Key(int, Interval(0, 99)),
    "duty_cycles": Key(bool, Flag()),
    **FIT_RANGES,
}
"""Type and range of every config key (the fields of the three config classes).
A key of :data:`OPTIONAL_KEYS` may also be None (absent from the file: off).

``play_seconds`` must moreover be at least ``window_seconds``, and no sequence
may be both a training and a test sequence."""

OPTIONAL_KEYS = frozenset({"sensitivity_dbm"})
"""Keys whose value may be None: left out of a config file, the setting is off."""

OPTION_RANGES: dict[str, Key] = {
    "workers": Key(int, Interval(1, 256)),
    "min_windows": Key(int, Interval(1, 10**6)),
    "min_share": Key(float, Interval(0.0, 1.0, low_open=True)),
}
"""Ranges of the command-line options that are not config keys (``--workers``;
``--min-windows`` and ``--min-share`` of ``greenloc sphere-audit``)."""

MAX_RECORDS = 3_000_000
"""The most play records one study may produce: they are gathered and reported
in one process, at about 1 KB of memory each."""
MAX_PLAY_VALUES = 10**7
"""The most ``steps x (cells + aps)`` of a simulated play (the largest
configuration of the grid): about 50 bytes each in a worker's memory."""
MAX_CALIBRATION_VALUES = 10**7
"""The most ``cells x aps x calibration_draws`` of a simulated calibration sample
(the largest configuration of the grid), at 8 bytes each, a few copies."""


def check_value(name: str, value: Any) -> Any:
    """``value`` checked against the range of config key or option ``name``.

    Returns the value in its type (a tuple for a list, a float for a real
    number); raises :class:`GreenlocError` naming the key and its range.
    """
    key = RANGES.get(name) or OPTION_RANGES.get(name)
    if key is None:
        raise GreenlocError(f"no range is defined for {name!r}")
    return key.check(name, value)


def check_record_count(count: int, breakdown: str, advice: str) -> None:
    """Refuse a study that would produce more than :data:`MAX_RECORDS` records.

    ``breakdown`` says how ``count`` comes about, ``advice`` what to reduce.
    """
    if count > MAX_RECORDS:
        raise GreenlocError(
            f"the study would record {count:,} plays ({breakdown}), more than the limit of "
            f"{MAX_RECORDS:,} for one study (each takes about 1 KB of memory when the records "
            f"are gathered and reported); {advice}")


def _check_fields(config: Any) -> None:
    """Check (and normalise: tuples, floats) every field of a config dataclass."""
    for f in fields(config):
        value = getattr(config, f.name)
        if value is None and f.name in OPTIONAL_KEYS:
            continue
        object.__setattr__(config, f.name, RANGES[f.name].check(f.name, value))


# ----------------------------------------------------------------------------- configs


@dataclass(frozen=True)
class ControllerConfig:
    """The controller and the re-estimation weight: the part both studies share.

    Every default is the paper's, taken from the component that owns it (the
    controller's settings, the update); every range is in :data:`RANGES`.
    """

    policies: tuple[str, ...] = LEARNING_POLICIES
    seed: int = ControllerSettings.seed
    agent: str = ControllerSettings.agent
    alpha: float = ControllerSettings.alpha
    gamma: float = ControllerSettings.gamma
    epsilon: float = ControllerSettings.epsilon
    tau: float = ControllerSettings.tau
    oracle_weight: float = ReestimationConfig.weight
    label_mode: str = "hard"
    method: str = PaperUpdate.name
    method_options: dict[str, Any] = field(default_factory=dict, hash=False)
    """The update method's own options (``[validation.method_options]``, say)."""

    def __post_init__(self) -> None:
        _check_fields(self)
        check_method(self.method, self.method_options, "method_options")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for the tuples), as written to TOML; an optional key that is
        off (None) is left out, as TOML has no null."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()
                if not (v is None and k in OPTIONAL_KEYS)}

    def update_method(self) -> UpdateMethod:
        """The update method the localiser learns with, built by the registry
        (:func:`~greenloc.reestimate.make_update_method`) from the settings it takes
        (``"paper"``: ``oracle_weight``, ``label_mode`` and, in the validation,
        ``min_mass`` and ``emission_pseudocounts``; ``"adaptive"``: its own defaults,
        ``docs/adaptation.md``)."""
        shared = method_options(self.method, asdict(self))
        return make_update_method(self.method, **{**shared, **self.method_options})

    def controller_settings(self, policy: str) -> ControllerSettings:
        """The controller of one policy of the study."""
        return ControllerSettings(policy=policy, seed=self.seed, agent=self.agent,
                                  alpha=self.alpha, gamma=self.gamma, epsilon=self.epsilon,
                                  tau=self.tau)


@dataclass(frozen=True)
class SimulationConfig(ControllerConfig):
    """The simulation study (paper section 4): the grid, the run length, the method.

    Every field is a key of the TOML config file and a command-line option of
    ``greenloc simulate`` (``aps`` is ``--aps 5,6,7,8`` and so on). Besides the
    ranges of :data:`RANGES`, the study's size is bounded: :attr:`n_records` by
    :data:`MAX_RECORDS`, a play by :data:`MAX_PLAY_VALUES`, a calibration sample by
    :data:`MAX_CALIBRATION_VALUES`.
    """

    aps: tuple[int, ...] = (5, 6, 7, 8)
    cells: tuple[int, ...] = (10, 20, 30)
    coverage: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    layouts: int = 20
    plays: int = 100
    steps: int = 100
    snr_db: float = 3.0
    calibration_draws: int = 10
    sensitivity_dbm: float | None = None
    """The receiver sensitivity (dBm): readings below it are lost; None (the paper's)
    loses none (``docs/simulation.md``)."""
    missing: str = "ignore"
    """The simulated models' emission family (``"hear"`` needs ``sensitivity_dbm``)."""
    hear_prior: float = 2.0
    """The simulation's own (as its 0.5 dB floor): the SPHERE fit's defaults were chosen
    on SPHERE recordings, not on simulated homes."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.missing != "ignore" and self.sensitivity_dbm is None:
            raise GreenlocError(
                f"missing = {self.missing!r} needs sensitivity_dbm (a receiver sensitivity): "
                "without one the simulation loses no reading, so there is nothing to hear")
        check_record_count(
            self.n_records,
            f"layouts {self.layouts} x aps {len(self.aps)} x cells {len(self.cells)} x "
            f"coverage {len(self.coverage)} x policies {len(self.policies)} x plays "
            f"{self.plays}",
            "reduce layouts or plays, or split the grid into several studies, each with its "
            "own --out folder")
        cells, aps = max(self.cells), max(self.aps)
        play = self.steps * (cells + aps)
        if play > MAX_PLAY_VALUES:
            raise GreenlocError(
                f"a play of {self.steps} steps on {cells} cells and {aps} APs holds "
                f"steps x (cells + aps) = {play:,} values per array, more than the limit of "
                f"{MAX_PLAY_VALUES:,} (about 50 bytes each in memory); use fewer steps or "
                "smaller layouts")
        calibration = cells * aps * self.calibration_draws
        if calibration > MAX_CALIBRATION_VALUES:
            raise GreenlocError(
                f"a calibration sample of {cells} cells x {aps} APs x "
                f"{self.calibration_draws} draws holds {calibration:,} values, more than the "
                f"limit of {MAX_CALIBRATION_VALUES:,}; use fewer calibration_draws")

    @property
    def n_records(self) -> int:
        """Play records the study produces (one per layout, grid point, policy and play)."""
        return (self.layouts * len(self.aps) * len(self.cells) * len(self.coverage)
                * len(self.policies) * self.plays)


@dataclass(frozen=True)
class ValidationConfig(ControllerConfig):
    """The SPHERE validation (paper section 5): the protocol and the method.

    Every field is a key of the ``[validation]`` table of the TOML config file and a
    command-line option of ``greenloc validate`` (``train_sequences`` is
    ``--train-sequences 00001,00002,00003`` and so on). See ``docs/validation.md``.
    """

    scenario: str = "A"
    runs: int = 100
    train_count: int = 3
    train_sequences: tuple[str, ...] = ()
    test_sequences: tuple[str, ...] = ()
    play_seconds: float = 60.0
    window_seconds: float = 1.0
    label_mode: str = "soft"
    method: str = AdaptiveUpdate.name
    min_mass: float = 1.0
    emission_pseudocounts: float = 300.0
    weak_model: str = "train"
    weak_hit_prob: float = 0.8
    trust_cameras: bool = False
    annotator: int = 0
    min_std_db: float = FitSettings.min_std_db
    smoothing: float = FitSettings.smoothing
    missing: str = FitSettings.missing
    hear_prior: float = FitSettings.hear_prior
    std_prior: float = FitSettings.std_prior
    duty_cycles: bool = True
    """The controller's peers beside the policies: each learning policy's duty cycle at
    the energy it used in the same run, and always-on and always-off."""

    def __post_init__(self) -> None:
        super().__post_init__()
        both = sorted(set(self.train_sequences) & set(self.test_sequences))
        if both:
            raise GreenlocError(
                f"sequences {both} are both training and test sequences; a test sequence "
                "must never be used for training")
        if not self.play_seconds >= self.window_seconds:
            raise GreenlocError(
                f"play_seconds ({self.play_seconds}) must be at least one window "
                f"({self.window_seconds} s)")
        play_windows_of(self.play_seconds, self.window_seconds)

    def fit_settings(self) -> FitSettings:
        """How the Control model and the weak sensors' table are fitted."""
        return FitSettings(min_std_db=self.min_std_db, smoothing=self.smoothing,
                           weak_model=self.weak_model, weak_hit_prob=self.weak_hit_prob,
                           missing=self.missing, hear_prior=self.hear_prior,
                           std_prior=self.std_prior)

    @property
    def play_windows(self) -> int:
        """Windows per play: ``play_seconds / window_seconds``, a whole number (the one
        play-length rule of :func:`greenloc.home.deployment.play_windows`)."""
        return play_windows_of(self.play_seconds, self.window_seconds)


# ----------------------------------------------------------------------------- TOML


def coerce(cls: type, values: dict[str, Any], origin: str) -> dict[str, Any]:
    """Check keys against the dataclass ``cls`` and convert values to the keys' types
    (:func:`greenloc.ranges.coerce` over :data:`RANGES`)."""
    return coerce_keys(RANGES, values, origin, known=[f.name for f in fields(cls)],
                       aliases=KEY_ALIASES)


MAX_CONFIG_BYTES = 1 << 20
"""The largest config file read (1 MiB): anything longer is not a config file."""


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML config file into a dict, with a clear error for a bad file
    (missing, a folder, unreadable, not UTF-8 text, longer than
    :data:`MAX_CONFIG_BYTES`, not TOML)."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_CONFIG_BYTES + 1)
        if len(data) > MAX_CONFIG_BYTES:
            raise GreenlocError(f"{p}: longer than {MAX_CONFIG_BYTES:,} bytes, not a config "
                                "file")
        return tomllib.loads(data.decode("utf-8"))
    except FileNotFoundError:
        raise GreenlocError(f"{p}: config file not found") from None
    except IsADirectoryError:
        raise GreenlocError(f"{p}: is a folder, not a config file") from None
    except OSError as exc:
        raise GreenlocError(f"{p}: cannot read the config file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise GreenlocError(f"{p}: not a text file (a TOML config file is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise GreenlocError(f"{p}: not valid TOML ({exc})") from None


STUDY_SECTIONS = ("simulation", "validation")
"""The tables a config file may hold, one per study."""


def read_section(config_file: str | Path | None, section: str, *,
                 required: bool = False) -> dict[str, Any] | None:
    """The ``[section]`` table of a TOML config file.

    A file with no study table at all is read as that one table (its top level).
    A file with study tables holds nothing else: keys at its top level beside them
    are refused (they would be ignored). A file with other studies' tables but not
    this one gives None (the defaults), or is refused when ``required`` (a command
    of that one study).
    """
    if config_file is None:
        return None
    raw = read_toml(config_file)
    tables = [k for k in STUDY_SECTIONS if k in raw]
    for name in tables:
        if not isinstance(raw[name], dict):
            raise GreenlocError(f"{config_file}: {name} must be a table ([{name}]), "
                                f"got {shown(raw[name])}")
    if not tables:
        return raw
    others = [k for k in raw if k not in STUDY_SECTIONS]
    if others:
        where = " and ".join(f"[{t}]" for t in tables)
        raise GreenlocError(
            f"{config_file}: key(s) {', '.join(others)} at the top level beside the {where} "
            f"table(s) would be ignored; move them into a table (or drop the table headers)")
    if section in raw:
        return dict(raw[section])
    if required:
        raise GreenlocError(f"{config_file}: no [{section}] table (it has "
                            f"{', '.join(f'[{t}]' for t in tables)}); add one, or write the "
                            "keys at the top level of a file without tables")
    return None


def build_config(cls: type, file_values: dict[str, Any] | None, overrides: dict[str, Any],
                 origin: str | Path | None = None) -> Any:
    """Defaults of ``cls``, then a config file's values, then command-line overrides."""
    values: dict[str, Any] = {}
    if file_values is not None:
        values.update(coerce(cls, file_values, str(origin or "config")))
    values.update(coerce(cls, {k: v for k, v in overrides.items() if v is not None},
                         "command line"))
    return replace(cls(), **values)


def to_toml(values: dict[str, Any]) -> str:
    """TOML text of a config dict."""
    return tomli_w.dumps(values)
