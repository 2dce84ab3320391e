"""One settings layer: every key of a config table or a command's options, declared once.

A setting is a field of a frozen pydantic dataclass made by :func:`settings`, annotated
with its :class:`Key`: the value's type, its range (an :class:`Interval` of numbers,
:class:`OneOf` a few names, :class:`NamesOf` a registry's names, a :class:`Name`, a
:class:`Flag`, :class:`Options`) and a one-line doc. Pydantic runs the keys' checks
when a settings object is built, in Python or from a file; a model may hold another
(:class:`Composed`: a study's config holds a ``ControllerSettings``), whose keys are
read from the same table. :func:`read` reads a model from its sources (a file's table,
then the command line): unknown keys refused, old key names renamed, text parsed; its
refusals name the source of the key (:func:`refusal`, the one error formatter). The
command's options and the docs' key tables are made from the same keys
(:func:`flat_keys`, :func:`markdown_table`).
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar, dataclass_transform

import pydantic
import pydantic.dataclasses
from pydantic_core import core_schema

from greenloc.errors import GreenlocError

_SHOWN_CHARS = 60  # a value quoted in a message is cut to this length
_CONTEXT = "greenloc"  # the key of a Reading in pydantic's validation context

T = TypeVar("T")


# ----------------------------------------------------------------------------- messages


def shown(value: Any) -> str:
    """``repr(value)``, cut short for a one-line message."""
    text = repr(value)
    return text if len(text) <= _SHOWN_CHARS else text[:_SHOWN_CHARS - 3] + "..."


def refusal(origin: str, message: str) -> GreenlocError:
    """The refusal of a setting: ``<origin>: <message>``, where ``origin`` names the
    file and table (and the line, where known) or ``command line``."""
    return GreenlocError(f"{origin}: {message}")


def validation_refusal(exc: pydantic.ValidationError) -> GreenlocError:
    """The first refusal of a failed validation: a key's own :class:`GreenlocError` as
    it was raised, else pydantic's text after the key's place."""
    first = exc.errors(include_url=False)[0]
    error = (first.get("ctx") or {}).get("error")
    if isinstance(error, GreenlocError):
        return error
    return GreenlocError(f"{'.'.join(map(str, first['loc'])) or 'settings'}: {first['msg']}")


# ----------------------------------------------------------------------------- ranges


def _number_text(value: float) -> str:
    """A bound as the docs and messages show it: ``10^6`` for large powers of ten."""
    if float(value).is_integer() and abs(value) >= 10_000:
        digits = str(int(abs(value)))
        if digits.rstrip("0") == "1":
            return f"{'-' if value < 0 else ''}10^{len(digits) - 1}"
        return digits if value > 0 else f"-{digits}"
    return f"{value:g}"


class Rule(abc.ABC):
    """A range: what it accepts, how the docs and messages say it. A rule with a
    ``typed(name, value)`` method reads the value itself (its type and its words),
    instead of the key's type check."""

    @abc.abstractmethod
    def contains(self, value: Any) -> bool:
        """Whether ``value`` (of the key's type) is in the range."""

    @abc.abstractmethod
    def text(self, integer: bool) -> str:
        """The range as the docs show it."""

    @abc.abstractmethod
    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""

    def refused(self, name: str, value: Any, integer: bool) -> str:
        """The message for ``value`` of key ``name`` outside the range."""
        return f"{name} must be {self.requirement(integer)}, got {shown(value)}"


class Typed(Rule):
    """A rule that reads the value itself (its ``typed(name, value)`` refuses, in the
    format's own words, what is not of its kind or out of its range): it holds whatever
    ``typed`` returns, and a value must be what its text says."""

    @abc.abstractmethod
    def typed(self, name: str, value: Any) -> Any:
        """The value as the key holds it, or the refusal naming ``name``."""

    def contains(self, value: Any) -> bool:
        """Always: :meth:`typed` refused what is out of range."""
        return True

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return self.text(integer)


