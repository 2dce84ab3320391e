"""A device's corrections (``<device>/teach``) not yet learned.

A correction says the wearer was at a location over a span of time. It labels every
window its span overlaps, by the hard oracles' rule (a later correction wins where
spans overlap): the live estimate shows it at once (:mod:`greenloc.live.estimate`),
and the play it falls in learns from it as from a camera's label
(:func:`greenloc.controller.sensing_step`'s ``corrected_states``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from greenloc.home.windows import Windows, interval_counts
from greenloc.live.windowing import PlayData
from greenloc.observations import NO_LABEL


class Corrections:
    """The corrections of one device not yet learned, oldest first."""

    def __init__(self) -> None:
        self.spans: list[tuple[float, float, int]] = []
        """(start, end, location) of each correction."""

    def __bool__(self) -> bool:
        return bool(self.spans)

    def add(self, start_s: float, end_s: float, location: int) -> None:
        """The wearer was at ``location`` from ``start_s`` to ``end_s``."""
        self.spans.append((start_s, end_s, location))

    def labels(self, win: Windows) -> NDArray[np.int64]:
        """(W,) the corrections' location per window of ``win`` (``NO_LABEL`` where
        none; a later correction wins): every window a span overlaps."""
        labels = np.full(win.n, NO_LABEL, dtype=np.int64)
        for start, end, location in self.spans:
            if end <= win.t0_s or start >= win.end_s:
                continue
            hit = interval_counts(win, np.array([max(start, win.t0_s)]),
                                  np.array([min(end, win.end_s)])) > 0
            labels[hit] = location
        return labels

    def of_play(self, data: PlayData) -> NDArray[np.int64]:
        """(W,) the corrections' location per window of the play (:meth:`labels`)."""
        n = data.window_starts.shape[0]
        return self.labels(Windows(t0_s=data.start_s, width_s=(data.end_s - data.start_s) / n,
                                   n=n))

    def take(self, data: PlayData) -> NDArray[np.int64]:
        """The labels of the play being closed (:meth:`of_play`); the corrections that
        end within it are then applied and forgotten."""
        labels = self.of_play(data)
        self.spans = [c for c in self.spans if c[1] > data.end_s]
        return labels
