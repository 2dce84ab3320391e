"""Starting in a home without a model: the oracles on until they have taught enough.

The bootstrap keeps every oracle on, play by play, and counts the evidence: the
windows holding RSS in which an oracle reports the person at a location (a hard
oracle, a camera or a user's correction; else a weak one, a motion sensor or a
door, when the fit uses the weak sensors). After each play :meth:`BootstrapRule.done`
says whether every location a hard oracle covers has ``min_windows`` of them and
every location only weak oracles cover a quarter of that (:data:`WEAK_SHARE`), or
the bootstrap has lasted ``max_seconds``; then :meth:`BootstrapEvidence.fit` fits the
first model from the plays seen, with :func:`greenloc.localiser.fit_starting_model`
(the one fit: the recordings without labels are fitted from the oracles' evidence),
and the controller takes over. ``greenloc serve`` without ``--model`` and
``greenloc run --bootstrap`` both follow this rule, so that they agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.localiser.fitting import FitSettings, StartingModel, fit_starting_model
from greenloc.observations import NO_LABEL
from greenloc.settings import Key, Typed, settings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MIN_WINDOWS = 120
"""Default windows of evidence each location a hard oracle covers needs."""
MAX_SECONDS = 21_600.0
"""Default longest bootstrap (seconds of the messages' clock): six hours."""
WEAK_SHARE = 0.25
"""A location only weak oracles cover (a motion sensor's room) needs this share of
``min_windows`` (rounded up): on SPHERE, streamed as one, the PIR-only bedroom ``bed1``
has 114 windows of evidence in the eight recordings, so a full minimum of 120 never
ends the bootstrap (``benchmarks/bench_bootstrap.py``)."""
NOT_COVERED, WEAK_COVERED, HARD_COVERED = 0, 1, 2
"""A location's coverage (:func:`covered_locations`)."""
MIN_WINDOWS_RANGE = (1, 1_000_000)
MAX_SECONDS_RANGE = (1.0, 90 * 86_400.0)
"""The accepted ranges (inclusive)."""


@dataclass(frozen=True)
class _Bound(Typed):
    """A bound of the rule, ``low`` to ``high`` (``unit`` after it), refused in the
    rule's words; ``whole``: an integer. The value is kept as given."""

    low: float
    high: float
    whole: bool = False
    unit: str = ""

    def typed(self, name: str, value: Any) -> Any:
        """The value, or a refusal naming the bootstrap's key and its range."""
        kinds = int if self.whole else int | float
        if isinstance(value, bool) or not isinstance(value, kinds) or \
                not (math.isfinite(value) and self.low <= value <= self.high):
            raise GreenlocError(f"the bootstrap's {name} must be {self.requirement(self.whole)}"
                                f"{self.unit}, got {value!r}")
        return value

    def text(self, integer: bool) -> str:
        """The range as the docs show it."""
        return f"[{self.low:g}, {self.high:g}]" if not self.whole else \
            f"[{int(self.low)}, {int(self.high)}]"

    def requirement(self, integer: bool) -> str:
        """What a value must be, for a message."""
        return f"a whole number in {self.text(integer)}" if self.whole else \
            f"in {self.text(integer)}"


@settings
class BootstrapRule:
    """When the bootstrap ends.

    Attributes
    ----------
    min_windows : int
        Windows of evidence (holding RSS) every location a hard oracle covers needs; a
        location only weak oracles cover needs :meth:`weak_windows` of them.
    max_seconds : float
        The bootstrap ends after this long (plays of the oracles on) whatever the
        evidence; the locations short of it are fitted from what they have, or from
        the house-wide prior.
    """

    min_windows: Annotated[int, Key(int, _Bound(*MIN_WINDOWS_RANGE, whole=True), "windows of "
                                    "oracle evidence every oracle-covered location needs "
                                    "before the first model is fitted (a location only weak "
                                    "sensors cover needs a quarter of it)")] = MIN_WINDOWS
    max_seconds: Annotated[float, Key(float, _Bound(*MAX_SECONDS_RANGE, unit=" seconds"),
                                      "the bootstrap ends after this long whatever the "
                                      "evidence")] = MAX_SECONDS

    @property
    def weak_windows(self) -> int:
        """Windows of evidence a location only weak oracles cover needs."""
        return math.ceil(WEAK_SHARE * self.min_windows)

    def required(self, covered: IntArray) -> IntArray:
        """(N,) windows each location needs, from its coverage (:func:`covered_locations`;
        0 for a location no oracle covers)."""
        return np.select([covered == HARD_COVERED, covered == WEAK_COVERED],
                         [self.min_windows, self.weak_windows], 0).astype(np.int64)

    def short(self, counts: IntArray, covered: IntArray) -> NDArray[np.bool_]:
        """(N,) the covered locations still short of their windows."""
        return (covered != NOT_COVERED) & (counts < self.required(covered))

    def done(self, counts: IntArray, covered: IntArray, seconds: float) -> bool:
        """Whether every covered location has its windows (:meth:`required`), or
        ``seconds`` reached ``max_seconds``."""
        enough = bool(covered.any()) and not self.short(counts, covered).any()
        return enough or seconds >= self.max_seconds - 1e-9


def covered_locations(oracles: Sequence[tuple[str, str, Sequence[str]]],
                      locations: Sequence[str], settings: FitSettings) -> IntArray:
    """(N,) each location's coverage from the oracles' ``(name, kind, covers)`` (a
    deployment's ``oracle_info``): :data:`HARD_COVERED` where a hard oracle reports it,
    else :data:`WEAK_COVERED` where a weak one does (unless the fit leaves the weak
    sensors out, ``weak_model="none"``), else :data:`NOT_COVERED`."""
    names = list(locations)
    level = np.full(len(names), NOT_COVERED, dtype=np.int64)
    for _, kind, covers in oracles:
        rows = [names.index(c) for c in covers]
        if kind == "hard":
            level[rows] = HARD_COVERED
        elif settings.weak_model != "none":
            level[rows] = np.maximum(level[rows], WEAK_COVERED)
    return level


def evidence_windows(rss_dbm: FloatArray, hard_states: IntArray, weak_states: IntArray,
                     n_states: int, settings: FitSettings) -> IntArray:
    """(N,) windows holding RSS per location that an oracle reports: the hard state
    where there is one, else the weak one (unless ``weak_model="none"``)."""
    heard = ~np.isnan(rss_dbm).all(axis=1)
    weak = weak_states if settings.weak_model != "none" else np.full_like(weak_states,
                                                                          NO_LABEL)
    state = np.where(hard_states != NO_LABEL, hard_states, weak)
    state = state[heard & (state != NO_LABEL)]
    return np.bincount(state, minlength=n_states).astype(np.int64)


@dataclass
class BootstrapEvidence:
    """The bootstrap's plays, per sequence (a device, a recording), and their evidence.

    Attributes
    ----------
    n_states : int
        Number of locations.
    settings : FitSettings
        The fit's settings (the weak sensors' model decides whether they count).
    rss_dbm, hard_states, weak_states : dict of str to list of arrays
        Per sequence, its plays' RSS (T, M), hard oracles' and weak oracles' states (T,).
    counts : ndarray (N,)
        Windows of evidence per location so far.
    seconds : float
        How long the bootstrap has lasted (its plays' seconds, once per play).
    plays : int
        Plays of the bootstrap so far.
    """

    n_states: int
    settings: FitSettings
    rss_dbm: dict[str, list[FloatArray]] = field(default_factory=dict)
    hard_states: dict[str, list[IntArray]] = field(default_factory=dict)
    weak_states: dict[str, list[IntArray]] = field(default_factory=dict)
    counts: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    seconds: float = 0.0
    plays: int = 0

    def __post_init__(self) -> None:
        if self.counts.shape != (self.n_states,):
            self.counts = np.zeros(self.n_states, dtype=np.int64)

    def add(self, sequence: str, rss_dbm: FloatArray, hard_states: IntArray,
            weak_states: IntArray) -> None:
        """One play of ``sequence``."""
        self.rss_dbm.setdefault(sequence, []).append(np.asarray(rss_dbm, dtype=np.float64))
        self.hard_states.setdefault(sequence, []).append(np.asarray(hard_states, np.int64))
        self.weak_states.setdefault(sequence, []).append(np.asarray(weak_states, np.int64))
        self.counts = self.counts + evidence_windows(rss_dbm, hard_states, weak_states,
                                                     self.n_states, self.settings)

    def play_done(self, play_s: float) -> None:
        """A play of the bootstrap is over (for every sequence in it)."""
        self.plays += 1
        self.seconds += play_s

    def windows(self, locations: Sequence[str], covered: IntArray) -> dict[str, int]:
        """Windows of evidence so far per oracle-covered location (``covered``), by name:
        the bootstrap's progress as ``run --bootstrap`` and ``serve`` report it."""
        return {name: int(n) for name, n, c in zip(locations, self.counts, covered,
                                                   strict=True) if c}

    def sequences(self) -> list[tuple[FloatArray, IntArray, IntArray]]:
        """Per sequence (sorted by name): its plays' RSS, hard and weak states joined."""
        return [(np.concatenate(self.rss_dbm[s]), np.concatenate(self.hard_states[s]),
                 np.concatenate(self.weak_states[s])) for s in sorted(self.rss_dbm)]

    def fit(self, coords_m: ArrayLike | None = None,
            ap_positions_m: Sequence[Sequence[float] | None] | None = None) -> StartingModel:
        """The first model, fitted from the plays' oracle evidence (no labels); with the
        locations' ``coords_m`` and the APs' positions (a deployment's), the fit's
        path-loss prior for the locations no oracle covers."""
        return fit_sequences(self.sequences(), self.n_states, self.settings, coords_m,
                             ap_positions_m)


def fit_sequences(sequences: Sequence[tuple[FloatArray, IntArray, IntArray]], n_states: int,
                  settings: FitSettings, coords_m: ArrayLike | None = None,
                  ap_positions_m: Sequence[Sequence[float] | None] | None = None
                  ) -> StartingModel:
    """The first model from :meth:`BootstrapEvidence.sequences` (a copy, so that a thread
    can fit it while the bootstrap goes on): the oracles' evidence, no labels."""
    if not sequences:
        raise GreenlocError("the bootstrap has no play to fit on")
    return fit_starting_model([x for x, _, _ in sequences],
                              [np.full(h.shape, NO_LABEL, dtype=np.int64)
                               for _, h, _ in sequences],
                              [w for _, _, w in sequences], n_states, settings,
                              oracle_states=[h for _, h, _ in sequences], coords_m=coords_m,
                              ap_positions_m=ap_positions_m)