@dataclass(frozen=True)
class Interval(Rule):
    """Finite numbers from ``low`` to ``high``, each end included unless open."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` (finite) lies in the interval."""
        if isinstance(value, float) and not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def text(self, integer: bool) -> str:
        """``1..64`` for integers, ``(0, 1]`` for real numbers."""
        low, high = _number_text(self.low), _number_text(self.high)
        if integer:
            return f"{low}..{high}"
        return f"{'(' if self.low_open else '['}{low}, {high}{')' if self.high_open else ']'}"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message (``>= 1 and <= 64``, ``in (0, 1]``)."""
        if integer:
            return f">= {_number_text(self.low)} and <= {_number_text(self.high)}"
        return f"in {self.text(False)}"


@dataclass(frozen=True)
class OneOf(Rule):
    """One of a few names."""

    choices: tuple[str, ...]

    def contains(self, value: str) -> bool:
        """Whether ``value`` is one of the choices."""
        return value in self.choices

    def text(self, integer: bool) -> str:
        """The choices, comma-separated."""
        return ", ".join(self.choices)

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return f"one of {self.text(integer)}"


@dataclass(frozen=True)
class Name(Rule):
    """A name of 1 to ``max_length`` ASCII letters, digits, ``-``, ``_`` and ``also``."""

    max_length: int
    also: str = ""

    def contains(self, value: str) -> bool:
        """Whether ``value`` is such a name."""
        allowed = "-_" + self.also
        return 0 < len(value) <= self.max_length and all(
            ch.isascii() and (ch.isalnum() or ch in allowed) for ch in value)

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        extra = "".join(f", '{ch}'" for ch in self.also)
        return f"1 to {self.max_length} letters, digits, '-', '_'{extra}"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return f"a name of {self.text(integer)}"


@dataclass(frozen=True)
class Flag(Rule):
    """``true`` or ``false``."""

    def contains(self, value: bool) -> bool:
        """Always (the type is checked before)."""
        return True

    def text(self, integer: bool) -> str:
        """The two values."""
        return "true or false"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return "true or false"


@dataclass(frozen=True, eq=False)
class NamesOf(Rule):
    """One of the names of a registry, read when a value is checked (so a name
    registered after the range was made is accepted)."""

    registry: Mapping[str, Any]

    def contains(self, value: str) -> bool:
        """Whether ``value`` is a registered name."""
        return value in self.registry

    def text(self, integer: bool) -> str:
        """The registered names, comma-separated."""
        return ", ".join(self.registry)

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return f"one of {self.text(integer)}"


@dataclass(frozen=True)
class Options(Rule):
    """A table of named plain values (numbers, strings, true or false), checked by
    the component that takes them (an update method's own options)."""

    what: str = "options"

    def contains(self, value: Mapping[str, Any]) -> bool:
        """Always (the names and value types are checked before)."""
        return True

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return f"a table of {self.what}"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return self.text(integer)


# ----------------------------------------------------------------------------- keys


@dataclass(frozen=True)
class Reading:
    """Where the values being validated came from: key -> ``origin`` (a file's table or
    ``command line``); with ``parse`` their text is parsed, and with ``name_origin`` a
    value out of range is refused naming its origin too."""

    origins: Mapping[str, str]
    name_origin: bool = True
    parse: bool = True


@dataclass(frozen=True)
class Key:
    """A setting's type, range and doc: the metadata of a field of a :func:`settings`
    model (``alpha: Annotated[float, Key(float, Interval(0, 1), "learning rate")]``).

    Attributes
    ----------
    kind : type
        ``int``, ``float``, ``str``, ``bool`` or ``dict`` (a table): the value's type,
        or its items'.
    range : Interval, OneOf, NamesOf, Name, Flag or Options
        The values it (or each item) accepts.
    doc : str
        What the setting is, in a few words (the docs' tables and the option's help).
    many : bool
        A list (a TOML array, or comma-separated on the command line): its items
        are distinct.
    min_items : int
        The fewest items a list needs (0: it may be empty).
    optional : bool
        None is a value too (the setting is off; a file leaves the key out).
    """

    kind: type
    range: Rule
    doc: str = ""
    many: bool = False
    min_items: int = 1
    optional: bool = False

    @property
    def type_text(self) -> str:
        """The type as the docs show it (``int``, ``list of float``, ``table``; a rule
        that reads a list itself says so)."""
        if hasattr(self.range, "type_text"):
            return str(self.range.type_text)
        name = "table" if self.kind is dict else self.kind.__name__
        return f"list of {name}" if self.many else name

    @property
    def range_text(self) -> str:
        """The range as the docs show it."""
        text = self.range.text(self.kind is int)
        if self.many:
            text += "; distinct items" + ("; may be empty" if not self.min_items else "")
        return text

    def check(self, name: str, value: Any) -> Any:
        """``value`` of the right type (a tuple for a list, float for a real number),
        or a :class:`GreenlocError` that names ``name`` and the range."""
        if value is None and self.optional:
            return None
        typed = getattr(self.range, "typed", self._typed)
        if not self.many:
            item = typed(name, value)
            if not self.range.contains(item):
                raise GreenlocError(self.range.refused(name, item, self.kind is int))
            return item
        if isinstance(value, str) or not isinstance(value, tuple | list):
            raise GreenlocError(f"{name} must be a list of {self.kind.__name__}, "
                                f"got {shown(value)}")
        items = tuple(typed(f"{name} values", v) for v in value)
        if len(items) < self.min_items:
            raise GreenlocError(f"{name} needs at least one value")
        bad = [v for v in items if not self.range.contains(v)]
        if bad:
            if isinstance(self.range, OneOf | NamesOf):
                raise GreenlocError(f"unknown {name} {shown(bad)}; choose from "
                                    f"{self.range.text(False)}")
            raise GreenlocError(f"{name} values must be {self._requirement()}, "
                                f"got {shown(bad)}")
        twice = sorted({v for v in items if items.count(v) > 1}, key=items.index)
        if twice:
            raise GreenlocError(f"{name} lists {', '.join(map(shown, twice))} more than once: "
                                f"{shown(list(items))}; give each value once")
        return items

    def parse(self, value: Any) -> Any:
        """A value read from a file or the command line in the key's type: text parsed,
        a list a TOML array or comma-separated text with no empty item (the range is
        :meth:`check`'s). Raises TypeError, ValueError or OverflowError."""
        if self.many:
            return tuple(_scalar(self.kind, v) for v in _items(value))
        return _scalar(self.kind, value)

    def __get_pydantic_core_schema__(self, source: Any,
                                     handler: pydantic.GetCoreSchemaHandler
                                     ) -> core_schema.CoreSchema:
        """Pydantic validates the field with :meth:`validate`."""
        return core_schema.with_info_plain_validator_function(self.validate)

    def validate(self, value: Any, info: core_schema.ValidationInfo) -> Any:
        """The field's value checked: parsed first when :func:`read` reads it from a
        source, each refusal then naming the source."""
        name = info.field_name or ""
        reading = (info.context or {}).get(_CONTEXT)
        if not isinstance(reading, Reading) or name not in reading.origins:
            return self.check(name, value)
        origin = reading.origins[name]
        try:
            parsed = self.parse(value) if reading.parse else value
        except (TypeError, ValueError, OverflowError) as exc:
            raise refusal(origin, f"bad value for {name!r}: {shown(value)} ({exc})") from None
        if not reading.name_origin:
            return self.check(name, parsed)
        try:
            return self.check(name, parsed)
        except GreenlocError as exc:
            raise refusal(origin, str(exc)) from None

    def _requirement(self) -> str:
        return self.range.requirement(self.kind is int)

    def _typed(self, name: str, value: Any) -> Any:
        kind = self.kind
        if kind is dict:
            return _table(name, value)
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
        elif kind is float:
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        else:
            ok = isinstance(value, str)
        if not ok:
            what = {bool: "true or false", int: "an integer", float: "a number"}.get(
                kind, "a string")
            raise GreenlocError(f"{name} must be {what}, got {shown(value)}")
        if kind is float:
            try:
                return float(value)
            except OverflowError:  # an integer beyond any float: out of every range
                raise GreenlocError(f"{name} must be {self._requirement()}, "
                                    f"got {shown(value)}") from None
        return int(value) if kind is int else value


@dataclass(frozen=True)
class Composed:
    """The metadata of a field that holds another settings model, whose keys (but
    ``hidden``) are read from the same table as the model's own; ``docs`` says what
    some of them are in this table, where their owner's words would not."""

    hidden: tuple[str, ...] = ()
    docs: Mapping[str, str] = dataclasses.field(default_factory=dict)


# ----------------------------------------------------------------------------- models

_CONFIG = pydantic.ConfigDict(extra="forbid", arbitrary_types_allowed=True)


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field,))
def settings(cls: type[T]) -> type[T]:
    """A frozen pydantic dataclass of settings: each field's :class:`Key` checked when
    one is built, a refusal raised as the key's :class:`GreenlocError` (after
    ``<settings_table>: `` when the class names its table so)."""
    model = pydantic.dataclasses.dataclass(frozen=True, config=_CONFIG)(cls)
    init = model.__init__
    table = getattr(model, "settings_table", None)

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        try:
            init(self, *args, **_folded(model, kwargs))
        except pydantic.ValidationError as exc:
            error = validation_refusal(exc)
            raise (error if table is None else refusal(table, str(error))) from None

    model.__init__ = __init__  # type: ignore[method-assign]
    model.__greenloc_settings__ = True  # type: ignore[attr-defined]
    return model  # type: ignore[return-value]


