"""The statistics of the SPHERE validation (paper section 5), as DataFrames.

A run is the rows sharing ``(scenario, policy, run)``; ``fraction`` is the share of
the run's test stream processed once the play is done. The reading of "at 25 % /
50 % / 100 % of the test stream" (paper Tables 1-2):

- the *point play* of a run at point p is its first play whose ``fraction``
  reaches p;
- Table 2 (dependence) takes the run's state at the point play, a 0/1
  indicator: the paper's stds are those of a Bernoulli variable;
- Table 1 (errors) takes the mean error over the plays of the *window* that ends
  at the point play: the plays with ``fraction`` in (p - window, p], always
  including the point play. The default window is a tenth of the stream: a single
  60 s play is one or two room visits and too noisy to stand for "the error of the
  model at that point", and a tenth is close to the granularity of the paper's
  own reading (one of its 16 test experiments is 1/16 of its stream).
  ``window=0`` gives the point play alone.

A run whose stream never reaches p is left out at p (``n`` counts the runs used).
Each public function checks its records once
(:func:`~greenloc.reports.checks.prepare_validation`).
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.records import DUTY_CYCLE_PREFIX
from greenloc.reports import paper
from greenloc.reports.checks import (
    TOL,
    check_energy,
    check_points,
    check_positive_int,
    check_window,
    pick,
    prepare_validation,
    underlying_problem,
)
from greenloc.reports.columns import (
    ACCURACY,
    ENERGY,
    PEER_ERRORS,
    RUN_ENERGY_NAMES,
    UNDERLYING,
    VAL_ERRORS,
    VAL_RUN_KEYS,
    unusable,
)
from greenloc.reports.energy_stats import energy_quantities, run_energy
from greenloc.reports.stats import (
    mean_std,
    order_policies,
    sort_by_policy,
    tradeoff,
)

DEFAULT_WINDOW = 0.1
"""Default Table 1 window, as a share of the test stream."""


def point_label(point: float) -> str:
    """``25``, ``50``, ``100``, ``33.3``: the column label of a point of the stream."""
    return f"{point * 100:.3g}" if point * 100 != round(point * 100) else f"{point * 100:.0f}"


def points_of(table: pd.DataFrame) -> list[tuple[str, float]]:
    """The (label, point) pairs of a table's ``p<label>_mean`` columns."""
    labs = [m.group(1) for c in table.columns if (m := re.fullmatch(r"p([\d.]+)_mean", c))]
    return [(lab, float(lab) / 100.0) for lab in labs]


def validation_errors(frame: pd.DataFrame) -> tuple[str, ...]:
    """The error columns of validation records: the three of every play, then the
    in-sample Underlying error and the peers' errors when the records hold them."""
    peers = tuple(c for c in PEER_ERRORS if unusable(frame, (c,), complete=False) is None)
    return (*VAL_ERRORS, *(() if underlying_problem(frame) else (UNDERLYING,)), *peers)


def validation_accuracies(frame: pd.DataFrame) -> tuple[str, ...]:
    """The room-accuracy columns of the models of :func:`validation_errors` that the
    records hold (none in records written before accuracy was recorded)."""
    return tuple(ACCURACY[e] for e in validation_errors(frame)
                 if unusable(frame, (ACCURACY[e],), complete=False) is None)


