"""The per-play record: one typed schema for every study, the store and the reports.

A play record is one row per play of the sensing controller: what the controller
did (``mode``, ``action``, the reward), what the localiser measured (``error_t``,
the oracle labels it got), how well the system did against ground truth where it
is known (the ``err_*_m`` columns) and where the play sits in its study (the key
columns). Every study builds its records with :meth:`RecordSchema.frame`, so the
names, dtypes and units are written here once.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from greenloc.errors import GreenlocError


@dataclass(frozen=True)
class Column:
    """One column of a record: its name, pandas dtype, unit and meaning."""

    name: str
    dtype: str
    unit: str
    description: str


def _col(name: str, dtype: str, unit: str, description: str) -> Column:
    return Column(name, dtype, unit, description)


PLAY_COLUMNS: tuple[Column, ...] = (
    _col("play", "int64", "", "Play index in the run (0-based)."),
    _col("mode", "object", "", "MDP state during the play: S1 (oracles on) or S2 (RSS only)."),
    _col("action", "int64", "", "Action taken at the end of the play: 0 (A1) or 1 (A2)."),
    _col("error_t", "float64", "m", "e(t): the model's RSS-only error against the oracle "
                                    "labels of the play (e(t-1) when there are none)."),
    _col("boost", "float64", "", "B_t: +1 if e(t) < e(t-1), else -1."),
    _col("reward", "float64", "", "r(s, a) + B_t."),
    _col("oracles_on", "bool", "", "Whether the oracle sensors were on during the play."),
    _col("oracle_seconds", "float64", "s", "Seconds the oracle sensors were on."),
    _col("n_oracle_labels", "int64", "", "Steps of the play labelled by a hard oracle."),
    _col("err_underlying_m", "float64", "m",
         "Mean distance error of the Underlying model (the best model of the family)."),
    _col("err_control_m", "float64", "m", "Mean distance error of the static Control model."),
    _col("err_reinforced_m", "float64", "m",
         "Mean distance error of the system's output (oracle-fused in S1, RSS in S2)."),
    _col("err_reinforced_rss_m", "float64", "m",
         "Mean distance error of the re-estimated model on RSS alone."),
    _col("play_seconds", "float64", "s", "Duration of the play."),
    _col("energy_j", "float64", "J", "Energy of the deployment during the play (always-on "
                                     "parts, oracles on or in standby, switch-ons)."),
    _col("energy_always_on_j", "float64", "J",
         "The same play's energy with the oracles always on (baseline)."),
    _col("energy_rss_only_j", "float64", "J",
         "The same play's energy with the oracles never on (baseline)."),
)
"""Columns every study records for each play."""

SIMULATION_KEYS: tuple[Column, ...] = (
    _col("n_aps", "int64", "", "Number of access points of the layout."),
    _col("n_cells", "int64", "", "Number of 1 m x 1 m cells of the layout."),
    _col("coverage", "float64", "", "Share of the cells with an oracle, in (0, 1]."),
    _col("policy", "object", "", "Action-selection policy."),
    _col("layout", "int64", "", "Layout number within the configuration."),
)

DUTY_CYCLE_PREFIX = "duty-cycle@"
"""The validation records name the duty cycle matched to a policy's energy (the
controller's peer) ``duty-cycle@<policy>``."""


def duty_cycle_name(policy: str) -> str:
    """The records' name of the duty cycle matched to ``policy``'s dependence."""
    return f"{DUTY_CYCLE_PREFIX}{policy}"


def matched_policy(name: str) -> str | None:
    """The policy a duty cycle named ``name`` is matched to, or None for another name."""
    return name.removeprefix(DUTY_CYCLE_PREFIX) if name.startswith(DUTY_CYCLE_PREFIX) else None


VALIDATION_KEYS: tuple[Column, ...] = (
    _col("scenario", "object", "", "Scenario name (A: the paper's protocol, B: changed "
                                   "environment)."),
    _col("run", "int64", "", "Run number within the scenario."),
    _col("policy", "object", "", "Action-selection policy, a fixed controller (always-on, "
                                 "always-off) or duty-cycle@<policy>: the timer with the "
                                 "oracles on in as many plays as <policy> in the same run."),
)

ACCURACY_COLUMNS: tuple[Column, ...] = (
    _col("acc_control", "float64", "", "Room accuracy of the static Control model: share of "
                                        "the play's labelled windows in the right room."),
    _col("acc_reinforced", "float64", "", "Room accuracy of the system's output (oracle-fused "
                                           "in S1, RSS in S2)."),
    _col("acc_reinforced_rss", "float64", "",
         "Room accuracy of the re-estimated model on RSS alone."),
    _col("acc_underlying", "float64", "",
         "Room accuracy of the Underlying model (the in-sample fit of the play's recording)."),
)
"""Room accuracy per play, for every model (the share of ``n_labelled`` windows right)."""

