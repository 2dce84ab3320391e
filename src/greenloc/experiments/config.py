"""Configurations of the studies: defaults, ranges, validation, TOML in and out.

Every key of the three configs (:class:`ControllerConfig`, :class:`SimulationConfig`,
:class:`ValidationConfig`) is a field with its :class:`~greenloc.settings.Key` (type,
range, doc), the controller's held as its own settings
(:class:`~greenloc.controller.ControllerSettings`), as the validation's fit is
(:class:`~greenloc.localiser.FitSettings`), and the update method's keys those of
their owner; :data:`RANGES` lists them all. Constructing a
config checks every field, then the checks between fields and the size of the work
(:data:`MAX_RECORDS`, :data:`MAX_PLAY_VALUES`, :data:`MAX_CALIBRATION_VALUES`). A
value out of range, a repeated list item or a study too big to hold raises
:class:`~greenloc.errors.GreenlocError` before anything is computed or written.
"""

from __future__ import annotations

import tomllib
from dataclasses import field, replace
from pathlib import Path
from typing import Annotated, Any, TypeVar

import tomli_w

from greenloc.controller import (
    FIT_RANGES,
    KEY_ALIASES,
    LEARNING_POLICIES,
    METHOD_RANGES,
    POLICIES,
    ControllerSettings,
    check_method,
)
from greenloc.errors import GreenlocError
from greenloc.home.audit_result import DEFAULT_MIN_SHARE, DEFAULT_MIN_WINDOWS
from greenloc.home.deployment import TIMING_RANGES
from greenloc.home.deployment import play_windows as play_windows_of
from greenloc.localiser import FitSettings
from greenloc.reestimate import (
    AdaptiveUpdate,
    PaperUpdate,
    ReestimationConfig,
    UpdateMethod,
    make_update_method,
    method_options,
)
from greenloc.settings import (
    Composed,
    Flag,
    Interval,
    Key,
    Name,
    OneOf,
    Options,
    flat_keys,
    flat_values,
    read,
    settings,
    shown,
)
from greenloc.sim.radio import SENSITIVITY_RANGE_DBM

__all__ = ["MAX_CALIBRATION_VALUES", "MAX_PLAY_VALUES", "MAX_RECORDS", "OPTION_RANGES",
           "RANGES", "AuditOptions", "ControllerConfig", "ExecutionOptions",
           "SimulationConfig", "ValidationConfig", "build_config", "read_section",
           "read_toml", "to_toml"]

_SEQUENCES = Name(64, ".")
T = TypeVar("T")



@settings
class ExecutionOptions:
    """How a study's tasks are run: command-line options, not config keys."""

    workers: Annotated[int | None, Key(int, Interval(1, 256), "local worker processes "
                                       "(none: one per core)", optional=True)] = None


@settings
class AuditOptions:
    """The options of ``greenloc sphere-audit``: the window and the evidence a camera
    needs before the audit remaps it."""

    window_seconds: Annotated[float, TIMING_RANGES["window_seconds"]] = 1.0
    min_windows: Annotated[int, Key(int, Interval(1, 10**6), "labelled detection windows "
                                    "a camera needs before a remap")] = DEFAULT_MIN_WINDOWS
    min_share: Annotated[float, Key(float, Interval(0.0, 1.0, low_open=True), "share of "
                                    "them the majority room needs")] = DEFAULT_MIN_SHARE


OPTION_RANGES: dict[str, Key] = {
    **flat_keys(ExecutionOptions),
    **{k: v for k, v in flat_keys(AuditOptions).items() if k != "window_seconds"}}
"""Ranges of the command-line options that are not config keys (``--workers``;
``--min-windows`` and ``--min-share`` of ``greenloc sphere-audit``, whose
``--window-seconds`` is the config key's)."""

MAX_RECORDS = 3_000_000
"""The most play records one study may produce: they are gathered and reported
in one process, at about 1 KB of memory each."""
MAX_PLAY_VALUES = 10**7
"""The most ``steps x (cells + aps)`` of a simulated play (the largest
configuration of the grid): about 50 bytes each in a worker's memory."""
MAX_CALIBRATION_VALUES = 10**7
"""The most ``cells x aps x calibration_draws`` of a simulated calibration sample
(the largest configuration of the grid), at 8 bytes each, a few copies."""


