"""A deployment: its locations, access points, oracle sensors and timing.

One file describes a deployment: ``deployment.toml``, with a versioned schema
(``schema_version = 1``). This module is the only reader and writer of that
file; every key, type, unit and default is in ``docs/format.md``. A
:class:`Deployment` checks itself when built, so one built in Python obeys the
same rules as one read from a file.
"""

from __future__ import annotations

import bisect
import copy
import math
import numbers
import os
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import InitVar, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, ClassVar, TypeVar

import numpy as np
import tomli_w
from numpy.typing import NDArray

from greenloc.atomic import write_text
from greenloc.energy import ACTUATOR_TYPES
from greenloc.errors import GreenlocError
from greenloc.home.entries import (
    AP_COORDINATE,
    COORD_LIMIT_M,
    POWER_LIMITS,
    AccessPointEntry,
    CsvName,
    Finite,
    LocationEntry,
    Oracle,
    OracleEntry,
    checked,
    checked_by,
    read_entry,
)
from greenloc.home.entries import DEFAULT_SENSOR as DEFAULT_SENSOR  # the format's, re-exported
from greenloc.home.entries import NAMED_ACTUATORS as NAMED_ACTUATORS  # the format's, re-exported
from greenloc.home.entries import ORACLE_KINDS as ORACLE_KINDS  # the format's, re-exported
from greenloc.home.entries import SENSOR_TYPES as SENSOR_TYPES  # the format's, re-exported
from greenloc.home.entries import default_actuator as default_actuator  # re-exported
from greenloc.home.recording import House
from greenloc.settings import Interval, Key, flat_keys, settings

FloatArray = NDArray[np.float64]
T = TypeVar("T")

SCHEMA_VERSION = 1
"""The schema version this greenloc writes."""
SUPPORTED_SCHEMA_VERSIONS = (1,)
"""The schema versions this greenloc reads."""
DEPLOYMENT_FILE = "deployment.toml"
"""The file name of a deployment description inside a deployment folder."""

_TOP_KEYS = ("schema_version", "name", "timing", "locations", "access_points", "oracles",
             "controller", "method", "live")
_POWER_KEYS = tuple(POWER_LIMITS)
_RESERVED_AP_NAMES = ("t",)
_PLAY_TOL = 1e-9
_TIMING_NUMBER = Finite()  # the type of a [timing] length; its range is Timing's
_DEPLOYMENT_NAME = CsvName("name")


# ----------------------------------------------------------------------------- timing