def at_points(records: pd.DataFrame, points: Sequence[float] = paper.POINTS,
              window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """One row per run and point: the point play, its S1 indicator, and each error
    averaged over the window of plays ending at the point play.

    Columns: scenario, policy, run, point, play (the point play), fraction (its
    fraction), in_s1 (bool), n_window (plays averaged), the errors of
    :func:`validation_errors` and the accuracies of :func:`validation_accuracies`.
    """
    frame = prepare_validation(records)
    return _at_points(frame, check_points(points), check_window(window))


def _at_points(frame: pd.DataFrame, pts: Sequence[float], window: float) -> pd.DataFrame:
    """:func:`at_points` of checked records (:func:`prepare_validation`), points and
    window."""
    errors = (*validation_errors(frame), *validation_accuracies(frame))
    keys = list(VAL_RUN_KEYS)
    key_values = [frame[k].to_numpy() for k in keys]
    frac_all = frame["fraction"].to_numpy(dtype=float)
    errs_all = frame[list(errors)].to_numpy(dtype=float)
    plays_all = frame["play"].to_numpy()
    s1_all = frame["in_s1"].to_numpy(dtype=bool)
    rows = []
    for first, run in _runs(frame, keys):
        frac, errs = frac_all[run], errs_all[run]
        for p in pts:
            reached = np.flatnonzero(frac >= p - TOL)
            if reached.size == 0:
                continue
            i = int(reached[0])
            in_window = (frac > p - window + TOL) & (np.arange(len(frac)) <= i)
            in_window[i] = True
            with warnings.catch_warnings():
                # an all-NaN window (no scored step) gives NaN, silently
                warnings.simplefilter("ignore", category=RuntimeWarning)
                means = np.nanmean(errs[in_window], axis=0)
            row = {k: v[first] for k, v in zip(keys, key_values, strict=True)}
            row.update(point=p, play=plays_all[run[i]], fraction=frac[i],
                       in_s1=bool(s1_all[run[i]]), n_window=int(in_window.sum()))
            row.update(dict(zip(errors, map(float, means), strict=True)))
            rows.append(row)
    columns = [*VAL_RUN_KEYS, "point", "play", "fraction", "in_s1", "n_window", *errors]
    return pd.DataFrame(rows, columns=columns)


def _runs(frame: pd.DataFrame, keys: list[str]) -> list[tuple[int, NDArray[np.intp]]]:
    """The rows of each group of ``keys``, in the groups' sorted order and each group's
    rows in record order (as ``groupby(keys, sort=True)`` gives them): the position of
    its first row and of all its rows. Array slices, not a frame per group."""
    ids = frame.groupby(keys, sort=True).ngroup().to_numpy()
    order = np.argsort(ids, kind="stable")
    order = order[ids[order] >= 0]  # rows with a missing key belong to no group
    if order.size == 0:
        return []
    starts = np.flatnonzero(np.diff(ids[order], prepend=-1))
    return [(int(run[0]), run) for run in np.split(order, starts[1:])]


def point_columns(values: pd.DataFrame, by: list[str], col: str,
                  pts: tuple[float, ...]) -> pd.DataFrame:
    """Per group of ``by``: ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` of ``col`` over the
    runs at each point P."""
    out = None
    for p in pts:
        sub = values[np.isclose(values["point"], p, atol=TOL)]
        g = sub.groupby(by, sort=True)[col]
        lab = point_label(p)
        part = pd.DataFrame({f"p{lab}_mean": g.mean(), f"p{lab}_std": g.std(ddof=1),
                             f"p{lab}_n": g.count()})
        out = part if out is None else out.join(part, how="outer")
    if out is None:
        raise GreenlocError("point_columns needs at least one point")
    for p in pts:
        lab = point_label(p)
        out[f"p{lab}_n"] = out[f"p{lab}_n"].fillna(0).astype(int)
    return out.reset_index()


MODELS = {
    "err_control_m": "Control",
    "err_reinforced_m": "Reinforced",
    "err_reinforced_rss_m": "Reinforced (RSS only)",
    UNDERLYING: "Underlying (in-sample)",
    "err_nearest_m": "Peer: nearest receiver",
    "err_knn_m": "Peer: k nearest neighbours",
    "err_forest_m": "Peer: random forest",
}
"""Table 1 model names: Reinforced is the system output (oracle-fused in S1), as
the paper's Reinforced row; Reinforced (RSS only) is the re-estimated model alone;
Underlying (in-sample) is a supervised fit of the test recording's own labels, an
upper reference the system never uses (a row only when the records hold it); the
peers are per-window classifiers trained on the same training recordings
(:mod:`greenloc.experiments.peers`)."""


def table1(records: pd.DataFrame, points: Sequence[float] = paper.POINTS, *,
           window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """Paper Table 1: distance error (m) per scenario, policy and model at points of
    the test stream, mean and std over runs.

    Rows: (scenario, policy, model) with model Control, Reinforced (system output),
    Reinforced (RSS only) and, when the records hold them, Underlying (in-sample) and
    the peers. Columns ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` for each point (P = 25,
    50, 100), and, when the records hold room accuracy, ``p<P>_acc_mean`` and
    ``p<P>_acc_std`` (the share of windows in the right room, read the same way).
    See the module docstring for the window reading.
    """
    frame = prepare_validation(records)
    pts = check_points(points)
    values = _at_points(frame, pts, check_window(window))
    accuracies = set(validation_accuracies(frame))
    parts = []
    for col in validation_errors(frame):
        part = point_columns(values, ["scenario", "policy"], col, pts)
        if ACCURACY[col] in accuracies:
            acc = point_columns(values, ["scenario", "policy"], ACCURACY[col], pts)
            keep = {f"p{point_label(p)}_{s}": f"p{point_label(p)}_acc_{s}"
                    for p in pts for s in ("mean", "std")}
            acc = acc[["scenario", "policy", *keep]].rename(columns=keep)
            part = part.merge(acc, on=["scenario", "policy"], how="left")
        part.insert(2, "model", MODELS[col])
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    out["_m"] = out["model"].map({m: i for i, m in enumerate(MODELS.values())})
    return sort_by_policy(out, ["scenario"], ["_m"]).drop(columns="_m")


def _weighted(values: np.ndarray, weights: np.ndarray, keep: np.ndarray) -> float:
    total = weights[keep].sum()
    return float((values[keep] * weights[keep]).sum() / total) if total else math.nan


def stream_accuracy(records: pd.DataFrame) -> pd.DataFrame:
    """Room accuracy and distance error of every model over the whole stream and over
    its second half, per scenario, policy and model: per run, the share of the labelled
    windows in the right room and the mean error per labelled window (each play
    weighted by ``n_labelled``); then the mean and std over runs.

    Columns: scenario, policy, model, runs, acc_mean, acc_std, err_mean, err_std,
    acc_half2_mean, err_half2_mean. Empty when the records hold no accuracy.
    """
    frame = prepare_validation(records, ("n_labelled",))
    accs = set(validation_accuracies(frame))
    models = [e for e in validation_errors(frame) if ACCURACY[e] in accs]
    w = frame["n_labelled"].to_numpy(dtype=float)
    second = frame["fraction"].to_numpy(dtype=float) > 0.5 + TOL
    columns = {c: frame[c].to_numpy(dtype=float) for e in models for c in (e, ACCURACY[e])}
    scenarios, policies = frame["scenario"].to_numpy(), frame["policy"].to_numpy()
    runs_of: dict[tuple[Any, Any], list[NDArray[np.intp]]] = {}
    for first, run in _runs(frame, list(VAL_RUN_KEYS)):
        runs_of.setdefault((scenarios[first], policies[first]), []).append(run)
    rows = []
    for (scenario, policy), runs in runs_of.items():
        for err in models:
            per_run = []
            for run in runs:
                a, e = columns[ACCURACY[err]][run], columns[err][run]
                rw, h2 = w[run], second[run]
                ok = np.isfinite(a) & (rw > 0)
                per_run.append((_weighted(a, rw, ok), _weighted(e, rw, ok),
                                _weighted(a, rw, ok & h2), _weighted(e, rw, ok & h2)))
            v = np.array(per_run)
            rows.append({"scenario": scenario, "policy": policy, "model": MODELS[err],
                         "runs": len(v), "acc_mean": float(np.nanmean(v[:, 0])),
                         "acc_std": float(np.nanstd(v[:, 0], ddof=1)) if len(v) > 1
                         else math.nan,
                         "err_mean": float(np.nanmean(v[:, 1])),
                         "err_std": float(np.nanstd(v[:, 1], ddof=1)) if len(v) > 1
                         else math.nan,
                         "acc_half2_mean": float(np.nanmean(v[:, 2])),
                         "err_half2_mean": float(np.nanmean(v[:, 3]))})
    return pd.DataFrame(rows, columns=["scenario", "policy", "model", "runs", "acc_mean",
                                       "acc_std", "err_mean", "err_std", "acc_half2_mean",
                                       "err_half2_mean"])


def table2(records: pd.DataFrame, points: Sequence[float] = paper.POINTS) -> pd.DataFrame:
    """Paper Table 2: dependence = share of runs in S1 at the point play, mean and std
    over runs of the 0/1 indicator (std with ddof = 1), per scenario and policy.

    Columns ``p<P>_mean``, ``p<P>_std``, ``p<P>_n`` for each point.
    """
    frame = prepare_validation(records)
    pts = check_points(points)
    values = _at_points(frame, pts, 0.0)
    values["in_s1"] = values["in_s1"].astype(float)
    return sort_by_policy(point_columns(values, ["scenario", "policy"], "in_s1", pts),
                          ["scenario"])


def energy_at_points(records: pd.DataFrame,
                     points: Sequence[float] = paper.POINTS) -> pd.DataFrame:
    """The energy of the runs up to points of the stream, as Tables 1-2 read them.

    Per run and point, the energy columns are summed over the plays up to and
    including the point play. Rows: (scenario, policy, quantity) for each quantity
    of :data:`~greenloc.reports.columns.RUN_ENERGY`; columns ``p<P>_mean``,
    ``p<P>_std``, ``p<P>_n`` (mean and std over runs).
    """
    frame = prepare_validation(records)
    check_energy(frame, "validation records")
    pts = check_points(points)
    keys = list(VAL_RUN_KEYS)
    cumulative = frame.groupby(keys, sort=False)[list(ENERGY)].cumsum()
    totals = pd.concat([frame[[*keys, "play"]], cumulative], axis=1)
    values = _at_points(frame, pts, 0.0)[[*keys, "point", "play"]]
    sums = values.merge(totals, on=[*keys, "play"], how="left")
    values = pd.concat([values, energy_quantities(sums)], axis=1)
    parts = []
    for i, quantity in enumerate(RUN_ENERGY_NAMES):
        part = point_columns(values, ["scenario", "policy"], quantity, pts)
        part.insert(2, "quantity", quantity)
        part["_q"] = i
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    return sort_by_policy(out, ["scenario"], ["_q"]).drop(columns="_q")


def validation_energy(records: pd.DataFrame) -> pd.DataFrame:
    """Per scenario and policy: ``n_runs`` and the energy quantities of each run's whole
    stream, ``<q>_mean`` and ``<q>_std`` over runs."""
    frame = prepare_validation(records)
    check_energy(frame, "validation records")
    runs = run_energy(frame, VAL_RUN_KEYS)
    return sort_by_policy(mean_std(runs, ["scenario", "policy"], RUN_ENERGY_NAMES, "n_runs"),
                          ["scenario"])


def run_counts(records: pd.DataFrame) -> pd.DataFrame:
    """Runs per scenario and policy (columns scenario, policy, n_runs)."""
    frame = prepare_validation(records)
    runs = frame.drop_duplicates(list(VAL_RUN_KEYS))
    counts = runs.groupby(["scenario", "policy"], sort=True).size().rename("n_runs")
    return sort_by_policy(counts.reset_index(), ["scenario"])


def stream_part(fraction: np.ndarray, parts: int) -> np.ndarray:
    """The part 1..``parts`` of the stream each fraction falls in: (k-1)/parts < f <= k/parts."""
    return np.clip(np.ceil(fraction * parts - TOL), 1, parts).astype(int)


def headroom_share(records: pd.DataFrame, parts: int = 4) -> pd.DataFrame:
    """The share of the headroom closed: (Control - Reinforced RSS only) / (Control -
    Underlying in-sample), per scenario, policy and part of the stream.

    Only plays with the three errors and Control - Underlying > 0 count. Per run and
    part, the share is the sum over those plays of Control - Reinforced (RSS only)
    divided by the sum of Control - Underlying; 1 means the run's model got as close
    as the in-sample fit, 0 no closer than Control, below 0 worse than Control. The
    stream is cut into ``parts`` equal parts of ``fraction`` (default quarters), and
    a last row per scenario and policy covers the whole stream.

    Columns: scenario, policy, stream_from, stream_to (the part is fractions in
    (stream_from, stream_to]), n_runs (runs with a counted play in the part),
    n_plays_mean (counted plays per run), headroom_m_mean and closed_m_mean (the
    run's mean Control - Underlying and Control - Reinforced over its counted plays,
    averaged over runs), share_mean, share_std (ddof = 1) and share_se
    (std / sqrt(n_runs)).
    """
    frame = prepare_validation(records)
    problem = underlying_problem(frame)
    if problem is not None:
        raise GreenlocError(f"validation records: no headroom without the in-sample "
                            f"Underlying error: {problem}")
    parts = check_positive_int(parts, "parts")
    headroom = (frame["err_control_m"] - frame[UNDERLYING]).to_numpy(dtype=float)
    closed = (frame["err_control_m"] - frame["err_reinforced_rss_m"]).to_numpy(dtype=float)
    counted = np.isfinite(headroom) & np.isfinite(closed) & (headroom > 0)
    plays = frame.loc[counted, list(VAL_RUN_KEYS)].assign(
        headroom=headroom[counted], closed=closed[counted],
        part=stream_part(frame.loc[counted, "fraction"].to_numpy(dtype=float), parts))
    per_run = pd.concat([
        plays.groupby([*VAL_RUN_KEYS, "part"], sort=True).agg(
            headroom_sum=("headroom", "sum"), closed_sum=("closed", "sum"),
            n_plays=("headroom", "size")).reset_index(),
        plays.groupby(list(VAL_RUN_KEYS), sort=True).agg(
            headroom_sum=("headroom", "sum"), closed_sum=("closed", "sum"),
            n_plays=("headroom", "size")).reset_index().assign(part=parts + 1),
    ], ignore_index=True)
    per_run["share"] = per_run["closed_sum"] / per_run["headroom_sum"]
    per_run["headroom_m"] = per_run["headroom_sum"] / per_run["n_plays"]
    per_run["closed_m"] = per_run["closed_sum"] / per_run["n_plays"]
    g = per_run.groupby(["scenario", "policy", "part"], sort=True)
    out = pd.DataFrame({
        "n_runs": g.size(), "n_plays_mean": g["n_plays"].mean(),
        "headroom_m_mean": g["headroom_m"].mean(), "closed_m_mean": g["closed_m"].mean(),
        "share_mean": g["share"].mean(), "share_std": g["share"].std(ddof=1),
    }).reset_index()
    out["share_se"] = out["share_std"] / np.sqrt(out["n_runs"])
    whole = out["part"] > parts
    out.insert(2, "stream_from", np.where(whole, 0.0, (out["part"] - 1) / parts))
    out.insert(3, "stream_to", np.where(whole, 1.0, out["part"] / parts))
    return sort_by_policy(out, ["scenario"], ["part"]).drop(columns="part")


def paired_difference(d: NDArray[np.float64]) -> tuple[float, float, float]:
    """Mean, standard deviation and standard error (``std / sqrt(n)``) of paired
    differences ``d`` (one per run); NaN where ``d`` has too few values (none for the
    mean, one for the others)."""
    n = int(d.size)
    mean = float(d.mean()) if n else math.nan
    std = float(d.std(ddof=1)) if n > 1 else math.nan
    return mean, std, std / math.sqrt(n) if n > 1 else math.nan


def reinforced_vs_control_test(records: pd.DataFrame, scenario: str, *, point: float = 1.0,
                               window: float = DEFAULT_WINDOW) -> pd.DataFrame:
    """Paired comparison per policy at ``point`` (default 100 %) of the stream.

    For each run d = Control - Reinforced (RSS only), both read as in Table 1.
    Columns: policy, n_runs, control_mean_m, reinforced_rss_mean_m, mean_diff_m,
    std_diff_m, se_m (std / sqrt(n)), t (mean / se) and ``exceeds_2se``: True when
    the mean difference is above twice its standard error (Reinforced better).
    """
    frame = pick(prepare_validation(records), "scenario", str(scenario), "scenario")
    values = _at_points(frame, check_points((point,)), check_window(window))
    rows = []
    for policy in order_policies(list(frame["policy"].unique())):
        sub = values[values["policy"] == policy]
        sub = sub.dropna(subset=["err_control_m", "err_reinforced_rss_m"])
        d = (sub["err_control_m"] - sub["err_reinforced_rss_m"]).to_numpy(dtype=float)
        n = int(d.size)
        mean, std, se = paired_difference(d)
        if n < 2:
            t = math.nan
        elif se > 0:
            t = mean / se
        else:
            t = math.copysign(math.inf, mean) if mean != 0 else math.nan
        rows.append({
            "policy": policy, "n_runs": n,
            "control_mean_m": float(sub["err_control_m"].mean()) if n else math.nan,
            "reinforced_rss_mean_m": float(sub["err_reinforced_rss_m"].mean()) if n else math.nan,
            "mean_diff_m": mean, "std_diff_m": std, "se_m": se, "t": float(t),
            "exceeds_2se": bool(n > 1 and mean > 2 * se),
        })
    return pd.DataFrame(rows)


def oracle_use(records: pd.DataFrame) -> pd.DataFrame:
    """Per scenario and policy: runs, plays per run, the share of all plays in S1 and
    the oracle seconds per run (mean and std over runs)."""
    frame = prepare_validation(records, ("oracle_seconds",))
    per_run = frame.groupby(list(VAL_RUN_KEYS), sort=True).agg(
        plays=("play", "count"), dependence=("in_s1", "mean"),
        oracle_seconds=("oracle_seconds", "sum"),
    ).reset_index()
    g = per_run.groupby(["scenario", "policy"], sort=True)
    out = pd.DataFrame({
        "n_runs": g.size(), "plays_per_run": g["plays"].mean(),
        "dependence_mean": g["dependence"].mean(), "dependence_std": g["dependence"].std(ddof=1),
        "oracle_seconds_mean": g["oracle_seconds"].mean(),
        "oracle_seconds_std": g["oracle_seconds"].std(ddof=1),
    }).reset_index()
    return sort_by_policy(out, ["scenario"])


def validation_tradeoff(records: pd.DataFrame, scenario: str, *,
                        window: float = DEFAULT_WINDOW,
                        error: str = "err_reinforced_m") -> pd.DataFrame:
    """Per policy of ``scenario``, the error at 100 % of the stream (read as in Table 1)
    against the energy of the whole stream (see :func:`tradeoff`); a run that never
    reaches 100 % is left out. With room accuracy in the records, the model's accuracy
    read the same way is in ``accuracy_mean`` and ``accuracy_std``."""
    if error not in VAL_ERRORS:
        raise GreenlocError(f"error must be one of {', '.join(VAL_ERRORS)}, not {error!r}")
    frame = pick(prepare_validation(records), "scenario", str(scenario), "scenario")
    check_energy(frame, "validation records")
    ends = _at_points(frame, (1.0,), check_window(window))
    runs = ends.merge(run_energy(frame, VAL_RUN_KEYS), on=list(VAL_RUN_KEYS))
    accuracy = ACCURACY[error] if ACCURACY[error] in runs.columns else None
    return tradeoff(runs, error, accuracy)


def run_share_and_accuracy(frame: pd.DataFrame) -> pd.DataFrame:
    """Per run (scenario, policy, run): ``dependence`` (the share of its plays in S1), the
    system output's error ``err_m`` (mean over plays) and room accuracy ``acc`` (the share
    of the labelled windows in the right room, plays weighted by ``n_labelled``; NaN
    without accuracy in the records), over the whole stream."""
    has_acc = "acc_reinforced" in frame.columns and "n_labelled" in frame.columns
    w = frame["n_labelled"].to_numpy(float) if has_acc else np.zeros(len(frame))
    a = frame["acc_reinforced"].to_numpy(float) if has_acc else np.full(len(frame), np.nan)
    ok = np.isfinite(a) & (w > 0)
    tmp = frame[list(VAL_RUN_KEYS)].assign(
        s1=frame["in_s1"].astype(float), err=frame["err_reinforced_m"].astype(float),
        aw=np.where(ok, a * w, 0.0), w=np.where(ok, w, 0.0))
    g = tmp.groupby(list(VAL_RUN_KEYS), sort=True)
    out = pd.DataFrame({"dependence": g["s1"].mean(), "err_m": g["err"].mean(),
                        "acc": g["aw"].sum() / g["w"].sum().replace(0.0, np.nan)})
    return out.reset_index()


def duty_cycle_comparison(records: pd.DataFrame) -> pd.DataFrame:
    """Each learning policy against the duty cycle matched to its energy, run by run.

    The records' ``duty-cycle@<policy>`` runs turned the oracles on in as many plays
    as ``<policy>`` did in the same run
    (:func:`greenloc.experiments.validation.matched_duty_cycle`),
    over the same plays. Per scenario and policy with such a peer, over the runs both
    hold: ``n_runs``; the policy's and the timer's dependence, average power (W),
    whole-stream error of the system output (m) and room accuracy; the paired
    differences timer - policy in error (``err_gain_m``: positive when the policy is
    more accurate) and policy - timer in accuracy (``acc_gain``), each with its
    standard error over runs (``_se``), and ``verdict``: ``"policy"`` when the
    policy's error gain exceeds twice its standard error, ``"timer"`` when the
    timer's does, else ``"tie"``.
    """
    frame = prepare_validation(records)
    runs = run_share_and_accuracy(frame)
    if unusable(frame, ENERGY, complete=True) is None:
        runs = runs.merge(run_energy(frame, VAL_RUN_KEYS)[[*VAL_RUN_KEYS, "power_w"]],
                          on=list(VAL_RUN_KEYS))
    else:
        runs = runs.assign(power_w=np.nan)
    rows = []
    for scenario, sub in runs.groupby("scenario", sort=True):
        for policy in order_policies(list(sub["policy"].unique())):
            peer = f"{DUTY_CYCLE_PREFIX}{policy}"
            if peer not in set(sub["policy"]):
                continue
            both = sub[sub["policy"] == policy].merge(
                sub[sub["policy"] == peer], on=["scenario", "run"], suffixes=("", "_timer"))
            n = len(both)
            err_gain = (both["err_m_timer"] - both["err_m"]).to_numpy(float)
            acc_gain = (both["acc"] - both["acc_timer"]).to_numpy(float)
            row: dict[str, Any] = {"scenario": scenario, "policy": policy, "n_runs": n}
            for q in ("dependence", "power_w", "err_m", "acc"):
                row[q] = float(both[q].mean())
                row[f"{q}_timer"] = float(both[f"{q}_timer"].mean())
            for name, d in (("err_gain_m", err_gain), ("acc_gain", acc_gain)):
                row[name], _, row[f"{name}_se"] = paired_difference(d[np.isfinite(d)])
            gain, se = row["err_gain_m"], row["err_gain_m_se"]
            row["verdict"] = ("policy" if n > 1 and gain > 2 * se else
                              "timer" if n > 1 and gain < -2 * se else "tie")
            rows.append(row)
    columns = ["scenario", "policy", "n_runs", *(f"{q}{t}" for q in ("dependence", "power_w",
               "err_m", "acc") for t in ("", "_timer")), "err_gain_m", "err_gain_m_se",
               "acc_gain", "acc_gain_se", "verdict"]
    return pd.DataFrame(rows, columns=columns)


def stream_matrix(frame: pd.DataFrame, col: str, x: str, bins: int) -> pd.DataFrame:
    """Runs x positions matrix of ``col``: per play (1-based), or per bin of the stream
    (the mean of the run's plays whose fraction falls in the bin, at the bin's end in %)."""
    if x == "play":
        pos = frame["play"].astype(float) + 1.0
    else:
        part = stream_part(frame["fraction"].to_numpy(dtype=float), bins)
        pos = pd.Series(part / bins * 100.0, index=frame.index)
    tmp = frame.assign(_x=pos)
    return tmp.pivot_table(index=list(VAL_RUN_KEYS), columns="_x", values=col,
                           aggfunc="mean", observed=True)