def check_record_count(count: int, breakdown: str, advice: str) -> None:
    """Refuse a study that would produce more than :data:`MAX_RECORDS` records.

    ``breakdown`` says how ``count`` comes about, ``advice`` what to reduce.
    """
    if count > MAX_RECORDS:
        raise GreenlocError(
            f"the study would record {count:,} plays ({breakdown}), more than the limit of "
            f"{MAX_RECORDS:,} for one study (each takes about 1 KB of memory when the records "
            f"are gathered and reported); {advice}")


# ----------------------------------------------------------------------------- configs


_METHOD = METHOD_RANGES
_FIT = FIT_RANGES
_TIMING = TIMING_RANGES


@settings
class ControllerConfig:
    """The controller and the re-estimation weight: the part both studies share.

    It holds the controller's :class:`~greenloc.controller.ControllerSettings` (its
    ``policy`` aside: a study runs each of ``policies``), whose keys are read from the
    study's table beside its own; every default is the paper's, taken from the
    component that owns it (the controller's settings, the update).
    """

    policies: Annotated[tuple[str, ...], Key(str, OneOf(POLICIES), "controllers run on "
                                             "every run", many=True)] = LEARNING_POLICIES
    controller: Annotated[ControllerSettings, Composed(hidden=("policy",), docs={
        "seed": "study seed"})] = ControllerSettings()
    oracle_weight: Annotated[float, _METHOD["oracle_weight"]] = ReestimationConfig.weight
    label_mode: Annotated[str, _METHOD["label_mode"]] = "hard"
    method: Annotated[str, _METHOD["method"]] = PaperUpdate.name
    method_options: Annotated[dict[str, Any], Key(
        dict, Options("the update method's own options"), "the method's own options, a "
        "table in the config file (e.g. room_prior = 10.0 for the adaptive update); an "
        "option the method does not take is refused")] = field(default_factory=dict,
                                                               hash=False)
    """The update method's own options (``[validation.method_options]``, say)."""

    def __post_init__(self) -> None:
        check_method(self.method, self.method_options, "method_options")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for the tuples), as written to TOML; an optional key that is
        off (None) is left out, as TOML has no null."""
        keys = flat_keys(type(self))
        return {k: list(v) if isinstance(v, tuple) else v for k, v in flat_values(self).items()
                if not (v is None and keys[k].optional)}

    def update_method(self) -> UpdateMethod:
        """The update method the localiser learns with, built by the registry
        (:func:`~greenloc.reestimate.make_update_method`) from the settings it takes
        (``"paper"``: ``oracle_weight``, ``label_mode`` and, in the validation,
        ``min_mass`` and ``emission_pseudocounts``; ``"adaptive"``: its own defaults,
        ``docs/adaptation.md``)."""
        shared = method_options(self.method, flat_values(self))
        return make_update_method(self.method, **{**shared, **self.method_options})

    def controller_settings(self, policy: str) -> ControllerSettings:
        """The controller of one policy of the study."""
        return replace(self.controller, policy=policy)

    @property
    def seed(self) -> int:
        """The study's seed (its controller's)."""
        return self.controller.seed


@settings
class SimulationConfig(ControllerConfig):
    """The simulation study (paper section 4): the grid, the run length, the method.

    Every field is a key of the TOML config file and a command-line option of
    ``greenloc simulate`` (``aps`` is ``--aps 5,6,7,8`` and so on). Besides the
    ranges of :data:`RANGES`, the study's size is bounded: :attr:`n_records` by
    :data:`MAX_RECORDS`, a play by :data:`MAX_PLAY_VALUES`, a calibration sample by
    :data:`MAX_CALIBRATION_VALUES`.
    """

    aps: Annotated[tuple[int, ...], Key(int, Interval(1, 64), "numbers of access points",
                                        many=True)] = (5, 6, 7, 8)
    cells: Annotated[tuple[int, ...], Key(int, Interval(1, 2000), "layout sizes (1 m x 1 m "
                                          "cells)", many=True)] = (10, 20, 30)
    coverage: Annotated[tuple[float, ...], Key(
        float, Interval(0.0, 1.0, low_open=True), "share of cells with an oracle",
        many=True)] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    layouts: Annotated[int, Key(int, Interval(1, 10_000), "independent random layouts per "
                                "(APs, cells)")] = 20
    plays: Annotated[int, Key(int, Interval(1, 10**6), "plays per run")] = 100
    steps: Annotated[int, Key(int, Interval(1, 10**6), "steps per play (T)")] = 100
    snr_db: Annotated[float, Key(float, Interval(-50.0, 100.0), "SNR of the Control model's "
                                 "noise")] = 3.0
    calibration_draws: Annotated[int, Key(int, Interval(2, 10_000), "calibration draws per "
                                          "cell and AP")] = 10
    sensitivity_dbm: Annotated[float | None, Key(
        float, Interval(*SENSITIVITY_RANGE_DBM), "receiver sensitivity: a reading below it "
        "is lost (NaN); absent (None, the paper's): none lost", optional=True)] = None
    """The receiver sensitivity (dBm): readings below it are lost; None (the paper's)
    loses none (``docs/simulation.md``)."""
    missing: Annotated[str, _FIT["missing"]] = "ignore"
    """The simulated models' emission family (``"hear"`` needs ``sensitivity_dbm``)."""
    hear_prior: Annotated[float, _FIT["hear_prior"]] = 2.0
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


@settings
class ValidationConfig(ControllerConfig):
    """The SPHERE validation (paper section 5): the protocol and the method.

    Every field is a key of the ``[validation]`` table of the TOML config file and a
    command-line option of ``greenloc validate`` (``train_sequences`` is
    ``--train-sequences 00001,00002,00003`` and so on). See ``docs/validation.md``.
    """

    scenario: Annotated[str, Key(str, Name(32), "A, B, L, S (Section 2) or a name of your "
                                 "own")] = "A"
    runs: Annotated[int, Key(int, Interval(1, 10**5), "independent runs")] = 100
    train_count: Annotated[int, Key(int, Interval(1, 1000), "training sequences drawn per run "
                                    "(at most the labelled sequences not listed as test "
                                    "sequences)")] = 3
    train_sequences: Annotated[tuple[str, ...], Key(str, _SEQUENCES, "fixed training "
                                                    "sequences", many=True,
                                                    min_items=0)] = ()
    test_sequences: Annotated[tuple[str, ...], Key(str, _SEQUENCES, "test sequences (none: "
                                                   "all the others); never a training "
                                                   "sequence", many=True, min_items=0)] = ()
    play_seconds: Annotated[float, _TIMING["play_seconds"]] = 60.0
    window_seconds: Annotated[float, _TIMING["window_seconds"]] = 1.0
    label_mode: Annotated[str, _METHOD["label_mode"]] = "soft"
    method: Annotated[str, _METHOD["method"]] = AdaptiveUpdate.name
    min_mass: Annotated[float, _METHOD["min_mass"]] = 1.0
    emission_pseudocounts: Annotated[float, _METHOD["emission_pseudocounts"]] = 300.0
    fit: Annotated[FitSettings, Composed()] = FitSettings()
    """How the Control model and the weak sensors' table are fitted (its keys read
    from the study's table beside the others)."""
    trust_cameras: Annotated[bool, Key(bool, Flag(), "use the camera files as recorded (no "
                                       "audit remap)")] = False
    annotator: Annotated[int, Key(int, Interval(0, 99), "which location_<annotator>.csv "
                                  "labels the data")] = 0
    duty_cycles: Annotated[bool, Key(bool, Flag(), "the controller's peers beside the "
                                     "policies: each learning policy's duty cycle at its "
                                     "energy in the same run and always-on and "
                                     "always-off")] = True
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

    @property
    def play_windows(self) -> int:
        """Windows per play: ``play_seconds / window_seconds``, a whole number (the one
        play-length rule of :func:`greenloc.home.deployment.play_windows`)."""
        return play_windows_of(self.play_seconds, self.window_seconds)


RANGES: dict[str, Key] = {**flat_keys(SimulationConfig), **flat_keys(ValidationConfig)}
"""Type, range and doc of every config key (the keys of the two studies' configs, each
declared once on the model that owns it). ``play_seconds`` must moreover be at least
``window_seconds``, and no sequence may be both a training and a test sequence."""


# ----------------------------------------------------------------------------- TOML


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


def build_config(cls: type[T], file_values: dict[str, Any] | None,
                 overrides: dict[str, Any], origin: str | Path | None = None) -> T:
    """Defaults of ``cls``, then a config file's values, then command-line overrides
    (:func:`greenloc.settings.read`; a value out of range is refused without its
    origin)."""
    sources = [] if file_values is None else [(file_values, str(origin or "config"))]
    sources.append(({k: v for k, v in overrides.items() if v is not None}, "command line"))
    config, _ = read(cls, sources, aliases=KEY_ALIASES, name_origin=False)
    return config


def to_toml(values: dict[str, Any]) -> str:
    """TOML text of a config dict."""
    return tomli_w.dumps(values)