def play_windows(play_seconds: float, window_seconds: float) -> int:
    """Windows per play: ``play_seconds / window_seconds``, which must be a whole
    number >= 1 (to a relative 1e-9, for decimal fractions such as 0.1 s).

    The one play-length rule of greenloc: a deployment's ``[timing]`` and every
    config with a play and a window length go through it.

    Raises
    ------
    GreenlocError
        When a length is not a finite number > 0, or a play is not a whole
        number of windows: ``play_seconds 61.5 is not a whole number of windows
        of 1.0 s (61.5 windows)``.
    """
    for key, value in (("play_seconds", play_seconds), ("window_seconds", window_seconds)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                or not (math.isfinite(value) and value > 0):
            raise GreenlocError(f"{key} must be a number of seconds > 0, got {value!r}")
    ratio = float(play_seconds) / float(window_seconds)
    if ratio < 1 - _PLAY_TOL or abs(ratio - round(ratio)) > _PLAY_TOL * max(1.0, ratio):
        shorter = "; a play needs at least one" if ratio < 1 else ""
        raise GreenlocError(
            f"play_seconds {float(play_seconds)!r} is not a whole number of windows of "
            f"{float(window_seconds)!r} s ({ratio:.6g} windows{shorter})")
    return round(ratio)



# ----------------------------------------------------------------------------- actuators

SWITCH_PRESET_NAMES = ("tasmota", "zigbee2mqtt")
"""The firmware conventions a switch may be named by (``{ type = "tasmota", device = ...
}``); the live service expands each into its MQTT topics (``greenloc.live.switches``).
A switch of another name is refused when the file is read, by every command, so that
no misspelt plug passes for one in ``run``'s energy."""


def check_actuator(actuator: str, switch: object, kind: str, sensor: str, where: str) -> None:
    """The format's rules of an oracle's actuator (``where`` names the entry and its key):
    its type, what it can switch, and a switch's description beside a ``switch`` only.
    The switch's own keys are the live service's (``greenloc.live.switches``)."""
    if actuator not in ACTUATOR_TYPES:
        raise GreenlocError(f"{where}: actuator type must be one of "
                            f"{', '.join(map(repr, ACTUATOR_TYPES))}, got {actuator!r}")
    if actuator.startswith("frigate_") and (kind, sensor) != ("hard", "camera"):
        raise GreenlocError(f"{where}: {actuator!r} switches a Frigate camera; this oracle "
                            f"is a {kind} {sensor}: use 'switch' (a plug) or 'never'")
    if sensor == "door" and actuator != "never":
        raise GreenlocError(f"{where}: a door contact runs on its battery and cannot be "
                            "switched: actuator must be 'never'")
    if (actuator == "switch") != (switch is not None):
        raise GreenlocError(f"{where}: a switch (and only a switch) is described by its "
                            f"table or a convention's name, got actuator {actuator!r} with "
                            f"switch {switch!r}")
    if switch is not None and not isinstance(switch, str | dict):
        raise GreenlocError(f"{where}: a switch is described by a table or a convention's "
                            f"name, got {switch!r}")
    name = switch.get("type") if isinstance(switch, dict) else switch
    if switch is not None and name != "switch" and name not in SWITCH_PRESET_NAMES:
        raise GreenlocError(f"{where}: actuator type must be one of "
                            f"{', '.join(map(repr, ACTUATOR_TYPES))} (or a switch preset "
                            f"{', '.join(map(repr, SWITCH_PRESET_NAMES))}), got {name!r}")


# ----------------------------------------------------------------------------- parts


@settings
class Timing:
    """Window and play lengths.

    Attributes
    ----------
    window_seconds : float, default 1.0
        Length of one window (one HMM step) in seconds.
    play_seconds : float, default 60.0
        Length of one play (one decision of the controller) in seconds; a whole
        number of windows.
    """

    settings_table: ClassVar[str] = "timing"

    window_seconds: Annotated[float, Key(float, Interval(0.1, 600.0),
                                         "window length (one HMM step)")] = 1.0
    play_seconds: Annotated[float, Key(float, Interval(0.1, 86_400.0), "play length (one "
                                       "decision of the controller); a whole number of "
                                       "windows")] = 60.0

    def __post_init__(self) -> None:
        play_windows(self.play_seconds, self.window_seconds)

    @property
    def play_windows(self) -> int:
        """Windows per play (:func:`play_windows`)."""
        return play_windows(self.play_seconds, self.window_seconds)


TIMING_RANGES: dict[str, Key] = flat_keys(Timing)
"""The window and play lengths' keys (a deployment's ``[timing]``, shared by the
studies' configs)."""


# ----------------------------------------------------------------------------- where


class _Locator:
    """Prefixes of error messages: the file and, when it can be found, the line."""

    _HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.-]+)\s*\]\]?\s*(#.*)?$")

    def __init__(self, source: str, text: str | None) -> None:
        self.source = source
        self._headers: list[tuple[str, bool, int]] = []  # (name, is array, 0-based line)
        self._lines = text.splitlines() if text is not None else []
        self._key_lines: dict[str, list[int]] = {}  # key -> 0-based lines of "key ="
        for i, line in enumerate(self._lines):
            m = self._HEADER.match(line)
            if m:
                self._headers.append((m.group(2), m.group(1) == "[[", i))
            head, eq, _ = line.partition("=")
            if eq:
                self._key_lines.setdefault(head.strip(), []).append(i)
        self._starts = [line for _, _, line in self._headers]
        self._sections: dict[tuple[str, bool], list[int]] = {}  # header indices by name
        for k, (name, is_array, _) in enumerate(self._headers):
            self._sections.setdefault((name, is_array), []).append(k)

    def _section(self, table: str | None, index: int | None) -> tuple[int, int] | None:
        """0-based line range [first, stop) of a section (the top level for None)."""
        if not self._lines:
            return None
        starts = self._starts
        if table is None:
            return 0, starts[0] if starts else len(self._lines)
        if index is None:
            found = self._sections.get((table, False), [])
            if len(found) != 1:
                return None
            k = found[0]
        else:
            found = self._sections.get((table, True), [])
            if index >= len(found):
                return None
            k = found[index]
        stop = starts[k + 1] if k + 1 < len(starts) else len(self._lines)
        return starts[k], stop

    def line_of(self, table: str | None, index: int | None = None,
                key: str | None = None) -> int | None:
        """1-based line of a key, else of the section header, if it can be found."""
        span = self._section(table, index)
        if span is None:
            return None
        first, stop = span
        if key is not None:
            line = self._key_line(key, first, stop)
            if line is not None:
                return line + 1
            if table is None:  # a top-level key written as a [table] or [[table]] header
                for name, _, line in self._headers:
                    if name == key:
                        return line + 1
        return first + 1 if table is not None else None

    def _key_line(self, key: str, first: int, stop: int) -> int | None:
        """The first 0-based line in [first, stop) that sets ``key`` (``key = ...``)."""
        if "=" in key or key != key.strip():  # not found by the split at "="
            pattern = re.compile(rf"^\s*{re.escape(key)}\s*=")
            return next((i for i in range(first, stop) if pattern.match(self._lines[i])), None)
        lines = self._key_lines.get(key, [])
        at = bisect.bisect_left(lines, first)
        return lines[at] if at < len(lines) and lines[at] < stop else None

    def __call__(self, table: str | None, index: int | None = None, key: str | None = None,
                 label: str | None = None, *, short: bool = False) -> str:
        line = self.line_of(table, index, key)
        parts = [] if short else [self.source]
        if line is not None:
            parts.append(f"line {line}")
        if table is not None:
            parts.append(_section_name(table, index, label))
        return ": ".join(parts)


def _section_name(table: str, index: int | None, label: str | None) -> str:
    if index is None:
        return f"[{table}]"
    return f"[[{table}]] {label!r}" if label else f"[[{table}]] entry {index + 1}"


Where = Callable[..., str]


# ----------------------------------------------------------------------------- values


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: Where,
                section: str | None, index: int | None = None, label: str | None = None) -> None:
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise GreenlocError(
            f"{where(section, index, unknown[0], label)}: unknown key(s) "
            f"{', '.join(map(repr, unknown))}; valid keys: {', '.join(allowed)}")


