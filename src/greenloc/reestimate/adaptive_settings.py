"""The adaptive update's settings, their defaults and their ranges, declared once on the
settings layer (:mod:`greenloc.settings`; the method itself:
:mod:`greenloc.reestimate.adaptive`)."""

from __future__ import annotations

import math
from typing import Annotated

from greenloc.reestimate.rules import (
    FINITE_NON_NEGATIVE,
    POSITIVE_FINITE,
    POSITIVE_OR_INF,
    Bounded,
    Choice,
    Count,
)
from greenloc.settings import Flag, Key, settings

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


@settings
class AdaptiveSettings:
    """The settings of the adaptive update, its ``[method]`` options: each field's
    :class:`~greenloc.settings.Key` gives its type, its range and what it is (the table
    of ``docs/adaptation.md`` is made from them), and is checked when the update is
    built, in Python or from a deployment's table. The defaults' reasons are the
    constants' above.

    ``play_mass_cap`` caps ``n`` readings of a play at ``n c / (n + c)`` effective
    ones (the windows of the hearing counts too); ``hear_room_prior`` applies to a
    reference with ``missing="hear"``; the guard and the gate are
    :mod:`greenloc.reestimate.adaptive`'s; with ``forget_every = "play"`` the localiser
    calls :meth:`~greenloc.reestimate.AdaptiveUpdate.elapse` after a play it does not
    learn from.
    """

    room_prior: Annotated[float, Key(float, POSITIVE_FINITE, "readings the reference mean "
                                     "of a (room, AP) pair is worth")] = 30.0
    play_mass_cap: Annotated[float, Key(float, POSITIVE_OR_INF, "effective readings one "
                                        "play gives a pair at most (and windows, for the "
                                        "hearing counts); inf counts every reading")
                             ] = PLAY_MASS_CAP
    hear_room_prior: Annotated[float, Key(float, POSITIVE_OR_INF, "windows the reference "
                                          "hearing probability of a (room, AP) pair is "
                                          "worth, with missing = \"hear\"; inf: not "
                                          "learned")
                               ] = HEAR_ROOM_PRIOR
    transition_prior: Annotated[float | None, Key(float, FINITE_NON_NEGATIVE, "moves a "
                                                  "reference transition row is worth "
                                                  "(none, in Python: rows kept)",
                                                  optional=True)] = 1.0
    new_ap_prior: Annotated[float, Key(float, POSITIVE_FINITE, "readings the house-wide "
                                       "mean of a new AP is worth in each room")] = 10.0
    new_ap_rooms: Annotated[int, Key(int, Count(1), "rooms that must hold new_ap_readings "
                                     "effective readings of a new AP before it enters the "
                                     "model")] = 3
    new_ap_readings: Annotated[float, Key(float, FINITE_NON_NEGATIVE, "see new_ap_rooms")
                               ] = NEW_AP_READINGS
    weak_weight: Annotated[float, Key(float, FINITE_NON_NEGATIVE, "scale of the weak "
                                      "sensors' log-likelihoods in the E-step (0: the "
                                      "cameras alone)")] = WEAK_WEIGHT
    em_iterations: Annotated[int, Key(int, Count(1, MAX_EM_ITERATIONS), "E-steps per play, "
                                      "each with the model of the previous one")] = 2
    offset_prior: Annotated[float | None, Key(float, POSITIVE_FINITE, "readings (at the "
                                              "AP's typical precision) the zero offset of "
                                              "an AP is worth; none: no per-AP offset",
                                              optional=True)] = None
    offset_min_dbm: Annotated[float, Key(float, Bounded(-130.0, 0.0, words="an RSS in "
                                                        "[-130, 0] dBm"),
                                         "pairs whose reference mean is below this level "
                                         "(near the radio's floor) do not inform the "
                                         "offset")] = -90.0
    guard: Annotated[bool, Key(bool, Flag(), "reject updates that make the play's camera "
                               "windows less likely")] = False
    guard_tolerance: Annotated[float, Key(float, FINITE_NON_NEGATIVE, "drop in mean log "
                                          "posterior (nats per camera window) the guard "
                                          "lets pass")] = 0.05
    forget: Annotated[float, Key(float, Bounded(0.0, 1.0, low_open=True), "scale of the "
                                 "accumulated statistics before each play's are added "
                                 "(1: nothing forgotten)")] = FORGET
    forget_every: Annotated[str, Key(str, Choice(FORGET_EVERY), "what the forgetting "
                                     "counts: every play, or the plays learned from")
                            ] = FORGET_EVERY[0]
    gate: Annotated[bool, Key(bool, Flag(), "serve the reference while the adapted model "
                              "forecasts the oracles' evidence worse")] = False
    gate_forget: Annotated[float, Key(float, Bounded(0.0, 1.0), "scale of the gate's past "
                                      "score differences before each play's is added")
                           ] = 0.9
