"""Action-selection policies over one state's row of Q values.

A policy maps the Q row of the current state, ``q_values`` of shape
``(n_actions,)``, to a distribution over actions (:meth:`Policy.probabilities`)
and draws one action from that same distribution (:meth:`Policy.select`) with a
caller-supplied :class:`numpy.random.Generator`. The two methods always agree:
the empirical frequencies of :meth:`~Policy.select` converge to
:meth:`~Policy.probabilities`.

Ties among maximising actions are broken uniformly at random by every policy
that has a notion of "the greedy action" (:class:`Greedy`,
:class:`EpsilonGreedy`).
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from numbers import Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError

FloatArray = NDArray[np.float64]

__all__ = [
    "POLICY_NAMES",
    "EpsilonGreedy",
    "Greedy",
    "Policy",
    "Softmax",
    "make_policy",
]


def _as_q_row(q_values: ArrayLike) -> FloatArray:
    """Validate one state's Q row: 1-D, non-empty, finite floats."""
    try:
        q = np.asarray(q_values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GreenlocError(f"q_values must be a 1-D array of numbers: {exc}") from exc
    if q.ndim != 1 or q.shape[0] == 0:
        raise GreenlocError(
            f"q_values must be a non-empty 1-D array (one value per action), "
            f"got shape {q.shape}"
        )
    if not np.isfinite(q).all():
        raise GreenlocError("q_values must be finite (no NaN or infinity)")
    return q


def _maximisers(q: FloatArray) -> list[int]:
    """Indices of the actions whose Q value equals the row maximum, in order (a row
    has a handful of actions: Python's own floats are quicker than array calls)."""
    values = q.tolist()
    top = max(values)
    return [i for i, v in enumerate(values) if v == top]


def _greedy_pick(q: FloatArray, rng: np.random.Generator) -> int:
    """A maximiser of ``q``, uniform among several (no draw when it is unique)."""
    best = _maximisers(q)
    if len(best) == 1:
        return best[0]
    return best[int(rng.integers(len(best)))]


def check_real(name: str, value: object) -> float:
    """A finite real number (bools rejected), as a float."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise GreenlocError(f"{name} must be a real number, got {value!r}")
    result = float(value)
    if not math.isfinite(result):
        raise GreenlocError(f"{name} must be finite, got {value!r}")
    return result


class Policy(ABC):
    """Base class of action-selection policies.

    Subclasses define :attr:`name` (the string accepted by :func:`make_policy`),
    :meth:`probabilities` and :meth:`select`, and must be picklable (agents
    holding them are sent to worker processes).
    """

    name: ClassVar[str]

    def probabilities(self, q_values: ArrayLike) -> FloatArray:
        """Action distribution for one state's Q row.

        Parameters
        ----------
        q_values : array_like of shape (n_actions,)
            Finite Q values of the current state.

        Returns
        -------
        ndarray of shape (n_actions,)
            Non-negative probabilities summing to 1.
        """
        return self._probabilities(_as_q_row(q_values))

    def select(self, q_values: ArrayLike, rng: np.random.Generator) -> int:
        """Draw one action index from :meth:`probabilities` using ``rng``."""
        return self._select(_as_q_row(q_values), rng)

    @abstractmethod
    def _probabilities(self, q: FloatArray) -> FloatArray:
        """:meth:`probabilities` of a valid row (float64, 1-D, non-empty, finite): what
        an agent hands over from its own table."""

    @abstractmethod
    def _select(self, q: FloatArray, rng: np.random.Generator) -> int:
        """:meth:`select` on a valid row (as :meth:`_probabilities`)."""

    def params(self) -> dict[str, Any]:
        """The constructor parameters: ``make_policy(self.name, **self.params())``
        builds an equal policy."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True)
class Greedy(Policy):
    """Always the action with the largest Q value.

    Ties are broken uniformly at random among the maximisers: with ``k`` actions
    sharing the maximum, each has probability ``1/k``. With a unique maximum no
    random number is drawn.
    """

    name: ClassVar[str] = "greedy"

    def _probabilities(self, q: FloatArray) -> FloatArray:
        best = _maximisers(q)
        probs = np.zeros(q.shape[0])
        probs[best] = 1.0 / len(best)
        return probs

    def _select(self, q: FloatArray, rng: np.random.Generator) -> int:
        return _greedy_pick(q, rng)


@dataclass(frozen=True)
class EpsilonGreedy(Policy):
    """Greedy, except that with probability ``epsilon`` it takes an alternative action.

    Precisely, for ``n`` actions: a greedy action ``g`` is chosen first (uniformly
    at random among the maximisers if several share the maximum); then with
    probability ``1 - epsilon`` the policy returns ``g`` and with probability
    ``epsilon`` it returns an action drawn uniformly from the ``n - 1`` *other*
    actions. With two actions the non-greedy one is taken with probability
    exactly ``epsilon``. With a single action that action is always returned.

    Hence, with ``M`` the set of ``k`` maximisers,
    ``P(a) = eps / (n - 1)`` for ``a`` not in ``M`` and
    ``P(a) = (1 - eps) / k + (k - 1) / k * eps / (n - 1)`` for ``a`` in ``M``.

    Parameters
    ----------
    epsilon : float, default 0.1
        Exploration probability, ``0 <= epsilon <= 1``.
    """

    epsilon: float = 0.1
    name: ClassVar[str] = "epsilon-greedy"

    def __post_init__(self) -> None:
        eps = check_real("epsilon", self.epsilon)
        if not 0.0 <= eps <= 1.0:
            raise GreenlocError(f"epsilon must be in [0, 1], got {self.epsilon!r}")
        object.__setattr__(self, "epsilon", eps)

    def _probabilities(self, q: FloatArray) -> FloatArray:
        n = q.shape[0]
        if n == 1:
            return np.ones(1)
        best = _maximisers(q)
        k = len(best)
        other = self.epsilon / (n - 1)
        probs = np.full(n, other)
        probs[best] = (1.0 - self.epsilon) / k + (k - 1) / k * other
        return probs

    def _select(self, q: FloatArray, rng: np.random.Generator) -> int:
        n = q.shape[0]
        greedy = _greedy_pick(q, rng)
        if n == 1 or rng.random() >= self.epsilon:
            return greedy
        # Uniform over the n - 1 actions other than ``greedy``.
        alternative = int(rng.integers(n - 1))
        return alternative + 1 if alternative >= greedy else alternative


@dataclass(frozen=True)
class Softmax(Policy):
    """Boltzmann exploration: ``P(a) = exp(Q(a)/tau) / sum_b exp(Q(b)/tau)``.

    Computed stably as ``exp((Q(a) - max Q)/tau)`` normalised, so arbitrarily
    large finite Q values never overflow (the maximising action always has an
    unnormalised weight of exactly 1).

    Parameters
    ----------
    tau : float, default 1.0
        Temperature, ``tau > 0``. Small values approach greedy, large ones uniform.
    """

    tau: float = 1.0
    name: ClassVar[str] = "softmax"

    def __post_init__(self) -> None:
        tau = check_real("tau", self.tau)
        if not tau > 0.0:
            raise GreenlocError(f"tau must be > 0, got {self.tau!r}")
        object.__setattr__(self, "tau", tau)

    def _probabilities(self, q: FloatArray) -> FloatArray:
        return np.array(self._shares(q))

    def _shares(self, q: FloatArray) -> list[float]:
        """The probabilities as Python floats (a row has a handful of actions)."""
        # q - max lies in [-inf, 0]: a difference of two huge finite values may
        # overflow to -inf and tiny weights underflow to 0, both correct here (Python's
        # float arithmetic and math.exp raise on neither). The maximiser's weight is
        # exactly 1, so the sum is >= 1; it is summed in order.
        values = q.tolist()
        top = max(values)
        weights = [math.exp((v - top) / self.tau) for v in values]
        total = sum(weights)
        return [w / total for w in weights]

    def _select(self, q: FloatArray, rng: np.random.Generator) -> int:
        probs = self._shares(q)
        cumulative = list(itertools.accumulate(probs))  # summed in order, as np.cumsum
        index = bisect.bisect_right(cumulative, rng.random() * cumulative[-1])
        index = min(index, len(probs) - 1)
        # Guard against landing on a zero-probability action through rounding.
        while probs[index] == 0.0 and index > 0:
            index -= 1
        return index


_POLICIES: dict[str, type[Policy]] = {
    Greedy.name: Greedy,
    EpsilonGreedy.name: EpsilonGreedy,
    Softmax.name: Softmax,
}

#: The names accepted by :func:`make_policy`.
POLICY_NAMES: tuple[str, ...] = tuple(_POLICIES)


def make_policy(name: str, **params: Any) -> Policy:
    """Build a policy from its name and parameters.

    Parameters
    ----------
    name : {"greedy", "epsilon-greedy", "softmax"}
        Case-insensitive; underscores are read as hyphens (``"epsilon_greedy"``).
    **params
        Passed to the policy's constructor (``epsilon=`` for epsilon-greedy,
        ``tau=`` for softmax; greedy takes none).

    Raises
    ------
    GreenlocError
        For an unknown name or parameter, or an invalid parameter value.
    """
    if not isinstance(name, str):
        raise GreenlocError(f"policy name must be a string, one of {list(POLICY_NAMES)}")
    key = name.strip().lower().replace("_", "-")
    try:
        cls = _POLICIES[key]
    except KeyError:
        raise GreenlocError(
            f"unknown policy {name!r}; valid policies are {', '.join(POLICY_NAMES)}"
        ) from None
    try:
        return cls(**params)
    except TypeError as exc:
        raise GreenlocError(f"bad parameters for policy {key!r}: {exc}") from exc
