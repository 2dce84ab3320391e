"""One tracked device: its localiser, its controller, its open play and its records.

The controller's loop is Algorithm 1 exactly as the batch runner drives the
sensing environment: the controller picks ``a_0`` in ``s_0 = S1`` when the device
is first seen; each play is one :func:`greenloc.controller.sensing_step` in the
current mode ``s_t`` (the play processed, rewarded with ``r(s_t, a_t) + B_t``);
then ``s_{t+1} = a_t`` and the controller picks ``a_{t+1}`` and learns
(:meth:`greenloc.controller.Controller.next_action`). The controller is built by
:meth:`greenloc.controller.ControllerSettings.make_controller`, seeded as a batch
run with the same seed.

A user's corrections (:class:`~greenloc.live.corrections.Corrections`) are hard
labels for the windows their span overlaps, handed to the play's
:func:`~greenloc.controller.sensing_step` as its own input, by the rule ``greenloc
run`` follows for ``corrections.csv``: in S1 they take the place of the cameras'
labels there (``e(t)`` and the update use them as a camera's), in S2 the play stays an
S2 play (RSS only, no ``e(t)``) and the update learns from the corrected windows
alone: a correction costs no oracle energy. Its live estimate is a
:class:`~greenloc.live.estimate.LiveEstimate`.
"""

from __future__ import annotations

import math
from typing import Any

from greenloc.agents import TabularAgent
from greenloc.controller import MODE_NAMES, S1, Controller, ControllerSettings, sensing_step
from greenloc.errors import GreenlocError
from greenloc.live.corrections import Corrections
from greenloc.live.estimate import LiveEstimate, WindowEstimate
from greenloc.live.windowing import PlayData, RssSums
from greenloc.localiser import AdaptiveLocaliser, LocaliserState


