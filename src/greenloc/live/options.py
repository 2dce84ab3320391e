"""The options of ``greenloc replay`` and ``greenloc serve``, declared once.

Each option is a field of a settings model (:mod:`greenloc.settings`) with its
:class:`~greenloc.settings.Key`: its type, its range and a one-line doc. The command
line's options are made from them (``greenloc.cli``), a value is checked when the
options are built (from the command line or in Python) and ``docs/live.md``'s tables
of the options are made from them. The broker's options are the same keys in both
models (:data:`BROKER_KEYS`).

This module is light: the command line imports it to make its options without the
service, the engine or paho.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar

from greenloc.errors import GreenlocError
from greenloc.live.messages import CLOCKS, Clock
from greenloc.localiser.bootstrap import BootstrapRule
from greenloc.settings import Flag, Key, OneOf, Rule, Typed, settings, shown

SPEED_RANGE = (1e-3, 1e6)
"""``--speed``'s bounds, times real time."""
MAX_SYNC_TIMEOUT_S = 3600.0
"""``--sync-timeout``'s bound: the longest a replay waits for the service at a time."""
DEFAULT_RULE = BootstrapRule()
"""The bootstrap's rule when none is given (its defaults)."""


# ----------------------------------------------------------------------------- rules


@dataclass(frozen=True)
class Between(Rule):
    """Real numbers from ``low`` to ``high`` (``low`` excluded if ``low_open``), refused
    in the option's words: ``--speed must be in [0.001, 1e+06] times real time, got 0.0``
    (the key's name as its option, the value as Python prints it)."""

    low: float
    high: float
    unit: str
    low_open: bool = False
    in_help: ClassVar[bool] = True
    """The command's help gives the range."""

    def typed(self, name: str, value: Any) -> float:
        """The value as a float, or the refusal."""
        number = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if not number or not self.contains(float(value)):
            raise GreenlocError(f"--{name.replace('_', '-')} must be "
                                f"{self.requirement(False)}{self.unit}, got {value}")
        return float(value)

    def contains(self, value: float) -> bool:
        """Whether ``value`` (finite) lies in the range."""
        above = value > self.low if self.low_open else value >= self.low
        return math.isfinite(value) and above and value <= self.high

    def text(self, integer: bool) -> str:
        """``[0.001, 1e+06]``, ``(0, 3600]``."""
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return f"in {self.text(integer)}"


@dataclass(frozen=True)
class Text(Rule):
    """Any text, said in the docs as ``what``; ``metavar`` names it in the help."""

    what: str
    metavar: str | None = None

    def contains(self, value: str) -> bool:
        """Always (the key's type is checked before; its user checks the rest)."""
        return True

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return self.what

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return self.what


@dataclass(frozen=True)
class PathTo(Typed):
    """A path (text or a path object, kept as a :class:`~pathlib.Path`) to ``what``;
    whether it exists is for its user to say, in its own words."""

    what: str
    type_text: ClassVar[str] = "path"

    def typed(self, name: str, value: Any) -> Path:
        """The path, or the refusal of anything else."""
        if isinstance(value, str | os.PathLike):
            return Path(value)
        raise GreenlocError(f"{name} must be a path, got {shown(value)}")

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return self.what

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return f"a path to {self.what}"


@dataclass(frozen=True)
class Ids(Typed):
    """Device ids or patterns, each given apart or several comma-separated (an empty
    item left out): a tuple of them. Each is checked by the service against the topic
    rules, in its turn."""

    type_text: ClassVar[str] = "list of str"
    metavar: ClassVar[str] = "ID"
    multiple: ClassVar[bool] = True
    """The option is repeatable (its values joined by commas)."""

    def typed(self, name: str, value: Any) -> tuple[str, ...]:
        """The ids, stripped, in order."""
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, list | tuple) or not all(isinstance(i, str) for i in items):
            raise GreenlocError(f"{name} must be device ids, got {shown(value)}")
        return tuple(d.strip() for item in items for d in item.split(",") if d.strip())

    def text(self, integer: bool) -> str:
        """The rule, in words."""
        return "device ids or fnmatch patterns, one topic level each ('*': any)"


# ----------------------------------------------------------------------------- keys

