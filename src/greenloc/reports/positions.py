"""Room accuracy by the recording's place in the test stream and by what covers the
true room: no figure, no prose, no file.

A run of the SPHERE validation streams one recording (scenarios A, B, L) or a chain
of recordings (scenario S); ``position`` is the place of a play's recording in the
run's stream (0: the first recording streamed). The true room of a labelled window
is covered by a camera, only by a weak sensor (a PIR) or by nothing
(:data:`greenloc.records.ROOM_KINDS`); ``n_labelled_<kind>`` counts a play's such
windows and ``acc_<model>_<kind>`` is the share of them in the right room.

Per run, position and room kind ("all": every labelled window, ``n_labelled`` and
``acc_<model>``), a model's accuracy is weighted by windows: sum(acc * n) / sum(n)
over the run's plays at that position. A play counts when it has such windows
(n > 0) and both Control's and Reinforced (RSS only)'s accuracy there; the system
output is weighted over the same plays (where it has an accuracy). A run without a
counted play is left out of that cell. Means and the paired difference Reinforced
(RSS only) - Control (:func:`~greenloc.reports.validation_stats.paired_difference`) are over runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from greenloc.errors import GreenlocError
from greenloc.records import ROOM_KINDS
from greenloc.reports.checks import prepare_validation
from greenloc.reports.columns import VAL_RUN_KEYS, unusable
from greenloc.reports.stats import sort_by_policy
from greenloc.reports.validation_stats import paired_difference

ALL = "all"
"""The room kind of every labelled window (``n_labelled``, ``acc_<model>``)."""

KINDS: tuple[str, ...] = (ALL, *ROOM_KINDS)
"""The room kinds of the table, in its order."""

MODELS: tuple[str, ...] = ("acc_control", "acc_reinforced_rss", "acc_reinforced")
"""The accuracy columns read: Control, the re-estimated model on RSS alone and the
system output (oracle-fused in S1)."""

CELL_KEYS = ("scenario", "policy", "position", "room_kind")
"""The columns that identify a cell of :func:`accuracy_by_position`."""

COLUMNS = (*CELL_KEYS, "n_runs", "n_labelled_mean", *(f"{m}_mean" for m in MODELS),
           "diff_mean", "diff_std", "diff_se", "below_2se", "scenario_n_runs",
           "scenario_n_labelled_mean", "scenario_control_mean")
"""The columns of :func:`accuracy_by_position`, in order."""


def kind_columns(kind: str) -> tuple[str, dict[str, str]]:
    """The window count and the accuracy column of each of :data:`MODELS` for ``kind``."""
    if kind not in KINDS:
        raise GreenlocError(f"room kind must be one of {', '.join(KINDS)}, not {kind!r}")
    suffix = "" if kind == ALL else f"_{kind}"
    return f"n_labelled{suffix}", {m: f"{m}{suffix}" for m in MODELS}


def position_problem(records: pd.DataFrame) -> str | None:
    """Why the records cannot give room accuracy by position (no ``position``, no room
    accuracy), or None when they can."""
    n, accs = kind_columns(ALL)
    problem = unusable(records, ("position", n), complete=True)
    if problem is None:
        problem = unusable(records, tuple(accs.values()), complete=False)
    return problem


def record_kinds(records: pd.DataFrame) -> tuple[str, ...]:
    """The room kinds the records hold: "all", then each kind of
    :data:`~greenloc.records.ROOM_KINDS` whose columns are present."""
    return tuple(k for k in KINDS if all(
        c in records.columns for c in (kind_columns(k)[0], *kind_columns(k)[1].values())))


def run_accuracy_by_position(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per run, position and room kind with a counted play: ``n_labelled``
    (the windows counted), each model's window-weighted accuracy and ``diff``
    (Reinforced (RSS only) - Control)."""
    keys = [*VAL_RUN_KEYS, "position"]
    parts = []
    for kind in record_kinds(frame):
        n_col, accs = kind_columns(kind)
        n = frame[n_col].to_numpy(dtype=float)
        acc = {m: frame[c].to_numpy(dtype=float) for m, c in accs.items()}
        counted = (n > 0) & np.isfinite(acc["acc_control"]) & \
            np.isfinite(acc["acc_reinforced_rss"])
        w = np.where(counted, n, 0.0)
        sums: dict[str, Any] = {"_w": w}
        for m, a in acc.items():
            ok = counted & np.isfinite(a)
            sums[f"_{m}"] = np.where(ok, a * w, 0.0)
            sums[f"_{m}_w"] = np.where(ok, w, 0.0)
        g = frame.loc[counted, keys].assign(
            **{k: v[counted] for k, v in sums.items()}).groupby(keys, sort=True).sum()
        part = pd.DataFrame({"n_labelled": g["_w"]}, index=g.index)
        for m in MODELS:
            part[m] = g[f"_{m}"] / g[f"_{m}_w"].replace(0.0, np.nan)
        part["diff"] = part["acc_reinforced_rss"] - part["acc_control"]
        parts.append(part.reset_index().assign(room_kind=kind))
    columns = [*keys, "room_kind", "n_labelled", *MODELS, "diff"]
    return pd.concat(parts, ignore_index=True)[columns] if parts else \
        pd.DataFrame(columns=columns)