ROOM_KINDS: tuple[str, ...] = ("camera", "weak", "uncovered")
"""What covers a room: a camera (a hard oracle), only weak sensors (PIRs), nothing."""
_KIND_TITLES = {"camera": "rooms a camera covers", "weak": "rooms only a weak sensor (a PIR) "
                "covers", "uncovered": "rooms no oracle covers"}
ROOM_KIND_COLUMNS: tuple[Column, ...] = tuple(
    c for kind in ROOM_KINDS for c in (
        _col(f"n_labelled_{kind}", "int64", "",
             f"Labelled windows of the play whose true room is one of the {_KIND_TITLES[kind]}."),
        *(_col(f"{acc}_{kind}", "float64", "", f"{what} on the {_KIND_TITLES[kind]} (NaN "
               "without such a window).")
          for acc, what in (("acc_control", "Room accuracy of Control"),
                            ("acc_reinforced", "Room accuracy of the system's output"),
                            ("acc_reinforced_rss",
                             "Room accuracy of the re-estimated model on RSS alone")))))
"""Room accuracy per play by what covers the true room (:data:`ROOM_KINDS`)."""

PEER_NAMES: tuple[str, ...] = ("nearest", "knn", "forest")
"""The per-window peers scored beside the models: the nearest-receiver rule (the
strongest AP's room), k nearest neighbours and a random forest on the window's RSS."""
_PEER_TITLES = {"nearest": "the nearest-receiver rule (the strongest AP's room)",
                "knn": "k nearest neighbours on the window's RSS",
                "forest": "a random forest on the window's RSS"}
PEER_COLUMNS: tuple[Column, ...] = tuple(
    c for name in PEER_NAMES for c in (
        _col(f"err_{name}_m", "float64", "m",
             f"Mean distance error of {_PEER_TITLES[name]}, trained on the run's training "
             "recordings."),
        _col(f"acc_{name}", "float64", "", f"Room accuracy of {_PEER_TITLES[name]}.")))
"""Each peer's error and room accuracy per play."""

STREAM_COLUMNS: tuple[Column, ...] = (
    _col("fraction", "float64", "", "Share of the stream's windows processed after the play."),
    _col("sequence", "object", "", "Recording the play comes from."),
    _col("position", "int64", "", "Place of that recording in the stream (0: the first "
                                  "recording streamed, 1: the next, ...)."),
    _col("n_windows", "int64", "", "Windows in the play."),
    _col("n_labelled", "int64", "", "Windows of the play with a ground-truth label."),
)
"""Where a play of a recorded stream comes from."""


