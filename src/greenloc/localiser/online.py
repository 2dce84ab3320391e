"""The localiser's online estimate: a stretch's windows one at a time, on its current model.

A live service needs each window's estimate as it ends, before the play is over and
learned. :class:`OnlineEstimate` gives it with the engine's
:class:`~greenloc.hmm.FixedLagSmoother` (the filter at lag 0) on the model of the
:class:`~greenloc.localiser.AdaptiveLocaliser` it belongs to, and follows that model:
once the localiser has processed a play (its update may have changed the model), the
next step folds the stretch so far in again on the model as it stands. The caller
never builds a smoother or tells it of a new model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from greenloc.hmm import FixedLagSmoother, GaussianHMM
from greenloc.localiser.core import AdaptiveLocaliser

FloatArray = NDArray[np.float64]


class OnlineEstimate:
    """Each step's posterior ``lag_windows`` steps late, on the localiser's current model.

    Parameters
    ----------
    localiser : AdaptiveLocaliser
        The localiser whose model the estimate follows (not changed).
    lag_windows : int, default 0
        ``L >= 0``: after step ``t`` the estimate of step ``t - L`` given the steps
        ``0..t`` (0: the filtered estimate), as :class:`~greenloc.hmm.FixedLagSmoother`.
    """

    def __init__(self, localiser: AdaptiveLocaliser, lag_windows: int = 0) -> None:
        self._localiser = localiser
        self._smoother = FixedLagSmoother(localiser.model, lag_windows)
        self._model: GaussianHMM = localiser.model
        self._plays = localiser.plays_done
        self._folded: list[int | None] = []
        """The known state of each step of the stretch folded in so far."""

    @property
    def lag_windows(self) -> int:
        """The fixed lag ``L`` in steps."""
        return self._smoother.lag_windows

    def reset(self) -> None:
        """A new stretch (a play): what was not flushed is dropped."""
        self._follow()
        self._smoother.reset()
        self._folded = []

    def step(self, readings: Callable[[int], FloatArray], known: Sequence[int | None]
             ) -> list[tuple[int, FloatArray]]:
        """Fold step ``t = len(known) - 1`` of the stretch in.

        Parameters
        ----------
        readings : callable
            ``readings(k)``: the readings (M,) of step ``k <= t`` as they stand now.
        known : sequence of int or None
            The known state of each step ``0..t`` (a user's correction; None: not
            known). The steps before ``t`` are folded in again, from ``readings``,
            when their known states are not those they were folded in with, when they
            were not folded in here (a stretch taken up mid-way), or when the
            localiser processed a play since they were (its model may have changed).

        Returns
        -------
        list of (int, ndarray (N,))
            The steps whose estimate became final, as
            :meth:`~greenloc.hmm.FixedLagSmoother.step`.
        """
        earlier = list(known[:-1])
        if self._follow() or earlier != self._folded:
            self._smoother.reset()
            for k, state in enumerate(earlier):
                self._smoother.step(readings(k), state)
        self._folded = list(known)
        return self._smoother.step(readings(len(earlier)), known[-1])

    def flush(self) -> list[tuple[int, FloatArray]]:
        """The stretch is over: the steps not yet returned, smoothed on the whole
        stretch, oldest first (:meth:`~greenloc.hmm.FixedLagSmoother.flush`)."""
        self._folded = []
        return self._smoother.flush()

    def _follow(self) -> bool:
        """Onto the localiser's model as it stands; whether that is another one than the
        stretch so far was folded in on (a play processed since, or another model)."""
        localiser = self._localiser
        if localiser.model is self._model and localiser.plays_done == self._plays:
            return False
        self._smoother = FixedLagSmoother(localiser.model, self.lag_windows)
        self._model, self._plays = localiser.model, localiser.plays_done
        return True