def accuracy_by_position(records: pd.DataFrame) -> pd.DataFrame:
    """Room accuracy per scenario, policy, position in the stream and room kind.

    Per run, each model's accuracy at a position and room kind is weighted by windows
    (see the module docstring). Columns: scenario, policy, position (0: the first
    recording streamed), room_kind ("all", "camera", "weak", "uncovered"), n_runs
    (runs with a counted play), n_labelled_mean (counted windows per run),
    acc_control_mean, acc_reinforced_rss_mean and acc_reinforced_mean (means over
    runs), diff_mean, diff_std and diff_se (the paired difference Reinforced (RSS
    only) - Control per run: mean, std with ddof = 1 and std / sqrt(n_runs)),
    below_2se (more than one run and diff_mean < -2 diff_se: the re-estimated model
    is worse than Control there), and the scenario's Control over every run
    (scenario_n_runs, scenario_n_labelled_mean, scenario_control_mean; Control does
    not depend on the policy, so a run's value is the mean over its policies).
    """
    frame = prepare_validation(records)
    problem = position_problem(frame)
    if problem is not None:
        raise GreenlocError(f"validation records: no room accuracy by position: {problem}")
    position = frame["position"].to_numpy(dtype=float)
    if (position < 0).any() or (position != np.round(position)).any():
        raise GreenlocError("validation records: column 'position' must hold integers >= 0")
    frame["position"] = frame["position"].astype(int)
    runs = run_accuracy_by_position(frame)
    rows = []
    for key, cell in runs.groupby(list(CELL_KEYS), sort=True):
        mean, std, se = paired_difference(cell["diff"].to_numpy(dtype=float))
        n = len(cell)
        rows.append({**dict(zip(CELL_KEYS, key, strict=True)), "n_runs": n,
                     "n_labelled_mean": float(cell["n_labelled"].mean()),
                     **{f"{m}_mean": float(cell[m].mean()) for m in MODELS},
                     "diff_mean": mean, "diff_std": std, "diff_se": se,
                     "below_2se": bool(n > 1 and mean < -2 * se)})
    out = pd.DataFrame(rows, columns=COLUMNS[:-3])
    scenario_keys = ["scenario", "run", "position", "room_kind"]
    per_run = runs.groupby(scenario_keys, sort=True)[["n_labelled", "acc_control"]].mean()
    g = per_run.reset_index().groupby(["scenario", "position", "room_kind"], sort=True)
    control = pd.DataFrame({"scenario_n_runs": g.size(),
                            "scenario_n_labelled_mean": g["n_labelled"].mean(),
                            "scenario_control_mean": g["acc_control"].mean()}).reset_index()
    out = out.merge(control, on=["scenario", "position", "room_kind"], how="left")
    out["_k"] = out["room_kind"].map({k: i for i, k in enumerate(KINDS)})
    return sort_by_policy(out, ["scenario"], ["position", "_k"]).drop(columns="_k")[
        list(COLUMNS)]