def _table(doc: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise GreenlocError(f"{where}: {key} must be a table ([{key}]), "
                            f"got {type(value).__name__}")
    return value


def _entries(doc: Mapping[str, Any], key: str, where: str, *, required: bool
             ) -> list[dict[str, Any]]:
    value = doc.get(key)
    if value is None:
        if required:
            raise GreenlocError(f"{where}: no [[{key}]] entry; a deployment needs at least one")
        return []
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise GreenlocError(f"{where}: {key} must be an array of tables ([[{key}]] entries)")
    return value


# ----------------------------------------------------------------------------- deployment


@dataclass(frozen=True, eq=False)
class Deployment:
    """A deployment: where its locations and access points are, and its oracles.

    Attributes
    ----------
    name : str
        Name of the deployment.
    locations : tuple of str
        Location names in state order: state ``i`` of every model and label
        array is ``locations[i]``.
    coords_m : ndarray (N, 3)
        (x, y, z) of each location in metres, one frame for every floor.
    floors : tuple of str
        Floor of each location, ``""`` where not given.
    ap_names : tuple of str
        Access point names, in the column order of every recording's RSS.
    ap_positions_m : tuple of (tuple of 3 floats or None)
        (x, y, z) of each access point in metres, None where not given.
    oracles : tuple of Oracle
        The oracle sensors, hard and weak.
    timing : Timing
        Window and play lengths.
    controller : dict
        The ``[controller]`` table as read (checked by the controller's own code).
    method : dict
        The ``[method]`` table as read: the update method's own options (checked by
        the controller's settings).
    live : dict
        The ``[live]`` table as read (checked by the live service).
    """

    name: str
    locations: tuple[str, ...]
    coords_m: FloatArray
    floors: tuple[str, ...] = ()
    ap_names: tuple[str, ...] = ()
    ap_positions_m: tuple[tuple[float, float, float] | None, ...] = ()
    oracles: tuple[Oracle, ...] = ()
    timing: Timing = field(default_factory=Timing)
    controller: dict[str, Any] = field(default_factory=dict)
    method: dict[str, Any] = field(default_factory=dict)
    live: dict[str, Any] = field(default_factory=dict)
    _where: InitVar[Where | None] = None

    def __post_init__(self, _where: Where | None) -> None:
        set_ = object.__setattr__
        set_(self, "locations", tuple(self.locations))
        set_(self, "ap_names", tuple(self.ap_names))
        set_(self, "oracles", tuple(self.oracles))
        n, m = len(self.locations), len(self.ap_names)
        set_(self, "floors", tuple(self.floors) if self.floors else ("",) * n)
        set_(self, "ap_positions_m", tuple(self.ap_positions_m) or (None,) * m)
        locate = _where if _where is not None else _plain_where(self.name)
        set_(self, "_locate", locate)
        _check_deployment(self, locate)
        coords = np.array(self.coords_m, dtype=np.float64)
        if coords.shape != (n, 3) or not np.isfinite(coords).all():
            raise GreenlocError(f"deployment {self.name!r}: coords_m must be finite with shape "
                                f"({n}, 3), got {coords.shape}")
        if (np.abs(coords) > COORD_LIMIT_M).any():
            raise GreenlocError(f"deployment {self.name!r}: coords_m must be within "
                                f"+-{COORD_LIMIT_M:g} m")
        coords.setflags(write=False)
        set_(self, "coords_m", coords)
        for key in ("controller", "method", "live"):
            value = getattr(self, key)
            if not isinstance(value, dict):
                raise GreenlocError(f"deployment {self.name!r}: {key} must be a dict, "
                                    f"got {type(value).__name__}")
            set_(self, key, copy.deepcopy(value))
        hard = {o.name: o.covers[0] for o in self.oracles if o.is_hard}
        set_(self, "_house", House(
            name=self.name, locations=self.locations, centroids_m=self.coords_m,
            oracle_locations=hard, ap_names=self.ap_names,
            floors=self.floors if any(self.floors) else ()))

    # ------------------------------------------------------------ views
    @property
    def house(self) -> House:
        """The :class:`House` of the deployment (hard oracles -> their location)."""
        house: House = self._house  # type: ignore[attr-defined]
        return house

    @property
    def n_locations(self) -> int:
        """Number of locations N."""
        return len(self.locations)

    def locate(self, table: str | None, index: int | None = None, key: str | None = None,
               label: str | None = None, *, short: bool = False) -> str:
        """The prefix of a message about ``key`` of a table (the ``index``-th entry of an
        array of tables, called ``label``): the file and, when it can be found, the line
        for a deployment read from a file, else the deployment's name; as the reader's
        own messages, for the checks of other layers (the live service's switches)."""
        where: Where = self._locate  # type: ignore[attr-defined]
        return where(table, index, key, label, short=short)

    @property
    def oracle_info(self) -> list[tuple[str, str, tuple[str, ...]]]:
        """``(name, kind, covers)`` of each oracle, in file order: what a model folder
        records of them (``greenloc.localiser.load_model_folder``'s ``oracles``)."""
        return [(o.name, o.kind, tuple(o.covers)) for o in self.oracles]

    def never_switching(self, names: Sequence[str]) -> Deployment:
        """The deployment with the oracles ``names`` never switched (actuator ``never``:
        on all the time, their energy booked so), as the live service keeps those of
        ``[live] exclude``."""
        unknown = sorted(set(names) - {o.name for o in self.oracles})
        if unknown:
            raise GreenlocError(f"deployment {self.name!r} has no oracle(s) "
                                f"{', '.join(unknown)} to keep on")
        return replace(self, oracles=tuple(replace(o, actuator="never", switch=None)
                                           if o.name in names else o for o in self.oracles),
                       _where=self.locate)

    @property
    def hard_oracles(self) -> tuple[Oracle, ...]:
        """The hard oracles (their detections label windows), in file order."""
        return tuple(o for o in self.oracles if o.is_hard)

    @property
    def weak_oracles(self) -> tuple[Oracle, ...]:
        """The weak oracles (evidence for re-estimation only), in file order."""
        return tuple(o for o in self.oracles if not o.is_hard)

    def oracle(self, name: str) -> Oracle:
        """The oracle called ``name`` (the message lists the valid ones)."""
        for o in self.oracles:
            if o.name == name:
                return o
        raise GreenlocError(f"deployment {self.name!r} has no oracle {name!r}; oracles: "
                            f"{', '.join(o.name for o in self.oracles) or '(none)'}")

    def to_dict(self) -> dict[str, Any]:
        """The TOML document of the deployment (what :func:`write_deployment` writes)."""
        doc: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "name": self.name,
                               "timing": {"window_seconds": self.timing.window_seconds,
                                          "play_seconds": self.timing.play_seconds}}
        locs = []
        for name, xyz, floor in zip(self.locations, self.coords_m.tolist(), self.floors,
                                    strict=True):
            entry: dict[str, Any] = {"name": name, "x": xyz[0], "y": xyz[1], "z": xyz[2]}
            if floor:
                entry["floor"] = floor
            locs.append(entry)
        doc["locations"] = locs
        aps = []
        for name, pos in zip(self.ap_names, self.ap_positions_m, strict=True):
            entry = {"name": name}
            if pos is not None:
                entry["position"] = list(pos)
            aps.append(entry)
        doc["access_points"] = aps
        if self.oracles:
            doc["oracles"] = [
                {"name": o.name, "kind": o.kind, "sensor": o.sensor, "covers": list(o.covers),
                 **{k: getattr(o, k) for k in _POWER_KEYS if getattr(o, k) is not None},
                 **({} if o.switch is None and o.actuator == default_actuator(o.kind, o.sensor)
                    else {"actuator": o.actuator if o.switch is None
                          else copy.deepcopy(o.switch)})}
                for o in self.oracles]
        if self.controller:
            doc["controller"] = copy.deepcopy(self.controller)
        if self.method:
            doc["method"] = copy.deepcopy(self.method)
        if self.live:
            doc["live"] = copy.deepcopy(self.live)
        return doc