@dataclass(frozen=True)
class RecordSchema:
    """The columns of one study's records: keys first, then the play columns.

    ``sort_by`` is the canonical row order (the keys then ``play``).
    """

    name: str
    columns: tuple[Column, ...]
    sort_by: tuple[str, ...]

    @property
    def names(self) -> list[str]:
        """Column names in order."""
        return [c.name for c in self.columns]

    def frame(self, rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
        """The records of ``rows`` (one mapping per play) with exactly this schema.

        Every column must be present in every row; extra keys are an error, so a
        record never carries a column the schema does not describe.
        """
        rows = list(rows)
        names = self.names
        for i, row in enumerate(rows):
            if set(row) != set(names):
                missing = sorted(set(names) - set(row))
                extra = sorted(set(row) - set(names))
                raise GreenlocError(
                    f"{self.name} record {i}: missing {missing or 'nothing'}, "
                    f"unexpected {extra or 'nothing'}")
        data = {c.name: np.array([row[c.name] for row in rows], dtype=c.dtype)
                for c in self.columns}
        return pd.DataFrame(data, columns=names)

    def columns_frame(self, data: Mapping[str, Any]) -> pd.DataFrame:
        """The records of ``data`` (one array or scalar per column) with exactly this
        schema: missing and extra columns are refused as by :meth:`frame`."""
        names = self.names
        if set(data) != set(names):
            missing = sorted(set(names) - set(data))
            extra = sorted(set(data) - set(names))
            raise GreenlocError(f"{self.name} records: missing {missing or 'nothing'}, "
                                f"unexpected {extra or 'nothing'}")
        frame = pd.DataFrame({n: data[n] for n in names}, columns=names)
        return frame.astype({c.name: c.dtype for c in self.columns})

    def check(self, frame: pd.DataFrame) -> None:
        """Raise :class:`GreenlocError` unless ``frame`` has every column of the schema."""
        missing = [n for n in self.names if n not in frame.columns]
        if missing:
            raise GreenlocError(f"{self.name} records lack column(s) {', '.join(missing)}")


SIMULATION = RecordSchema(
    "simulation", (*SIMULATION_KEYS, *PLAY_COLUMNS),
    sort_by=("n_aps", "n_cells", "coverage", "policy", "layout", "play"))
"""Records of the simulation study."""

VALIDATION = RecordSchema(
    "validation",
    (*VALIDATION_KEYS, *PLAY_COLUMNS, *STREAM_COLUMNS,
     _col("train_sequences", "object", "", "Training recordings of the run, comma-separated."),
     *ACCURACY_COLUMNS, *ROOM_KIND_COLUMNS, *PEER_COLUMNS),
    sort_by=("scenario", "run", "policy", "play"))
"""Records of the SPHERE validation."""

RUN = RecordSchema(
    "run", (_col("policy", "object", "", "Action-selection policy."), *PLAY_COLUMNS,
            *STREAM_COLUMNS),
    sort_by=("play",))
"""Records of the adaptive localiser run over one's own recordings."""

_PLAY = {c.name: c for c in PLAY_COLUMNS}
_DEVICE = _col("device", "object", "", "Device id.")
_TIME = _col("time_s", "float64", "s", "Start of the window (the recording's or the "
                                       "service's clock).")
"""The window time: one name in every per-window table."""

RUN_WINDOWS = RecordSchema(
    "run windows",
    (_col("recording", "object", "", "Recording the window comes from."), _TIME,
     _PLAY["play"], _PLAY["mode"],
     _col("location", "object", "", "The system's location (oracle-fused in S1)."),
     _col("probability", "float64", "", "Its posterior probability."),
     _col("true_location", "object", "", "The labelled location ('' where unlabelled).")),
    sort_by=("recording", "time_s"))
"""Per-window estimates of ``greenloc run`` (``windows.csv``)."""

LIVE_PLAYS = RecordSchema(
    "live plays",
    (_DEVICE, _PLAY["play"],
     _col("start_s", "float64", "s", "Start of the play (service clock)."),
     _col("end_s", "float64", "s", "End of the play (service clock)."),
     _col("mode", "object", "", "S1 (oracles on) or S2 (RSS only): the MDP state of a "
          "controller play; away: no reading of the device in the play (not a controller "
          "play: nothing learned, the mode kept); gap: the plays from start_s to end_s that "
          "the service missed (down), one row."),
     *(_PLAY[n] for n in ("action", "error_t", "boost", "reward", "oracles_on",
                          "oracle_seconds", "n_oracle_labels")),
     _col("n_packets", "int64", "", "RSS readings of the play."),
     *(_PLAY[n] for n in ("play_seconds", "energy_j", "energy_always_on_j",
                          "energy_rss_only_j")),
     _col("home_energy_j", "float64", "J", "The home's energy in the play, from the states "
          "its switches confirmed; energy_j is this device's share of it."),
     _col("n_devices", "int64", "", "Devices that played the play (they share the home's "
          "energy)."),
     _col("lost", "int64", "", "Numbered messages lost in the play (sequence gaps: dropped "
          "by the broker or the sender)."),
     _col("unconfirmed", "int64", "", "Switch commands given up in the play: no state "
          "confirmed them (booked from the last confirmed state).")),
    sort_by=("device", "play"))
"""The live service's per-play log (``plays.csv``): the energy per device is its share of
the home's by the rule of :func:`greenloc.live.actuators.share_energy`."""

LIVE_LOCATIONS = RecordSchema(
    "live locations",
    (_DEVICE, _PLAY["play"],
     _col("window", "int64", "", "Window within the play (0-based)."), _TIME,
     _col("location", "object", "", "The play's smoothed estimate (oracle-fused in S1)."),
     _col("probability", "float64", "", "Its posterior probability."),
     _col("live_location", "object", "", "The live (forward-filtered) estimate published."),
     _col("live_probability", "float64", "", "Its filtering probability.")),
    sort_by=("device", "play", "window"))
"""The live service's per-window log (``locations.csv``)."""

SCHEMAS: tuple[RecordSchema, ...] = (SIMULATION, VALIDATION, RUN, RUN_WINDOWS, LIVE_PLAYS,
                                     LIVE_LOCATIONS)
"""Every table greenloc writes, by schema."""

COLUMNS: dict[str, Column] = {c.name: c for s in SCHEMAS for c in s.columns}
"""Every column by name (units and meanings for tables and reports)."""
