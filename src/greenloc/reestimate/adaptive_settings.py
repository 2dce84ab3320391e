"""The adaptive update's settings, their defaults and their checks (the method itself:
:mod:`greenloc.reestimate.adaptive`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from greenloc.errors import GreenlocError

HEAR_ROOM_PRIOR = math.inf
"""Default of ``hear_room_prior`` (chosen by cross-validation: ``docs/adaptation.md``
section 11)."""
PLAY_MASS_CAP = 30.0
"""Default of ``play_mass_cap``: a 60-window play gives a (room, AP) pair 20 effective
readings, where the cap of 100 gave it 37.5. On SPHERE a play's readings are worth
about 4 independent ones (their within-play variance against the spread of the play
means); caps of 10 and 30 score alike on the sequential protocol, and 30 keeps more of
what one recording can teach in scenario L. Chosen with :data:`WEAK_WEIGHT` and
:data:`FORGET` (``docs/adaptation.md`` section 13)."""
NEW_AP_READINGS = 15.0
"""Default of ``new_ap_readings``: with the cap of :data:`PLAY_MASS_CAP`, about one play
of a room; 60 kept 00007's Study AP out of the model all recording long
(``docs/adaptation.md`` section 13)."""
WEAK_WEIGHT = 3.0
"""Default of ``weak_weight``: the weak sensors' say in the E-step against the RSS,
whose likelihood over-states its certainty in a home that is not the training one."""
FORGET = 0.97
"""Default of ``forget``: each play scales what was learned before by 0.97, so that what
is learned on one day fades over the next days' plays."""

MAX_EM_ITERATIONS = 100
"""Most E-steps per play: the work of a play stays bounded (the default takes 2)."""
FORGET_EVERY = ("play", "s1-play")
"""What ``forget`` counts: every play (the default: what one play taught fades while
the oracles are off, as a home changes with time, not with oracle use), or only the
plays learned from."""