def _plain_where(name: str) -> Where:
    def where(table: str | None, index: int | None = None, key: str | None = None,
              label: str | None = None, *, short: bool = False) -> str:
        parts = [] if short else [f"deployment {name!r}"]
        if table is not None:
            parts.append(_section_name(table, index, label))
        return ": ".join(parts)
    return where


def _unique(names: Sequence[str], table: str, where: Where) -> None:
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in seen:
            first = where(table, seen[name], "name", short=True)
            raise GreenlocError(
                f"{where(table, i, 'name')}: name {name!r} is used twice (also by {first}); "
                f"{table} names must be unique")
        seen[name] = i


def _check_deployment(d: Deployment, where: Where) -> None:
    """The rules that tie the parts of a deployment together."""
    checked_by(_DEPLOYMENT_NAME, "name", d.name, where(None, key="name"))
    if not d.locations:
        raise GreenlocError(f"{where(None)}: no location; a deployment needs at least one "
                            "[[locations]] entry")
    if not d.ap_names:
        raise GreenlocError(f"{where(None)}: no access point; a deployment needs at least one "
                            "[[access_points]] entry")
    for i, name in enumerate(d.locations):
        checked(LocationEntry, "name", name, where("locations", i, "name"))
    for i, name in enumerate(d.ap_names):
        checked(AccessPointEntry, "name", name, where("access_points", i, "name"))
        if name in _RESERVED_AP_NAMES:
            raise GreenlocError(f"{where('access_points', i, 'name')}: {name!r} cannot name an "
                                "access point (it is the time column of rss.csv)")
    for i, o in enumerate(d.oracles):
        checked(OracleEntry, "name", o.name, where("oracles", i, "name"))
    if len(d.floors) != len(d.locations) or not all(isinstance(f, str) for f in d.floors):
        raise GreenlocError(f"{where(None)}: floors must list one floor name (text, \"\" for "
                            "none) per location")
    if len(d.ap_positions_m) != len(d.ap_names):
        raise GreenlocError(f"{where(None)}: ap_positions_m must list one position (or None) "
                            "per access point")
    for i, pos in enumerate(d.ap_positions_m):
        if pos is not None and (len(pos) != 3 or not all(
                isinstance(v, float) and math.isfinite(v) for v in pos)):
            raise GreenlocError(f"{where('access_points', i, 'position')}: position must be "
                                f"three finite floats (x, y, z in metres), got {pos!r}")
        for v in pos or ():
            checked_by(AP_COORDINATE, "position", v, where("access_points", i, "position"))
    _unique(d.locations, "locations", where)
    _unique(d.ap_names, "access_points", where)
    _unique([o.name for o in d.oracles], "oracles", where)
    known = set(d.locations)
    for i, o in enumerate(d.oracles):
        checked(OracleEntry, "kind", o.kind, where("oracles", i, "kind", o.name))
        checked(OracleEntry, "sensor", o.sensor, where("oracles", i, "sensor", o.name))
        at = where("oracles", i, "covers", o.name)
        if not o.covers:
            raise GreenlocError(f"{at}: covers must list at least one location")
        unknown = [c for c in o.covers if c not in known]
        if unknown:
            raise GreenlocError(
                f"{at}: covers unknown location(s) {', '.join(map(repr, unknown))}; "
                f"locations: {', '.join(d.locations)}")
        if len(set(o.covers)) != len(o.covers):
            raise GreenlocError(f"{at}: covers lists a location twice: {list(o.covers)}")
        if o.is_hard and len(o.covers) > 1:
            raise GreenlocError(
                f"{at}: a hard oracle labels a window with one location, but this one covers "
                f"{len(o.covers)} ({', '.join(o.covers)}); describe it as one hard oracle per "
                "location, or merge those locations into one")
        for key in _POWER_KEYS:
            if getattr(o, key) is not None:
                checked(OracleEntry, key, getattr(o, key), where("oracles", i, key, o.name))
        check_actuator(o.actuator, o.switch, o.kind, o.sensor,
                       where("oracles", i, "actuator", o.name))