class DeviceTrack:
    """A device's localiser and controller, and the open play's data.

    Parameters
    ----------
    device : str
        The device id.
    localiser : AdaptiveLocaliser
        Its localiser (owned by the track).
    controller : Controller
        Its controller (an agent, or a fixed action).
    progress : dict
        ``mode`` (the MDP state of the open play), ``action`` (the pending
        action), ``next_play`` (index of the open play on the service's grid),
        ``played`` (a play of it was processed), ``policy``, ``logged`` (rows of its
        ``plays.csv`` so far: plays processed, away and lost), ``away`` (not heard since
        a play of it without readings, or silent for ``[live] away_seconds``).
    play_windows, n_aps : int
        Shape of a play.
    """

    away: bool = False
    """Not heard since a play of it without readings (or a gap), or silent for ``[live]
    away_seconds``: it asks for no oracle."""
    plays_logged: int = 0
    """Rows of its ``plays.csv`` so far."""

    def __init__(self, device: str, localiser: AdaptiveLocaliser, controller: Controller,
                 progress: dict[str, Any], play_windows: int, n_aps: int) -> None:
        self.device = device
        self.localiser = localiser
        self.controller = controller
        self.mode = int(progress["mode"])
        self.action = int(progress["action"])
        self.next_play = int(progress["next_play"])
        self.played = bool(progress.get("played", False))
        self.policy = str(progress.get("policy", ""))
        self.plays_logged = int(progress.get("logged", localiser.plays_done))
        self.away = bool(progress.get("away", False))
        self.open_play = self.next_play
        self.sums = RssSums(play_windows, n_aps)
        self.closing: RssSums | None = None
        self.estimate = LiveEstimate(localiser)
        self.corrections = Corrections()
        """The user's corrections not yet learned."""

    @classmethod
    def new(cls, device: str, initial: AdaptiveLocaliser, settings: ControllerSettings,
            play: int, play_windows: int, n_aps: int) -> DeviceTrack:
        """A device first seen in play ``play``: the model's copy and a fresh controller
        that picks ``a_0`` in ``s_0 = S1``."""
        controller = settings.make_controller()
        progress = {"mode": S1, "action": controller.first_action(S1), "next_play": play,
                    "policy": settings.policy}
        return cls(device, initial.copy(), controller, progress, play_windows, n_aps)

    @classmethod
    def resume(cls, state: LocaliserState, play_windows: int, n_aps: int) -> DeviceTrack:
        """A device from its checkpoint."""
        progress = state.controller
        try:
            device = str(progress["device"])
            fixed = progress["fixed_action"]
        except KeyError as exc:
            raise GreenlocError(f"the checkpoint lacks the controller's {exc}; it was not "
                                "written by greenloc serve") from None
        try:
            controller = Controller(state.agent, None if fixed is None else int(fixed))
        except GreenlocError:
            raise GreenlocError(f"device {device!r}: the state holds "
                                f"{'no agent' if state.agent is None else 'an agent'} and "
                                f"fixed_action {fixed!r}; it is damaged") from None
        return cls(device, state.localiser, controller, progress, play_windows, n_aps)

    @property
    def plays_done(self) -> int:
        """Plays of the device localised so far."""
        return self.localiser.plays_done

    @property
    def upcoming_on(self) -> bool:
        """Whether the oracles are wanted on in the open play."""
        return self.mode == S1

    def state(self) -> LocaliserState:
        """The track's whole state (what a checkpoint holds)."""
        return LocaliserState(self.localiser, self.controller.agent, {
            "device": self.device, "mode": self.mode, "action": self.action,
            "next_play": self.next_play, "fixed_action": self.controller.fixed_action,
            "played": self.played, "policy": self.policy, "logged": self.plays_logged,
            "away": self.away})

    def snapshot(self) -> LocaliserState:
        """A copy of :meth:`state` that the track's later plays do not change (for the
        checkpoint writer's thread)."""
        state = self.state()
        state.localiser = state.localiser.copy()
        if state.agent is not None:
            state.agent = TabularAgent.from_state(state.agent.get_state())
        return state

    def close_window(self, window: int, start_s: float, end_s: float,
                     lag_windows: int = 0) -> list[WindowEstimate]:
        """The live estimates due once window ``window`` (``[start_s, end_s)``) of the open
        play is over, from the model as it stands (a play still waiting in ``closing`` is
        processed first), with a lag of ``lag_windows``
        (:meth:`~greenloc.live.estimate.LiveEstimate.close_window`)."""
        return self.estimate.close_window(self.open_play, window, start_s, end_s, lag_windows,
                                          self.sums, self.corrections)

    def skip_to(self, play: int) -> None:
        """Go on from ``play``: the plays before it are lost (their messages are gone)."""
        self.next_play = self.open_play = play
        self.sums = RssSums(*self.sums.total.shape)
        self.closing = None
        self.estimate.drop()

    def end_play(self) -> None:
        """The open play is over: its readings wait in ``closing`` for :meth:`close_play`,
        the next play's go to a fresh buffer."""
        self.closing, self.sums = self.sums, RssSums(*self.sums.total.shape)
        self.open_play += 1

    def close_play(self, data: PlayData, booking: dict[str, Any],
                   locations: tuple[str, ...]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Process the waiting play (one Algorithm-1 step), learn, choose; its record (with
        ``booking``, the device's share of the home's energy) and its per-window rows.

        A play without a reading of the device is no controller play: the device was
        away (or out of every node's range). It is logged as ``away``; the model, the
        controller and the pending mode stay as they were."""
        if data.n_packets == 0:
            return self._away_play(data, booking), []
        state, action = self.mode, self.action
        step = sensing_step(self.localiser, data.rss_dbm, state=state, action=action,
                            oracle_states=data.oracle_states, weak_loglik=data.weak_loglik,
                            corrected_states=self.corrections.take(data))
        next_action = self.controller.next_action(state, action, step.reward, step.next_state)
        outcome = step.outcome
        play_s = data.end_s - data.start_s
        oracle_s = play_s if step.oracles_on else 0.0
        record = {"device": self.device, "play": self.plays_logged,
                  "start_s": data.start_s, "end_s": data.end_s, "mode": MODE_NAMES[state],
                  "action": action, "error_t": outcome.error_t, "boost": step.boost,
                  "reward": step.reward, "oracles_on": step.oracles_on,
                  "oracle_seconds": oracle_s, "n_oracle_labels": outcome.n_oracle_labels,
                  "n_packets": data.n_packets, "play_seconds": play_s,
                  "n_taught": outcome.n_corrected_learned, **booking}
        live = self.estimate.of_play(self.next_play)
        rows = []
        for w in range(outcome.predicted.shape[0]):
            est = live.get(w)
            rows.append({"device": self.device, "play": record["play"], "window": w,
                         "time_s": float(data.window_starts[w]),
                         "location": locations[int(outcome.predicted[w])],
                         "probability": float(outcome.probability[w]),
                         "live_location": "" if est is None else locations[est.location],
                         "live_probability": math.nan if est is None else est.probability})
        self.mode, self.action = step.next_state, next_action
        self.played = True
        self._next()  # the open play's windows closed so far: folded in again, new model
        return record, rows

    def _next(self) -> None:
        """On to the next play: the waiting one is logged."""
        self.plays_logged += 1
        self.next_play += 1
        self.closing = None
        self.estimate.keep(self.next_play)

    def _away_play(self, data: PlayData, booking: dict[str, Any]) -> dict[str, Any]:
        """The record of a play without readings (its corrections are dropped: there is
        no RSS to learn them from); away until the next reading (unless one came in the
        open play already)."""
        self.corrections.take(data)
        record = self._idle_record("away", data.start_s, data.end_s, booking)
        self.away = self.away or self.sums.n_packets == 0
        self._next()
        return record

    def gap_record(self, start_s: float, end_s: float,
                   booking: dict[str, Any]) -> dict[str, Any]:
        """The record of plays the service missed (it was down): nothing of them is
        known, nothing is processed; the device counts as away until heard again."""
        record = self._idle_record("gap", start_s, end_s, booking)
        self.plays_logged += 1
        self.away = True
        return record

    def _idle_record(self, mode: str, start_s: float, end_s: float,
                     booking: dict[str, Any]) -> dict[str, Any]:
        return {"device": self.device, "play": self.plays_logged, "start_s": start_s,
                "end_s": end_s, "mode": mode, "action": self.action, "error_t": math.nan,
                "boost": 0.0, "reward": math.nan, "oracles_on": False, "oracle_seconds": 0.0,
                "n_oracle_labels": 0, "n_packets": 0, "play_seconds": end_s - start_s,
                "n_taught": 0, **booking}