@dataclass
class AdaptiveSettings:
    """The settings of the adaptive update, checked when it is built.

    Parameters
    ----------
    room_prior : float, default 30
        Readings the reference mean of a (room, AP) pair is worth.
    play_mass_cap : float, default 30
        Effective readings one play can contribute to a (room, AP) pair at most
        (``n c / (n + c)`` for ``n`` readings); ``math.inf`` counts every reading.
        The same cap applies to the windows of the hearing counts.
    hear_room_prior : float, default inf
        Windows the reference hearing probability of a (room, AP) pair is worth
        (a reference with ``missing="hear"``); ``math.inf`` keeps the reference's
        hearing probabilities (not learned).
    transition_prior : float or None, default 1
        Moves a reference transition row is worth; None leaves the transitions
        as they are.
    new_ap_prior : float, default 10
        Readings the house-wide mean of a new AP is worth in each room.
    new_ap_rooms : int, default 3
        Rooms that must hold ``new_ap_readings`` effective readings of a new AP
        before it enters the model.
    new_ap_readings : float, default 15
        See ``new_ap_rooms``.
    weak_weight : float, default 3
        Scale of the weak sensors' log-likelihoods in the E-step; 0 learns from
        the camera windows alone.
    em_iterations : int, default 2
        E-steps per play (each with the model of the previous one), at most
        :data:`MAX_EM_ITERATIONS`.
    offset_prior : float or None, default None
        Readings (at the AP's typical precision) the zero offset of an AP is worth;
        None: no per-AP offset.
    offset_min_dbm : float, default -90
        Pairs whose reference mean is below this level (readings near the radio's
        floor, censored and compressed) do not inform the offset.
    guard : bool, default False
        Reject updates that make the play's camera windows less likely (see
        :mod:`greenloc.reestimate.adaptive`).
    guard_tolerance : float, default 0.05
        Drop in mean log posterior (nats per camera window) the guard lets pass.
    forget : float, default 0.97
        Scale of the accumulated statistics before each play's are added, in (0, 1]
        (1: nothing forgotten).
    forget_every : {"play", "s1-play"}, default "play"
        What the forgetting counts: the plays learned from, or every play (the
        localiser calls :meth:`~greenloc.reestimate.AdaptiveUpdate.elapse` after a
        play it does not learn from).
    gate : bool, default False
        Use the reference instead of the adapted model while the adapted model
        forecasts the oracle evidence worse (see :mod:`greenloc.reestimate.adaptive`).
    gate_forget : float, default 0.9
        Scale of the gate's past score differences before each play's is added, in
        [0, 1].
    """

    room_prior: float = 30.0
    play_mass_cap: float = PLAY_MASS_CAP
    hear_room_prior: float = HEAR_ROOM_PRIOR
    transition_prior: float | None = 1.0
    new_ap_prior: float = 10.0
    new_ap_rooms: int = 3
    new_ap_readings: float = NEW_AP_READINGS
    weak_weight: float = WEAK_WEIGHT
    em_iterations: int = 2
    offset_prior: float | None = None
    offset_min_dbm: float = -90.0
    guard: bool = False
    guard_tolerance: float = 0.05
    forget: float = FORGET
    forget_every: str = FORGET_EVERY[0]
    gate: bool = False
    gate_forget: float = 0.9

    def __post_init__(self) -> None:
        self._check_priors()
        self._check_rest()

    def _check_priors(self) -> None:
        """The pseudo-counts: positive (two of them may be inf), or finite and >= 0."""
        positive: dict[str, float] = {"room_prior": self.room_prior,
                                      "play_mass_cap": self.play_mass_cap,
                                      "new_ap_prior": self.new_ap_prior}
        if self.offset_prior is not None:
            positive["offset_prior"] = self.offset_prior
        positive["hear_room_prior"] = self.hear_room_prior
        unbounded = ("play_mass_cap", "hear_room_prior")
        for what, value in positive.items():
            if not (value > 0 and (math.isfinite(value) or what in unbounded)):
                raise GreenlocError(f"{what} must be positive"
                                f"{' (or inf)' if what in unbounded else ' and finite'}, "
                                f"got {value!r}")
        optional: tuple[tuple[str, float | None], ...] = (
            ("transition_prior", self.transition_prior), ("weak_weight", self.weak_weight),
            ("guard_tolerance", self.guard_tolerance),
            ("new_ap_readings", self.new_ap_readings))
        for what, maybe in optional:
            if maybe is not None and not (maybe >= 0 and math.isfinite(maybe)):
                raise GreenlocError(f"{what} must be finite and >= 0, got {maybe!r}")

    def _check_rest(self) -> None:
        """The level, the forgetting, the gate and the counts."""
        if not -130.0 <= self.offset_min_dbm <= 0.0:  # NaN too
            raise GreenlocError(f"offset_min_dbm must be an RSS in [-130, 0] dBm, got "
                                f"{self.offset_min_dbm!r}")
        if not 0 < self.forget <= 1:
            raise GreenlocError(f"forget must be in (0, 1], got {self.forget!r}")
        if self.forget_every not in FORGET_EVERY:
            raise GreenlocError(f"forget_every must be one of {', '.join(FORGET_EVERY)}, got "
                                f"{self.forget_every!r}")
        if not 0 <= self.gate_forget <= 1:
            raise GreenlocError(f"gate_forget must be in [0, 1], got {self.gate_forget!r}")
        if not isinstance(self.new_ap_rooms, int) or self.new_ap_rooms < 1:
            raise GreenlocError(f"new_ap_rooms must be an integer >= 1, got {self.new_ap_rooms!r}")
        if not isinstance(self.em_iterations, int) or \
                not 1 <= self.em_iterations <= MAX_EM_ITERATIONS:
            raise GreenlocError(f"em_iterations must be an integer >= 1 and <= "
                                f"{MAX_EM_ITERATIONS}, got {self.em_iterations!r}")