def _read_entries(doc: Mapping[str, Any], cls: type[T], table: str, where: Where, *,
                  required: bool) -> list[T]:
    """The entries of an array of tables, each read by its model ``cls``; a refusal names
    the file, the line of the key and the entry (its name, or its number). A name is
    named by its number, as the checks of a deployment built in Python name it."""
    out = []
    for i, entry in enumerate(_entries(doc, table, where(None), required=required)):
        label = entry.get("name") if isinstance(entry.get("name"), str) else None
        _check_keys(entry, list(flat_keys(cls)), where, table, i, label)
        out.append(read_entry(
            cls, entry, lambda k, i=i, label=label: where(  # type: ignore[misc]
                table, i, k, None if k == "name" else label),
            where(table, i, None, label)))
    return out


def deployment_from_dict(doc: Mapping[str, Any], source: str = "deployment",
                         text: str | None = None) -> Deployment:
    """Check a parsed ``deployment.toml`` document and build its :class:`Deployment`.

    Parameters
    ----------
    doc : mapping
        The TOML document (as :mod:`tomllib` gives it).
    source : str
        What to name in messages (the file's path).
    text : str, optional
        The file's text, to name the line of a bad entry.

    Raises
    ------
    GreenlocError
        For an unknown or missing schema version, unknown keys, values of the
        wrong type or range, duplicate names, oracles covering unknown
        locations, and hard oracles covering several locations.
    """
    where: Where = _Locator(source, text)
    _check_keys(doc, _TOP_KEYS, where, None)
    if "schema_version" not in doc:
        raise GreenlocError(f"{where(None)}: no schema_version; write schema_version = "
                            f"{SCHEMA_VERSION} at the top of the file")
    version = doc["schema_version"]
    if isinstance(version, bool) or not isinstance(version, int) \
            or version not in SUPPORTED_SCHEMA_VERSIONS:
        raise GreenlocError(
            f"{where(None, key='schema_version')}: schema_version {version!r} is not known to "
            f"this greenloc (it reads {', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))}); "
            "use a greenloc that knows it, or write the file in a known version")
    if "name" not in doc:
        raise GreenlocError(f"{where(None)}: no name; give the deployment a name = \"...\"")

    timing_doc = _table(doc, "timing", where("timing"))
    _check_keys(timing_doc, list(TIMING_RANGES), where, "timing")
    timing_values = {k: checked_by(_TIMING_NUMBER, k, timing_doc[k], where("timing", key=k))
                     for k in TIMING_RANGES if k in timing_doc}
    try:
        timing = Timing(**timing_values)
    except GreenlocError as exc:
        raise GreenlocError(f"{where('timing')}: {str(exc).removeprefix('timing: ')}") from None

    locations = _read_entries(doc, LocationEntry, "locations", where, required=True)
    aps = _read_entries(doc, AccessPointEntry, "access_points", where, required=True)
    oracles = [e.oracle() for e in _read_entries(doc, OracleEntry, "oracles", where,
                                                 required=False)]
    controller = _table(doc, "controller", where(None))
    method = _table(doc, "method", where(None))
    live = _table(doc, "live", where(None))
    return Deployment(
        name=doc["name"], locations=tuple(e.name for e in locations),
        coords_m=np.array([[e.x, e.y, e.z] for e in locations], dtype=np.float64),
        floors=tuple(e.floor for e in locations), ap_names=tuple(e.name for e in aps),
        ap_positions_m=tuple(e.position for e in aps), oracles=tuple(oracles), timing=timing,
        controller=controller, method=method, live=live, _where=where)


