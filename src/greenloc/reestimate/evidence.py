"""What an update method learns from, and the interface every method implements.

An update method takes the current model and the evidence of one play in S1
(the play's RSS, the hard oracle labels, the weak sensors' log-likelihoods) and
returns the re-estimated model. A method may keep state between plays (a step
size that decays, a running estimate); :meth:`UpdateMethod.get_state` and
:meth:`UpdateMethod.set_state` expose it as named arrays so that the localiser
can checkpoint it with the model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from greenloc.geometry import NO_LABEL
from greenloc.hmm import GaussianHMM

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class PlayEvidence:
    """What one play in S1 offers for learning (no ground truth).

    Attributes
    ----------
    rss_dbm : ndarray (T, M)
        The play's RSS, NaN where an AP heard nothing.
    oracle_states : ndarray (T,)
        Location reported by a hard oracle at each step, ``NO_LABEL`` where none.
    weak_loglik : ndarray (T, N) or None
        Weak sensors' log-likelihood of each location, 0 where silent.
    """

    rss_dbm: FloatArray
    oracle_states: IntArray
    weak_loglik: FloatArray | None = None

    @property
    def has_labels(self) -> bool:
        """Whether any step carries a hard oracle label."""
        return bool((self.oracle_states != NO_LABEL).any())


class UpdateMethod(Protocol):
    """Re-estimates a model from one play's oracle evidence.

    A method that forgets over time may also define ``elapse(model) -> GaussianHMM``:
    the localiser calls it after a play it does not learn from (the adaptive update's
    ``forget_every = "play"``).
    """

    name: ClassVar[str]

    def update(self, model: GaussianHMM, evidence: PlayEvidence) -> GaussianHMM:
        """The re-estimated model (``model`` itself left unchanged)."""
        ...

    def options(self) -> dict[str, Any]:
        """The constructor options as plain data: ``make_update_method(name, **options)``
        builds the same method."""
        ...

    def get_state(self) -> dict[str, NDArray[Any]]:
        """The method's state between plays as named arrays (empty when stateless)."""
        ...

    def set_state(self, state: Mapping[str, NDArray[Any]]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        ...