BROKER_KEYS: dict[str, Key] = {
    "broker": Key(str, Text("mqtt://HOST:PORT, or mqtts://HOST:PORT (TLS)", "URL"),
                  "the broker: mqtt://HOST:PORT, or mqtts://HOST:PORT for TLS"),
    "username": Key(str, Text("a user name"), "the broker's user name", optional=True),
    "password_file": Key(Path, PathTo("a file"), "the file whose first line is the password",
                         optional=True),
    "insecure": Key(bool, Flag(), "connect without credentials (a broker taking anonymous "
                                  "clients)"),
    "ca_file": Key(Path, PathTo("a PEM file"), "CA certificate(s) to check a mqtts:// broker "
                                               "with (none: the system's)", optional=True),
}
"""The broker's options, the same keys in :class:`ReplayOptions` and
:class:`ServeOptions`."""


@settings
class ReplayOptions:
    """What ``greenloc replay`` was asked for: the recording, the device it is sent as,
    the pace, the waits for the service, the answers to the switches, the broker."""

    recording: Annotated[Path, Key(Path, PathTo("a recording folder"), "the recording "
                                                                       "folder to replay")]
    deployment: Annotated[Path, Key(Path, PathTo("a deployment.toml"), "the recording's "
                                    "deployment.toml (its [live] topics and switches)")]
    broker: Annotated[str, BROKER_KEYS["broker"]]
    device: Annotated[str, Key(str, Text("a device id", "ID"), "the device id to send as")]
    speed: Annotated[float, Key(float, Between(*SPEED_RANGE, " times real time"),
                                "times real time (100: a minute in 0.6 s)")] = 1.0
    username: Annotated[str | None, BROKER_KEYS["username"]] = None
    password_file: Annotated[Path | None, BROKER_KEYS["password_file"]] = None
    insecure: Annotated[bool, BROKER_KEYS["insecure"]] = False
    ca_file: Annotated[Path | None, BROKER_KEYS["ca_file"]] = None
    sync: Annotated[bool, Key(bool, Flag(), "wait for the service at each play's end (and "
                                            "first for it to be online)")] = True
    sync_timeout: Annotated[float, Key(float, Between(0.0, MAX_SYNC_TIMEOUT_S, " seconds",
                                                      low_open=True),
                                       "seconds to wait for the service at a time (online, "
                                       "each play's record)")] = 30.0
    answer: Annotated[bool, Key(bool, Flag(), "answer the switches' commands on their state "
                                              "topics, in the place of the real Frigate or "
                                              "plugs")] = True


@settings
class ServeOptions:
    """What ``greenloc serve`` was asked for: the deployment, the model (or the
    bootstrap's rule), the state folder, the clock, the devices, the broker."""

    deployment: Annotated[Path, Key(Path, PathTo("a deployment.toml"), "the deployment.toml "
                                    "(its [live] and [controller] tables)")]
    broker: Annotated[str, BROKER_KEYS["broker"]]
    state: Annotated[Path, Key(Path, PathTo("a folder"), "the state folder: checkpoints, "
                                                         "journal, plays.csv (resumed when it "
                                                         "exists)")]
    model: Annotated[Path | None, Key(Path, PathTo("a model folder"), "the model folder of "
                                      "the initial localiser (none: bootstrap the first model "
                                      "from the oracles, or the state folder's once "
                                      "bootstrapped)", optional=True)] = None
    username: Annotated[str | None, BROKER_KEYS["username"]] = None
    password_file: Annotated[Path | None, BROKER_KEYS["password_file"]] = None
    insecure: Annotated[bool, BROKER_KEYS["insecure"]] = False
    clock: Annotated[Clock, Key(str, OneOf(CLOCKS), "time from the arrival (wall) or from "
                                "each payload's timestamp field (payload, for replays)")
                     ] = "wall"
    devices: Annotated[tuple[str, ...], Key(str, Ids(), "device ids to localise, repeatable "
                                            "or comma-separated, fnmatch patterns ('*': any); "
                                            "none: the [live] table's devices")] = ()
    ca_file: Annotated[Path | None, BROKER_KEYS["ca_file"]] = None
    bootstrap: BootstrapRule = DEFAULT_RULE
    """When a bootstrap (no ``model``) ends."""
    prepare: Callable[[Path], str] | None = None
    """Called with the state folder once the broker has answered, before the engine is
    built (and compiles); the line it returns is logged. The command line points numba's
    cache into the state folder with it."""
