"""The work of a play's end: the home's energy booked and shared, each device's play
processed, the records to the tracking core's sink; and the plays the service missed.

:class:`PlayEnds` is the part of the tracking core (:mod:`greenloc.live.tracking`)
that runs once the clock has passed a play's end: the oracles' time on in the play
comes from the switches' confirmed states (the sink's ``book``) and the energy is
split among the devices (:func:`~greenloc.live.actuators.share_energy`); each device's
play is assembled by the recording reader's rules and is one Algorithm-1 step
(:meth:`~greenloc.live.device.DeviceTrack.close_play`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from numpy.typing import NDArray

from greenloc.energy import deployment_energy_model
from greenloc.home.deployment import Deployment
from greenloc.live.actuators import share_energy
from greenloc.live.device import DeviceTrack
from greenloc.live.sink import Sink
from greenloc.live.windowing import OracleTracker, PlayGrid, assemble_play


class PlayEnds:
    """The plays that ended, processed device by device.

    Parameters
    ----------
    deployment : Deployment
        Locations, access points, oracles.
    sink : Sink
        Takes the records.
    always_on : set of str
        Oracles that are never switched (``[live] exclude``): their energy is booked as
        always on.
    """

    def __init__(self, deployment: Deployment, sink: Sink,
                 always_on: frozenset[str] = frozenset()) -> None:
        self.deployment = deployment
        self.sink = sink
        self.energy = deployment_energy_model(deployment.oracles, len(deployment.ap_names))
        if always_on:  # never switched: active all the time, never started
            self.energy = replace(self.energy, oracles=tuple(
                replace(s, standby_w=s.active_w, switch_on_j=0.0) if s.name in always_on
                else s for s in self.energy.oracles))
        self._records: list[dict[str, Any]] = []
        """Records of the due play's devices processed so far (a play end's work may be
        spread over several calls of :meth:`close`)."""
        self._shares: tuple[int, dict[str, dict[str, Any]]] | None = None
        """The due play and each of its devices' share of its energy (booked once, when
        its first device is processed)."""
        self._due: list[int] = []
        """The plays that ended and wait for :meth:`process`, oldest first."""

    @property
    def due(self) -> bool:
        """Whether ended plays wait for :meth:`process`."""
        return bool(self._due)

    def queue(self, play: int) -> None:
        """Play ``play`` ended: it waits for :meth:`process`."""
        self._due.append(play)

    def process(self, close: Callable[[int, float | None], bool],
                budget_s: float | None = None) -> bool:
        """Process the plays that are over, oldest first, each by ``close(play,
        deadline)`` (:meth:`close` with the tracking core's devices and detections).

        With ``budget_s`` it stops once that much time has gone (after at least one
        device), so that the service can serve the network between devices; call it
        again until it returns True (all done)."""
        deadline = None if budget_s is None else time.monotonic() + budget_s
        while self._due:
            if not close(self._due[0], deadline):
                return False
            self._due.pop(0)
        return True

    def close(self, play: int, tracks: dict[str, DeviceTrack], grid: PlayGrid,
              oracles: OracleTracker, weak_table: NDArray[Any] | None,
              deadline: float | None) -> bool:
        """Process play ``play`` of every device that played it; False when ``deadline``
        (monotonic) passed after at least one device (call again for the rest)."""
        if self._shares is None or self._shares[0] != play:
            self._shares = (play, self._book(play, tracks, grid))
        shares = self._shares[1]
        done_now = 0
        for track in list(tracks.values()):
            if track.closing is None or track.next_play != play:
                continue
            if deadline is not None and done_now and time.monotonic() >= deadline:
                return False
            done_now += 1
            data = assemble_play(self.deployment, grid, play, track.closing, oracles,
                                 weak_table)
            record, rows = track.close_play(data, shares[track.device],
                                            self.deployment.locations)
            self.sink.play_closed(track, record, rows)
            self._records.append(record)
        records, self._records = self._records, []
        self._shares = None
        oracles.prune(grid.play_start(play + 1))
        self.sink.plays_closed(play, records)
        return True

    def gap(self, first: int, play: int, tracks: dict[str, DeviceTrack],
            grid: PlayGrid) -> list[dict[str, Any]]:
        """Plays ``first`` to ``play - 1`` were missed (the service was down): one gap
        record per device, booked, nothing processed; every device goes on from
        ``play``."""
        start, end = grid.play_start(first), grid.play_start(play)
        booking = self.sink.book(first, start, end)
        shares = share_energy(self.energy, end - start, booking, list(tracks), [], False)
        records = []
        for track in tracks.values():
            record = track.gap_record(start, end, shares[track.device])
            track.skip_to(play)
            self.sink.play_closed(track, record, [])
            records.append(record)
        return records

    def _book(self, play: int, tracks: dict[str, DeviceTrack], grid: PlayGrid
              ) -> dict[str, dict[str, Any]]:
        """Each device's share of the home's energy in ``play`` (:func:`share_energy`;
        the home's first booked play is the first that any of its devices played)."""
        players = [t for t in tracks.values() if t.closing is not None and t.next_play == play]
        start, end = grid.play_start(play), grid.play_start(play + 1)
        booking = self.sink.book(play, start, end)
        # a device without readings in the play asked for nothing (it was away)
        return share_energy(self.energy, end - start, booking, [t.device for t in players],
                            [t.device for t in players
                             if t.upcoming_on and t.closing is not None
                             and t.closing.n_packets > 0],
                            not any(t.played for t in tracks.values()))
