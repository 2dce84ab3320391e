"""The ranges of the update methods' options (:mod:`greenloc.settings` rules), in the words
their refusals have always used: ``room_prior must be positive and finite, got 0``.

Each rule reads the value itself (its ``typed``): a number of another type is refused
as ``must be a number`` (a name as ``must be a str``), a value out of range is refused
as given (``got 0``, not ``got 0.0``), and a real number is kept as a float.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from greenloc.errors import GreenlocError
from greenloc.settings import Rule, shown


def _not_a_number(name: str, value: Any) -> GreenlocError:
    return GreenlocError(f"{name} must be a number, got {shown(value)}")


@dataclass(frozen=True)
class Bounded(Rule):
    """Real numbers from ``low`` to ``high``, each end included unless open; an end at
    ``inf`` that is not open accepts ``inf``. ``words`` says the range in a refusal
    (default ``in [low, high]``); ``label`` names the value there instead of the key."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    words: str = ""
    label: str = ""

    def typed(self, name: str, value: Any) -> float:
        """``value`` as a float, or a refusal: not a number, or out of range."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise _not_a_number(name, value)
        try:
            if self.contains(value):  # type: ignore[arg-type]  # a Real is ordered
                return float(value)
        except OverflowError:  # an integer beyond any float
            pass
        raise GreenlocError(self.refused(name, value, False))

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the range (NaN never does)."""
        if value != value:
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return bool(above and below)

    def text(self, integer: bool) -> str:
        """The range as the docs show it: ``(0, inf]``."""
        return (f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.high_open else ']'}")

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return self.words or f"in {self.text(integer)}"

    def refused(self, name: str, value: Any, integer: bool) -> str:
        """The message for ``value`` of key ``name`` out of range."""
        return f"{self.label or name} must be {self.requirement(integer)}, got {shown(value)}"


@dataclass(frozen=True)
class Count(Rule):
    """Integers from ``low`` to ``high`` (``inf``: no upper end); a float, even a whole
    one, is refused as out of range."""

    low: int
    high: float = math.inf

    def typed(self, name: str, value: Any) -> int:
        """``value`` as it is, or a refusal: not a number, not an integer or out of range."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise _not_a_number(name, value)
        if not isinstance(value, int) or not self.contains(value):
            raise GreenlocError(self.refused(name, value, True))
        return value

    def contains(self, value: int) -> bool:
        """Whether ``value`` lies in the range."""
        return self.low <= value <= self.high

    def text(self, integer: bool) -> str:
        """``1..100``, or ``>= 1`` without an upper end."""
        if math.isinf(self.high):
            return f">= {self.low}"
        return f"{self.low}..{int(self.high)}"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message: ``an integer >= 1 and <= 100``."""
        upper = "" if math.isinf(self.high) else f" and <= {int(self.high)}"
        return f"an integer >= {self.low}{upper}"


@dataclass(frozen=True)
class Choice(Rule):
    """One of a few names, ``words`` saying them in a refusal (default ``one of a,
    b``)."""

    choices: tuple[str, ...]
    words: str = ""

    def typed(self, name: str, value: Any) -> str:
        """``value``, or a refusal: not text, or not one of the names."""
        if not isinstance(value, str):
            raise GreenlocError(f"{name} must be a str, got {shown(value)}")
        if not self.contains(value):
            raise GreenlocError(self.refused(name, value, False))
        return value

    def contains(self, value: str) -> bool:
        """Whether ``value`` is one of the names."""
        return value in self.choices

    def text(self, integer: bool) -> str:
        """The names, comma-separated."""
        return ", ".join(self.choices)

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return self.words or f"one of {self.text(integer)}"


POSITIVE_FINITE = Bounded(0.0, math.inf, low_open=True, high_open=True,
                          words="positive and finite")
"""A pseudo-count that must weigh something: finite and > 0."""
POSITIVE_OR_INF = Bounded(0.0, math.inf, low_open=True, words="positive (or inf)")
"""A pseudo-count or cap that may be infinite (``inf``: unbounded, or not learned)."""
FINITE_NON_NEGATIVE = Bounded(0.0, math.inf, high_open=True, words="finite and >= 0")
"""A finite weight or count that may be 0."""
