"""The entries of ``deployment.toml`` on the settings layer: ``[[locations]]``,
``[[access_points]]`` and ``[[oracles]]``, each key declared once with its rule.

The rules keep the format's own words (``x (metres) must be a finite number, got
'four'``); :func:`read_entry` reads one entry, each refusal naming the file, line and
entry of its key. The deployment's checks of a :class:`~greenloc.home.deployment.Deployment`
built in Python use the same keys (:func:`checked`). The rules between entries (unique
names, the locations an oracle covers, its actuator against its kind) are the
deployment's.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from collections.abc import Callable, Mapping
from typing import Annotated, Any, ClassVar, TypeVar

from greenloc.energy import ACTUATOR_TYPES
from greenloc.energy import SENSOR_TYPES as ENERGY_SENSOR_TYPES
from greenloc.errors import GreenlocError
from greenloc.settings import Interval, Key, Typed, flat_keys, read, refusal, settings

T = TypeVar("T")

ORACLE_KINDS = ("hard", "weak")
"""``hard``: labels a window with its location (a camera, say); ``weak``: evidence for
re-estimation only (a motion sensor, a door contact, ...)."""
SENSOR_TYPES = ENERGY_SENSOR_TYPES
"""The physical sensor types an oracle may be (``Oracle.sensor``): those with default
power figures in ``greenloc.energy.SENSOR_DEFAULTS``, the one list a new type is added
to. ``"camera"``: a camera with its person detector; ``"pir"``: a passive-infrared
motion sensor; ``"door"``: a door or window contact sensor."""
NAMED_ACTUATORS = tuple(a for a in ACTUATOR_TYPES if a != "switch")
"""The actuators an oracle names alone (``actuator = "frigate_detect"``); any other is a
switch (a plug), described by its table or a convention's name, which the live service
reads (``greenloc.live.switches``)."""
COORD_LIMIT_M = 1e5
"""Largest magnitude of a coordinate (a location's point, an AP's position), in metres:
100 km, beyond any house, far below an overflow of the distances."""
POWER_LIMITS = {"active_w": 1e4, "standby_w": 1e4, "switch_on_j": 1e7}
"""Largest power figures of an oracle (10 kW on or off, 10 MJ per switch-on): beyond
any sensor, far below an overflow of the energy sums."""

_FORBIDDEN_IN_NAMES = re.compile(r'[,"\r\n]')


# ----------------------------------------------------------------------------- rules


@dataclasses.dataclass(frozen=True)
class Finite(Typed):
    """A finite number (``what`` in messages), >= ``minimum`` and of magnitude <=
    ``limit`` when given, read as a float."""

    what: str = ""
    minimum: float | None = None
    limit: float | None = None

    def typed(self, name: str, value: Any) -> float:
        """The number, or a refusal naming ``what`` (else the key)."""
        what = self.what or name
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise GreenlocError(f"{what} must be a finite number, got {value!r}")
        if self.minimum is not None and value < self.minimum:
            raise GreenlocError(f"{what} must be >= {self.minimum}, got {value!r}")
        if self.limit is not None and abs(value) > self.limit:
            low = f"{self.minimum:g}" if self.minimum is not None else f"-{self.limit:g}"
            raise GreenlocError(f"{what} must be in [{low}, {self.limit:g}], got {value!r}")
        return float(value)

    def text(self, integer: bool) -> str:
        """The range as the docs show it (``[-10^5, 10^5]``)."""
        if self.limit is None:
            return "finite" if self.minimum is None else f">= {self.minimum:g}"
        low = -self.limit if self.minimum is None else self.minimum
        return Interval(low, self.limit).text(False)


@dataclasses.dataclass(frozen=True)
class Position(Typed):
    """``[x, y, z]``: three coordinates, each a :class:`Finite`."""

    coordinate: Finite
    type_text: ClassVar[str] = "list of 3 float"

    def typed(self, name: str, value: Any) -> tuple[float, float, float]:
        """The point, or a refusal naming the key."""
        if not isinstance(value, list) or len(value) != 3:
            raise GreenlocError(f"{name} must be [x, y, z] in metres, got {value!r}")
        x, y, z = (self.coordinate.typed(name, v) for v in value)
        return x, y, z

    def text(self, integer: bool) -> str:
        """The range of each coordinate."""
        return f"each {self.coordinate.text(integer)}"


@dataclasses.dataclass(frozen=True)
class CsvName(Typed):
    """A name usable as a CSV field and column (``what`` in messages): non-empty text,
    no comma, quote or line break, no surrounding spaces."""

    what: str

    def typed(self, name: str, value: Any) -> str:
        """The name, or a refusal naming ``what``."""
        if not isinstance(value, str) or not value:
            raise GreenlocError(f"{self.what} must be a non-empty string, got {value!r}")
        if value != value.strip() or _FORBIDDEN_IN_NAMES.search(value):
            raise GreenlocError(
                f"{self.what} {value!r} must not start or end with spaces nor hold a comma, "
                "a double quote or a line break (it is written into CSV files)")
        return value

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "non-empty; no comma, double quote, line break or surrounding spaces"


@dataclasses.dataclass(frozen=True)
class Text(Typed):
    """Any string."""

    def typed(self, name: str, value: Any) -> str:
        """The string, or a refusal naming the key."""
        if not isinstance(value, str):
            raise GreenlocError(f"{name} must be a string, got {value!r}")
        return value

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "any"


@dataclasses.dataclass(frozen=True)
class Choice(Typed):
    """One of a few names, quoted in messages; ``note`` says what they are."""

    choices: tuple[str, ...]
    note: str = ""

    def typed(self, name: str, value: Any) -> str:
        """The name, or a refusal that lists the choices."""
        if not isinstance(value, str) or value not in self.choices:
            raise GreenlocError(f"{name} must be one of {', '.join(map(repr, self.choices))}"
                                f"{self.note}, got {value!r}")
        return value

    def text(self, integer: bool) -> str:
        """The choices, comma-separated."""
        return ", ".join(self.choices)


@dataclasses.dataclass(frozen=True)
class LocationNames(Typed):
    """A list of location names (their rules are the deployment's)."""

    type_text: ClassVar[str] = "list of str"

    def typed(self, name: str, value: Any) -> tuple[str, ...]:
        """The names, or a refusal naming the key."""
        if not isinstance(value, list) or not all(isinstance(c, str) for c in value):
            raise GreenlocError(f"{name} must be a list of location names, got {value!r}")
        return tuple(value)

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "the deployment's locations, each once; one for a hard oracle"


@dataclasses.dataclass(frozen=True)
class Actuator(Typed):
    """An actuator as written: a type name or a table. Read as ``(type, switch)``: the
    switch (a convention's name or a table, read by the live service) for a
    ``switch``, else None."""

    type_text: ClassVar[str] = "str or table"

    def typed(self, name: str, value: Any) -> tuple[str, str | dict[str, Any] | None]:
        """The actuator's type and switch, or a refusal naming the key."""
        if isinstance(value, str):
            return (value, None) if value in NAMED_ACTUATORS else ("switch", value)
        if not isinstance(value, dict):
            raise GreenlocError(f"{name} must be a type name or a table, got {value!r}")
        kind = value.get("type")
        if not isinstance(kind, str):
            raise GreenlocError(f"{name} needs a type (a name), got {kind!r}")
        if kind in NAMED_ACTUATORS:
            others = sorted(k for k in value if k != "type")
            if others:
                raise GreenlocError(f"{name} {kind!r} takes no other key, got "
                                    f"{', '.join(others)}")
            return kind, None
        return "switch", copy.deepcopy(value)

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return (f"{', '.join(NAMED_ACTUATORS)}, or a switch: tasmota, zigbee2mqtt or switch, "
                "by name or as a table with its type")


# ----------------------------------------------------------------------------- entries


AP_COORDINATE = Finite("position (metres)", limit=COORD_LIMIT_M)
"""One coordinate of an access point's position."""


def _coordinate(axis: str) -> Key:
    return Key(float, Finite(f"{axis} (metres)", limit=COORD_LIMIT_M),
               f"{axis} of the location's point (centroid) in metres, one frame for every "
               "floor")


def _power(key: str, doc: str) -> Key:
    return Key(float, Finite(key, minimum=0.0, limit=POWER_LIMITS[key]), doc, optional=True)


@settings
class LocationEntry:
    """A ``[[locations]]`` entry: a place the person can be, in state order."""

    needs: ClassVar[str] = " (a location needs name, x, y and z in metres)"

    _: dataclasses.KW_ONLY
    name: Annotated[str, Key(str, CsvName("location name"), "unique location name")]
    x: Annotated[float, _coordinate("x")]
    y: Annotated[float, _coordinate("y")]
    z: Annotated[float, _coordinate("z")]
    floor: Annotated[str, Key(str, Text(), "floor of the location (information only); "
                                           "distances are between the points")] = ""


@settings
class AccessPointEntry:
    """An ``[[access_points]]`` entry: a receiver, in RSS column order."""

    needs: ClassVar[str] = ""

    _: dataclasses.KW_ONLY
    name: Annotated[str, Key(str, CsvName("access point name"),
                             "unique AP name, its column in `rss.csv` (not `t`)")]
    position: Annotated[tuple[float, float, float] | None, Key(
        float, Position(AP_COORDINATE),
        "`[x, y, z]` of the AP in metres (the fit without labels uses the positions for the "
        "path-loss prior of the locations no oracle covers, section 9)", optional=True)] = None


DEFAULT_SENSOR = {"hard": "camera", "weak": "pir"}
"""The sensor type of an oracle that gives none, by its kind."""


def default_actuator(kind: str, sensor: str) -> str:
    """The actuator of an oracle that names none: a hard camera's Frigate detection (what
    the live service always switched), ``never`` for the others (a PIR or a door contact
    the service cannot switch)."""
    return "frigate_detect" if (kind, sensor) == ("hard", "camera") else "never"


@dataclasses.dataclass(frozen=True)
class Oracle:
    """An oracle sensor of the deployment, each field with the key of its ``[[oracles]]``
    entry (:class:`OracleEntry` reads them from the file; a deployment built in Python
    checks them with the same keys).

    Attributes
    ----------
    name : str
        Sensor name, as in the ``sensor`` column of ``oracles.csv``.
    kind : {"hard", "weak"}
        ``"hard"``: a detection labels the window with its location.
        ``"weak"``: evidence for re-estimation only, never for inference.
    sensor : {"camera", "pir", "door"}
        The physical sensor type (:data:`SENSOR_TYPES`), which brings the
        default power figures; ``""`` (the default) stands for the type of its
        kind (:data:`DEFAULT_SENSOR`: a camera for a hard oracle, a PIR for a
        weak one) and is replaced by it. Keyword only.
    covers : tuple of str
        The locations the sensor can report (one for a hard oracle).
    active_w, standby_w : float or None
        Power drawn when on and when off (standby), in watts; None if not given.
    switch_on_j : float or None
        Energy of one switch-on in joules; None if not given.
    actuator : {"frigate_detect", "frigate_camera", "switch", "never"}
        What switches the sensor (``greenloc.energy.ACTUATOR_TYPES``), which chooses the
        part of its power that switching it off cuts (``greenloc.energy``); ``""`` (the
        default) stands for the default of its kind and type (:func:`default_actuator`)
        and is replaced by it.
    switch : str or dict or None
        For a ``switch``: the switch as ``deployment.toml`` describes it, a table (its
        topics and payloads, or a convention and its device) or a convention's name,
        read and checked by the live service (``greenloc.live.switches``); None for
        the other actuators. Not a key of its own: the file's ``actuator`` gives it.
    """

    name: Annotated[str, Key(str, CsvName("oracle name"), "unique sensor name, as in the "
                             "`sensor` column of `oracles.csv`")]
    kind: Annotated[str, Key(str, Choice(ORACLE_KINDS), "`hard`: a detection labels the "
                             "window with its location; `weak`: evidence for re-estimation "
                             "only, never for inference")]
    sensor: Annotated[str, Key(str, Choice(SENSOR_TYPES, " (the physical sensor type)"),
                               "the physical sensor type (section 1.7); it chooses the "
                               "default power figures, nothing else")] = dataclasses.field(
        default="", kw_only=True)
    covers: Annotated[tuple[str, ...], Key(str, LocationNames(), "the locations the sensor "
                                           "can report (section 1.3)")]
    active_w: Annotated[float | None, _power("active_w", "power drawn when the sensor is on, "
                                             "in W")] = None
    standby_w: Annotated[float | None, _power(
        "standby_w", "power drawn when it is off (standby), in W; ignored for an actuator "
        "`never` (always on)")] = None
    switch_on_j: Annotated[float | None, _power("switch_on_j", "energy of one switch-on, "
                                                "in J")] = None
    actuator: Annotated[str, Key(str, Actuator(), "how the sensor is switched, and so what "
                                 "switching it off cuts (below)")] = ""
    switch: str | dict[str, Any] | None = dataclasses.field(default=None, hash=False)

    def __post_init__(self) -> None:
        if isinstance(self.covers, str):
            raise GreenlocError(f"oracle {self.name!r}: covers must be a sequence of location "
                                f"names, not the string {self.covers!r}")
        object.__setattr__(self, "covers", tuple(self.covers))
        if self.sensor == "" and isinstance(self.kind, str) and self.kind in DEFAULT_SENSOR:
            object.__setattr__(self, "sensor", DEFAULT_SENSOR[self.kind])
        if self.actuator == "":
            object.__setattr__(self, "actuator", default_actuator(self.kind, self.sensor))

    @property
    def actuator_type(self) -> str:
        """What switches the sensor (:attr:`actuator`), as ``greenloc.energy`` reads it."""
        return self.actuator

    @property
    def is_hard(self) -> bool:
        """Whether the sensor is a hard oracle."""
        return self.kind == "hard"


@settings
class OracleEntry(Oracle):
    """An ``[[oracles]]`` entry: the :class:`Oracle` as the file writes it, each key read
    by its field's key; the file's ``actuator`` (a type name or a switch's table, the
    :class:`Actuator` rule) gives both ``actuator`` and ``switch``."""

    needs: ClassVar[str] = " (an oracle needs name, kind and covers)"

    def __post_init__(self) -> None:
        if isinstance(self.actuator, tuple):  # the Actuator rule's (type, switch)
            kind, switch = self.actuator
            object.__setattr__(self, "actuator", kind)
            object.__setattr__(self, "switch", switch)
        super().__post_init__()

    def oracle(self) -> Oracle:
        """The deployment's :class:`Oracle` of the entry."""
        return Oracle(**{f.name: getattr(self, f.name) for f in dataclasses.fields(Oracle)})


ENTRY_DEFAULTS = {"floor": "none", "position": "none",
                  "sensor": "camera for a hard oracle, pir for a weak one",
                  "active_w": "its sensor type's", "standby_w": "what its actuator leaves",
                  "switch_on_j": "its actuator's",
                  "actuator": "frigate_detect for a hard camera, never otherwise"}
"""The docs' words for the defaults that depend on other keys."""


def read_entry(cls: type[T], entry: Mapping[str, Any],
               origin: Callable[[str], str], where: str) -> T:
    """One entry of an array of tables, read by its model ``cls``: each key refused
    naming ``origin(key)`` (the file, line and entry), a missing key naming ``where``.
    Its keys are known (the deployment checked them)."""
    for name, info in cls.__pydantic_fields__.items():  # type: ignore[attr-defined]
        if info.is_required() and name not in entry:
            needs: str = getattr(cls, "needs", "")
            raise GreenlocError(f"{where}: missing key {name!r}{needs}")
    obj, _ = read(cls, [({k: v}, origin(k)) for k, v in entry.items()], parse=False)
    return obj


def checked(cls: type, key: str, value: Any, where: str) -> Any:
    """``value`` checked by the key ``key`` of the model ``cls`` (a deployment built in
    Python obeys its file's rules), refused naming ``where``."""
    return checked_by(flat_keys(cls)[key], key, value, where)


def checked_by(rule: Key | Finite | CsvName, name: str, value: Any, where: str) -> Any:
    """``value`` of the setting ``name`` checked by a key or a rule, refused naming
    ``where``."""
    try:
        return rule.check(name, value) if isinstance(rule, Key) else rule.typed(name, value)
    except GreenlocError as exc:
        raise refusal(where, str(exc)) from None