def _folded(cls: type, kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with the keys of a held model (``seed=3`` for a study) moved into it:
    ``SimulationConfig(seed=3)`` holds ``ControllerSettings(seed=3)``."""
    out = dict(kwargs)
    for name, _, model, composed in _parts(cls):
        if model is None:
            continue
        inner = {k: out.pop(k) for k in list(out)
                 if k in flat_keys(model) and k not in composed.hidden}
        if inner:
            fields = cls.__pydantic_fields__  # type: ignore[attr-defined]
            held: Any = out.get(name, fields[name].default)
            out[name] = dataclasses.replace(held, **inner)
    return out


def _is_model(kind: Any) -> bool:
    return isinstance(kind, type) and bool(getattr(kind, "__greenloc_settings__", False))


def _parts(cls: type) -> list[tuple[str, Key | None, type | None, Composed]]:
    """(name, key, composed model, its composition) of each field, in declaration
    order."""
    if cls not in _PARTS:
        _PARTS[cls] = _field_parts(cls)
    return _PARTS[cls]


def _field_parts(cls: type) -> list[tuple[str, Key | None, type | None, Composed]]:
    out = []
    for name, info in cls.__pydantic_fields__.items():  # type: ignore[attr-defined]
        key = next((m for m in info.metadata if isinstance(m, Key)), None)
        composed = next((m for m in info.metadata if isinstance(m, Composed)), Composed())
        model = info.annotation if _is_model(info.annotation) else None
        out.append((name, key, model, composed))
    return out


_PARTS: dict[type, list[tuple[str, Key | None, type | None, Composed]]] = {}
_FLAT_KEYS: dict[type, dict[str, Key]] = {}
_ADAPTERS: dict[type, pydantic.TypeAdapter[Any]] = {}


def flat_keys(cls: type) -> dict[str, Key]:
    """Every key of a model's table, in order: its own, and those of the models it
    holds (:class:`Composed`) in their place."""
    if cls not in _FLAT_KEYS:
        _FLAT_KEYS[cls] = _flat_keys(cls)
    return _FLAT_KEYS[cls]


def _flat_keys(cls: type) -> dict[str, Key]:
    out: dict[str, Key] = {}
    for name, key, model, composed in _parts(cls):
        if model is not None:
            out.update({k: dataclasses.replace(v, doc=composed.docs[k]) if k in composed.docs
                        else v for k, v in flat_keys(model).items()
                        if k not in composed.hidden})
        elif key is not None:
            out[name] = key
    return out


def _nested(cls: type, flat: Mapping[str, Any]) -> dict[str, Any]:
    """The flat values of a table as the model's (nested) fields."""
    out: dict[str, Any] = {}
    for name, _, model, composed in _parts(cls):
        if model is not None:
            inner = {k: v for k, v in flat.items()
                     if k in flat_keys(model) and k not in composed.hidden}
            if inner:
                out[name] = _nested(model, inner)
        elif name in flat:
            out[name] = flat[name]
    return out


def flat_values(obj: Any) -> dict[str, Any]:
    """A model's values by key of its table, in :func:`flat_keys` order."""
    out: dict[str, Any] = {}
    for name, _, model, composed in _parts(type(obj)):
        value = getattr(obj, name)
        if model is not None:
            out.update({k: v for k, v in flat_values(value).items()
                        if k not in composed.hidden})
        else:
            out[name] = value
    return out


def _adapter(cls: type) -> pydantic.TypeAdapter[Any]:
    if cls not in _ADAPTERS:
        _ADAPTERS[cls] = pydantic.TypeAdapter(cls)
    return _ADAPTERS[cls]


def renamed(values: Mapping[str, Any], aliases: Mapping[str, str], origin: str
            ) -> dict[str, Any]:
    """``values`` with each old key name of ``aliases`` replaced by its key."""
    out = dict(values)
    for old, new in aliases.items():
        if old in out:
            if new in out:
                raise refusal(origin, f"give {new} or its old name {old}, not both")
            out[new] = out.pop(old)
    return out


def read(cls: type[T], sources: Iterable[tuple[Mapping[str, Any], str]], *,
         aliases: Mapping[str, str] | None = None, name_origin: bool = True,
         parse: bool = True) -> tuple[T, dict[str, str]]:
    """A model from its sources, each ``(values, origin)``, a later one's keys over an
    earlier one's, and the origin of each key given.

    Each source's keys must be keys of the model's table (``aliases``: old names, still
    read); its values are parsed (text from the command line, a number for a float) and
    checked (``parse`` False: taken as they are, a file's values only). A refusal names
    the value's origin (with ``name_origin`` False, a value out of range is refused
    without it, as the studies' configs are).
    """
    known = list(flat_keys(cls))
    values: dict[str, Any] = {}
    origins: dict[str, str] = {}
    for given, origin in sources:
        given = renamed(given, aliases or {}, origin)
        unknown = sorted(set(given) - set(known), key=str)
        if unknown:
            raise refusal(origin, f"unknown key(s) {', '.join(map(str, unknown))}; valid "
                                  f"keys: {', '.join(known)}")
        values.update(given)
        origins.update(dict.fromkeys(given, origin))
    context = {_CONTEXT: Reading(origins, name_origin, parse)}
    try:
        obj: T = _adapter(cls).validate_python(_nested(cls, values), context=context)
    except pydantic.ValidationError as exc:
        raise validation_refusal(exc) from None
    return obj, origins


# ----------------------------------------------------------------------------- docs


def default_text(value: Any) -> str:
    """A default as the docs' tables show it (``none`` for an empty list or table)."""
    if isinstance(value, dict):
        return "none" if not value else ", ".join(f"{k} = {v}" for k, v in value.items())
    if isinstance(value, tuple):
        return ", ".join(map(default_text, value)) if value else "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def markdown_table(cls: type, notes: Mapping[str, str] | None = None,
                   skip: Sequence[str] = (), defaults: Mapping[str, str] | None = None) -> str:
    """The docs' table of a model's keys: key, type, default, range and doc, in order;
    ``notes`` adds words after a key's doc (an old name it is read by, say), ``defaults``
    says some defaults in words (one that depends on other keys); a key without a
    default reads ``required``."""
    default_texts = {**_default_texts(cls), **(defaults or {})}
    rows = ["| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for name, key in flat_keys(cls).items():
        if name in skip:
            continue
        doc = key.doc + (notes or {}).get(name, "")
        rows.append(f"| `{name}` | {key.type_text} | {default_texts[name]} | "
                    f"{key.range_text} | {doc} |")
    return "\n".join(rows)


def _default_texts(cls: type) -> dict[str, str]:
    """Each key's default as the docs show it (``required`` for a key without one)."""
    fields = cls.__pydantic_fields__  # type: ignore[attr-defined]
    if not any(info.is_required() for info in fields.values()):
        return {k: default_text(v) for k, v in flat_values(cls()).items()}
    return {name: "required" if info.is_required() else default_text(info.default)
            for name, info in fields.items()}


def replace_block(text: str, name: str, block: str) -> str:
    """``text`` with the lines between ``<!-- settings: name -->`` and
    ``<!-- end settings -->`` replaced by ``block``."""
    start, end = f"<!-- settings: {name} -->", "<!-- end settings -->"
    head, found, rest = text.partition(start + "\n")
    if not found or end not in rest:
        raise GreenlocError(f"no {start} ... {end} block to fill")
    return f"{head}{start}\n{block}\n{end}{rest.split(end, 1)[1]}"


# ----------------------------------------------------------------------------- parsing


def _items(value: Any) -> list[Any]:
    """The items of a list value: a comma-separated string, a TOML array or one item."""
    if isinstance(value, str):
        if not value.strip():
            return []
        items = value.split(",")
        if any(not item.strip() for item in items):
            raise ValueError("an empty item between commas")
        return items
    if isinstance(value, list | tuple):
        return list(value)
    if isinstance(value, dict):
        raise TypeError("expected a list, not a table")
    return [value]


def _table(name: str, value: Any) -> dict[str, Any]:
    """A table of plain values, as a dict."""
    if not isinstance(value, Mapping):
        raise GreenlocError(f"{name} must be a table, got {shown(value)}")
    for key, item in value.items():
        if not isinstance(key, str) or isinstance(item, list | tuple | Mapping) or \
                not isinstance(item, bool | int | float | str):
            raise GreenlocError(f"{name} must map names to numbers, strings or true/false, "
                                f"got {shown(key)} = {shown(item)}")
    return dict(value)


def _scalar(kind: type, value: Any) -> Any:
    if kind is dict:
        if isinstance(value, Mapping):
            return dict(value)
        raise TypeError("expected a table (set it in the config file)")
    if isinstance(value, str):
        value = value.strip()
    if isinstance(value, list | dict):
        raise TypeError("expected one value, not a list or table")
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise ValueError("expected true or false")
    if kind is int:
        if isinstance(value, bool):
            raise ValueError("expected an integer")
        if isinstance(value, float) and not value.is_integer():
            raise ValueError("expected an integer")
        return int(value)
    if kind is float:
        if isinstance(value, bool):
            raise ValueError("expected a number")
        return float(value)
    return str(value)

