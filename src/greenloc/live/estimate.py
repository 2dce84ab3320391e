"""A device's live estimate: one message per window of its open play.

:class:`LiveEstimate` turns the localiser's
:class:`~greenloc.localiser.OnlineEstimate` into the estimates the service
publishes: with ``[live] lag_windows`` ``L``, the estimate of the window ``L`` windows
back, smoothed on the windows up to the one that just ended; a play's last ``L``
windows smoothed on the whole play and published during the next play's first ``L``
windows; the user's corrections shown from the window they arrive in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from greenloc.home.windows import Windows
from greenloc.live.corrections import Corrections
from greenloc.live.windowing import RssSums
from greenloc.localiser import AdaptiveLocaliser, OnlineEstimate
from greenloc.observations import NO_LABEL


@dataclass
class WindowEstimate:
    """The live estimate of one window."""

    play: int
    window: int
    time_s: float
    location: int
    probability: float
    probabilities: NDArray[np.float64] | None = None
    """The whole filtering distribution over the locations (None: not kept)."""
    source: str | None = None
    """During the bootstrap, where it comes from: ``"oracle"`` (a hard oracle or a
    correction places the person) or ``"prior"`` (:mod:`greenloc.localiser.prior`)."""


class LiveEstimate:
    """The live estimates of a device's open play, from its localiser's model as it
    stands.

    Parameters
    ----------
    localiser : AdaptiveLocaliser
        The device's localiser.
    """

    def __init__(self, localiser: AdaptiveLocaliser) -> None:
        self._localiser = localiser
        self.online = OnlineEstimate(localiser)
        self._starts: list[float] = []
        """Start of each window of the open play closed so far."""
        self._owed: list[WindowEstimate] = []
        """The last play's last windows, smoothed on the whole play, published one per
        window of the next play."""
        self.live: list[WindowEstimate] = []
        """The estimates made of the open play (and, owed, of the one before)."""

    def close_window(self, play: int, window: int, start_s: float, end_s: float,
                     lag_windows: int, sums: RssSums, corrections: Corrections
                     ) -> list[WindowEstimate]:
        """The estimates due once window ``window`` (``[start_s, end_s)``) of play ``play``
        is over (``sums``: the play's readings): with a lag of ``L`` windows, the
        estimate of the window ``L`` windows back, smoothed on the windows up to this
        one; one per window, always ``L`` windows late (a play's last ``L`` windows are
        smoothed on the whole play at its end and published during the next play's
        first ``L`` windows); none in the device's first ``L`` windows.

        The user's ``corrections`` are known locations: a corrected window's estimate is
        its corrected location (p = 1) and the estimates around it carry on from it; a
        correction of windows already folded in folds the play in again with it. So the
        estimate published at the end of the window a correction arrives in is the
        corrected location: the lagged window's, when the correction's span reaches back
        to it, else the corrected window's own (the older estimates still owed are then
        dropped: they would show the room the user corrected)."""
        if window == 0:
            if self.online.lag_windows != lag_windows:
                self.online = OnlineEstimate(self._localiser, lag_windows)
            self.online.reset()
            self._starts = []
        if len(self._starts) != window:  # the play's first windows not closed here (resumed)
            width_s = end_s - start_s
            self._starts = [start_s - (window - k) * width_s for k in range(window)]
        self._starts.append(start_s)
        known = self._known(end_s, corrections)
        due = [self._estimate(play, k, p) for k, p in
               self.online.step(sums.window_mean, [_state(s) for s in known])]
        if due and known[due[0].window] == NO_LABEL and known[-1] != NO_LABEL:
            due = []  # the lagged window is not corrected, this one is: show it now
        if known[-1] != NO_LABEL and not due:
            self._owed = []
            due = [self._estimate(play, window,
                                  np.eye(len(self._localiser.coords_m))[known[-1]])]
        if window == sums.total.shape[0] - 1:  # the rest, in the next play's windows
            self._owed = [self._estimate(play, k, p) for k, p in self.online.flush()]
            self.live.extend(self._owed)
        elif self._owed:
            due = [self._owed.pop(0), *due]
        self.live.extend(e for e in due if e.play == play)
        return due

    def of_play(self, play: int) -> dict[int, WindowEstimate]:
        """Window -> the live estimate made of it, of play ``play``."""
        return {e.window: e for e in self.live if e.play == play}

    def keep(self, play: int) -> None:
        """Forget the estimates of the plays before ``play``."""
        self.live = [e for e in self.live if e.play == play]

    def drop(self) -> None:
        """Forget every estimate made and owed (the plays before are lost)."""
        self.live = []
        self._owed = []

    def _estimate(self, play: int, window: int, posterior: NDArray[np.float64]
                  ) -> WindowEstimate:
        best = int(posterior.argmax())
        return WindowEstimate(play, window, self._starts[window], best,
                              float(posterior[best]), posterior)

    def _known(self, end_s: float, corrections: Corrections) -> list[int]:
        """The corrections' location of each window closed so far, the last ending at
        ``end_s``: the rule the play learns by (:meth:`Corrections.labels`)."""
        if not corrections:
            return [NO_LABEL] * len(self._starts)
        n = len(self._starts)
        width_s = (end_s - self._starts[0]) / n
        return corrections.labels(Windows(t0_s=self._starts[0], width_s=width_s, n=n)
                                  ).tolist()


def _state(location: int) -> int | None:
    """A known location for the online estimate (None: not known)."""
    return None if location == NO_LABEL else location