def deployment_path(path: str | os.PathLike[str]) -> Path:
    """``path`` if it is a file, else ``path/deployment.toml``."""
    p = Path(path)
    return p / DEPLOYMENT_FILE if p.is_dir() else p


def read_deployment(path: str | os.PathLike[str]) -> Deployment:
    """Read and check a ``deployment.toml`` (or the one in the folder ``path``).

    Raises
    ------
    GreenlocError
        For a missing or unreadable file, TOML syntax errors and every rule of
        :func:`deployment_from_dict`, naming the file and, where it can, the line.
    """
    p = deployment_path(path)
    if not p.is_file():
        raise GreenlocError(f"{p}: file not found (the deployment description)")
    try:
        text = p.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GreenlocError(f"{p}: cannot read ({exc})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GreenlocError(f"{p}: not valid TOML ({exc})") from None
    return deployment_from_dict(doc, source=str(p), text=text)


def _toml_value(value: Any) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return tomli_w.dumps({"v": value})[len("v = "):].rstrip("\n")


def deployment_toml(deployment: Deployment) -> str:
    """The text :func:`write_deployment` writes: one ``[[...]]`` block per entry."""
    doc = deployment.to_dict()
    out = [f"# greenloc deployment description, schema version {SCHEMA_VERSION} "
           "(see docs/format.md)",
           f"schema_version = {doc['schema_version']}", f"name = {_toml_value(doc['name'])}",
           "", "[timing]"]
    out += [f"{k} = {_toml_value(v)}" for k, v in doc["timing"].items()]
    for table in ("locations", "access_points", "oracles"):
        for entry in doc.get(table, ()):
            out += ["", f"[[{table}]]"]
            out += [f"{k} = {_toml_value(v)}" for k, v in entry.items()]
    text = "\n".join(out) + "\n"
    for table in ("controller", "method", "live"):
        if table in doc:
            text += "\n" + tomli_w.dumps({table: doc[table]})
    return text


def write_deployment(deployment: Deployment, path: str | os.PathLike[str]) -> Path:
    """Write ``deployment`` to ``path`` (a file, or a folder for its deployment.toml)
    atomically; :func:`read_deployment` reads it back equal."""
    return write_text(deployment_path(path), deployment_toml(deployment))
