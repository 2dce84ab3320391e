"""Where the tracking core's results go: the :class:`Sink` protocol that the engine's
:class:`~greenloc.live.outputs.Outputs` implements, and that the tracking core
(:mod:`greenloc.live.tracking`, :mod:`greenloc.live.playends`) reports to."""

from __future__ import annotations

from typing import Any, Protocol

from greenloc.live.actuators import Booking
from greenloc.live.device import DeviceTrack
from greenloc.live.estimate import WindowEstimate


class Sink(Protocol):
    """Where the tracking core's results go."""

    def grid_started(self, origin_s: float) -> None:
        """The play grid begins at ``origin_s`` (the first reading's window)."""
        ...

    def device_added(self, device: str, play: int) -> None:
        """A device first seen, from play ``play``."""
        ...

    def device_returned(self, device: str) -> None:
        """A reading of a device that was away."""
        ...

    def estimate(self, track: DeviceTrack, estimates: list[WindowEstimate],
                 end_s: float) -> None:
        """A window of the device's open play ended at ``end_s``: the live estimates due
        (none, one, or with a lag the play's last ones at its end)."""
        ...

    def play_started(self, play: int, header: dict[str, Any]) -> None:
        """Messages from now on belong to play ``play`` (``header``: the state then)."""
        ...

    def play_closed(self, track: DeviceTrack, record: dict[str, Any],
                    rows: list[dict[str, Any]]) -> None:
        """A device's play was processed: its record and its per-window rows."""
        ...

    def plays_closed(self, play: int, records: list[dict[str, Any]]) -> None:
        """Every device's play ``play`` was processed."""
        ...

    def book(self, play: int, start_s: float, end_s: float) -> Booking:
        """What play ``play`` (``[start_s, end_s)``) is booked from: the oracles' time on as
        their switches confirmed it, the messages lost and the switches unconfirmed."""
        ...
