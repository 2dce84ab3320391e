"""MQTT topics: templates with named levels, and the devices the service localises."""

from __future__ import annotations

import fnmatch

from greenloc.errors import GreenlocError


class Template:
    """A topic template: literal levels and named placeholders, one level each.

    Parameters
    ----------
    template : str
        Levels separated by ``/``; a level ``{name}`` is a placeholder
        (``espresense/devices/{device}/{node}``).
    """

    def __init__(self, template: str) -> None:
        self.text = template
        self.levels = template.split("/")
        self.slots = {lv[1:-1]: i for i, lv in enumerate(self.levels)
                      if lv.startswith("{") and lv.endswith("}")}
        self._literal = [(i, lv) for i, lv in enumerate(self.levels) if i not in
                         self.slots.values()]

    def match(self, parts: list[str]) -> dict[str, str] | None:
        """The placeholders' values for a topic split at ``/``, or None."""
        if len(parts) != len(self.levels):
            return None
        for i, lv in self._literal:
            if parts[i] != lv:
                return None
        return {name: parts[i] for name, i in self.slots.items()}

    def fill(self, **values: str) -> str:
        """The topic with the placeholders filled (``+`` subscribes to any)."""
        return "/".join(values[lv[1:-1]] if i in self.slots.values() else lv
                        for i, lv in enumerate(self.levels))


def filter_matches(topic_filter: str, topic: str) -> bool:
    """Whether an MQTT topic filter (``+``: one level, ``#`` last: this level and all
    below, or none) matches the topic name ``topic``."""
    levels, parts = topic_filter.split("/"), topic.split("/")
    for i, level in enumerate(levels):
        if level == "#":
            return True
        if i >= len(parts) or level not in ("+", parts[i]):
            return False
    return len(levels) == len(parts)


def filters_overlap(first: str, second: str) -> bool:
    """Whether some topic name matches both MQTT topic filters (``+``, ``#``)."""
    a, b = first.split("/"), second.split("/")
    for x, y in zip(a, b, strict=False):
        if "#" in (x, y):
            return True
        if x != y and "+" not in (x, y):
            return False
    longer = a if len(a) > len(b) else b
    return len(a) == len(b) or (len(longer) == min(len(a), len(b)) + 1 and longer[-1] == "#")


class DeviceFilter:
    """The devices to localise: ids or ``fnmatch`` patterns (``*``: any).

    Parameters
    ----------
    patterns : tuple of str
        Device ids, or patterns; at least one.
    """

    def __init__(self, patterns: tuple[str, ...]) -> None:
        if not patterns:
            raise GreenlocError("no device to localise: pass --device ID (repeatable, a "
                                "comma-separated list, or '*' for any) or list devices in "
                                "the deployment's [live] table")
        self.patterns = patterns
        self.literal = not any(ch in p for p in patterns for ch in "*?[")
        self._ids = set(patterns) if self.literal else set()
        self._seen: dict[str, bool] = {}

    def __call__(self, device: str) -> bool:
        """Whether ``device`` is one of ours."""
        if self.literal:
            return device in self._ids
        hit = self._seen.get(device)
        if hit is None:
            hit = any(fnmatch.fnmatchcase(device, p) for p in self.patterns)
            if len(self._seen) < 100_000:
                self._seen[device] = hit
        return hit
