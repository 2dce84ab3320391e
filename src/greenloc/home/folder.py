"""Recording folders: packet-level tables, their checks, and their windowing.

A recording folder holds::

    rss.csv          t,<AP>,<AP>,...           one row per packet, RSS in dBm, empty = not heard
    oracles.csv      sensor,start,end[,location]   detection intervals of the oracle sensors
    labels.csv       start,end,location        optional: where the person was (training, scoring)
    corrections.csv  start,end,location        optional: where the user said the person was
    recording.toml   start = .., end = ..      optional: the recording's time span in seconds

Every reader of recorded data builds the same packet-level tables
(:class:`RecordingTables`) and hands them to :func:`window_tables`, the one
windowing path: :func:`read_recording` for a folder, and the SPHERE loader for
the SPHERE layout. ``docs/format.md`` states every rule.
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from greenloc.atomic import write_text
from greenloc.errors import GreenlocError
from greenloc.home.csvfile import Table, check_non_decreasing, read_table, text_column
from greenloc.home.deployment import Deployment, Oracle
from greenloc.home.recording import Recording
from greenloc.home.windows import (
    Windows,
    centre_labels,
    interval_counts,
    weak_windows,
    window_means,
)
from greenloc.observations import NO_LABEL

FloatArray = NDArray[np.float64]
MAX_WINDOWS = 10_000_000
"""Most windows a recording may span (1 s windows: about 116 days)."""
IntArray = NDArray[np.int64]
StrArray = NDArray[np.str_]

RSS_FILE = "rss.csv"
ORACLES_FILE = "oracles.csv"
LABELS_FILE = "labels.csv"
CORRECTIONS_FILE = "corrections.csv"
SPAN_FILE = "recording.toml"
RSS_MIN_DBM = -130.0
"""Lowest RSS accepted, in dBm (below any BLE receiver's sensitivity)."""
RSS_MAX_DBM = 0.0
"""Highest RSS accepted, in dBm (1 mW at the receiver: no wearable gets near it)."""
OVERLAP_TOL_S = 1e-6
"""Intervals of one sensor (or labels) may overlap by this many seconds (rounding)."""
TIME_LIMIT_S = 1e10
"""Largest magnitude of a time in seconds (year 2286 in Unix time): times in
milliseconds, or far off, are refused before any arithmetic."""
GAP_MIN_S = 3600.0
GAP_MAX_SHARE = 0.5
"""A stray timestamp: a gap without packets longer than ``GAP_MIN_S`` (an hour) and
than ``GAP_MAX_SHARE`` (half) of the recording's span is refused, naming the row on
the smaller side of the gap; split such a recording into two folders."""

_ORACLE_COLUMNS = ("sensor", "start", "end", "location")
_LABEL_COLUMNS = ("start", "end", "location")
_SPAN_KEYS = ("start", "end")


# ----------------------------------------------------------------------------- tables


@dataclass(frozen=True, eq=False)
class Origin:
    """Where the rows of a table come from: file and 1-based line of each row."""

    files: tuple[str, ...]
    file_index: IntArray
    lines: IntArray

    @classmethod
    def of_table(cls, table: Table) -> Origin:
        """The rows of a CSV file read by :func:`~greenloc.home.csvfile.read_table`."""
        return cls((str(table.path),), np.zeros(table.lines.size, dtype=np.int64), table.lines)

    @classmethod
    def written(cls, path: str, n_rows: int) -> Origin:
        """Rows as :func:`write_recording` would write them to ``path`` (lines 2, 3, ...)."""
        return cls((path,), np.zeros(n_rows, dtype=np.int64),
                   np.arange(2, n_rows + 2, dtype=np.int64))

    @classmethod
    def concat(cls, origins: Sequence[Origin]) -> Origin:
        """The rows of several tables, one after the other."""
        files = tuple(f for o in origins for f in o.files)
        offsets = np.cumsum([0, *(len(o.files) for o in origins)])[:-1]
        return cls(files,
                   np.concatenate([o.file_index + k for o, k in zip(origins, offsets,
                                                                    strict=True)]
                                  or [np.zeros(0, dtype=np.int64)]).astype(np.int64),
                   np.concatenate([o.lines for o in origins]
                                  or [np.zeros(0, dtype=np.int64)]).astype(np.int64))

    def where(self, row: int) -> str:
        """``"<file>: line <n>"`` of row ``row``."""
        return f"{self.files[int(self.file_index[row])]}: line {int(self.lines[row])}"

    @property
    def header(self) -> str:
        """``"<file>: line 1"`` of the (first) file."""
        return f"{self.files[0]}: line 1" if self.files else "(no file): line 1"

    @property
    def name(self) -> str:
        """The (first) file."""
        return self.files[0] if self.files else "(no file)"


@dataclass(frozen=True, eq=False)
class RssTable:
    """The packets of a recording: one row per packet.

    Attributes
    ----------
    t_s : ndarray (P,)
        Time of each packet in seconds, non-decreasing.
    rss_dbm : ndarray (P, M)
        RSS in dBm of each packet at each access point, NaN where not heard.
    ap_names : tuple of str
        The M access points (columns), a subset of the deployment's.
    origin : Origin, optional
        Where the rows come from (default: lines 2.. of ``rss.csv``).
    """

    t_s: FloatArray
    rss_dbm: FloatArray
    ap_names: tuple[str, ...]
    origin: Origin = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        rss = np.asarray(self.rss_dbm, dtype=np.float64)
        if t.ndim != 1 or rss.shape != (t.size, len(self.ap_names)):
            raise GreenlocError(
                f"RssTable: t_s must be (P,) and rss_dbm (P, {len(self.ap_names)}), got "
                f"{t.shape} and {rss.shape}")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "rss_dbm", rss)
        object.__setattr__(self, "ap_names", tuple(self.ap_names))
        if self.origin is None:
            object.__setattr__(self, "origin", Origin.written(RSS_FILE, t.size))


@dataclass(frozen=True, eq=False)
class Intervals:
    """Time intervals with a location each: oracle detections or location labels.

    Attributes
    ----------
    start_s, end_s : ndarray (K,)
        Start and end of each interval in seconds (``start <= end``; a
        zero-length interval is one instant, such as a camera frame).
    location : ndarray (K,) of str
        Location of each interval, ``""`` where not given (an oracle covering
        one location).
    sensor : ndarray (K,) of str, optional
        Oracle sensor of each interval (oracle detections); None for labels.
    origin : Origin, optional
        Where the rows come from (default: lines 2.. of ``oracles.csv`` or
        ``labels.csv``).
    """

    start_s: FloatArray
    end_s: FloatArray
    location: StrArray
    sensor: StrArray | None = None
    origin: Origin = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        start = np.asarray(self.start_s, dtype=np.float64)
        end = np.asarray(self.end_s, dtype=np.float64)
        loc = np.asarray(self.location, dtype=str)
        k = start.size
        if start.shape != (k,) or end.shape != (k,) or loc.shape != (k,):
            raise GreenlocError("Intervals: start_s, end_s and location must be (K,) arrays")
        set_ = object.__setattr__
        set_(self, "start_s", start)
        set_(self, "end_s", end)
        set_(self, "location", loc)
        if self.sensor is not None:
            sensor = np.asarray(self.sensor, dtype=str)
            if sensor.shape != (k,):
                raise GreenlocError("Intervals: sensor must be a (K,) array")
            set_(self, "sensor", sensor)
        if self.origin is None:
            set_(self, "origin", Origin.written(
                ORACLES_FILE if self.sensor is not None else LABELS_FILE, k))

    def __len__(self) -> int:
        return int(self.start_s.size)

    @classmethod
    def concat(cls, parts: Sequence[Intervals]) -> Intervals:
        """Several tables of oracle detections, one after the other."""
        return cls(start_s=np.concatenate([p.start_s for p in parts] or [np.zeros(0)]),
                   end_s=np.concatenate([p.end_s for p in parts] or [np.zeros(0)]),
                   location=np.concatenate([p.location for p in parts]
                                           or [np.zeros(0, dtype=str)]),
                   sensor=np.concatenate([_sensors(p) for p in parts]
                                         or [np.zeros(0, dtype=str)]),
                   origin=Origin.concat([p.origin for p in parts]))


def _sensors(part: Intervals) -> StrArray:
    if part.sensor is None:
        raise GreenlocError("Intervals.concat joins oracle detections: every part needs sensors")
    return part.sensor


@dataclass(frozen=True, eq=False)
class RecordingTables:
    """A recording before windowing: what a recording folder holds.

    Attributes
    ----------
    name : str
        Name of the recording (its folder's name).
    rss : RssTable
        The packets.
    oracles : Intervals
        Oracle detections (``sensor`` set).
    labels : Intervals or None
        Location labels, None if the recording has none.
    corrections : Intervals or None
        The user's corrections (hard labels for the windows they overlap), None if
        the recording has none.
    start_s, end_s : float or None
        The recording's time span, when known (``recording.toml``).
    span_origin : str, optional
        Where the span comes from (a file), for messages.
    """

    name: str
    rss: RssTable
    oracles: Intervals
    labels: Intervals | None = None
    start_s: float | None = None
    end_s: float | None = None
    span_origin: str = SPAN_FILE
    corrections: Intervals | None = None

    def __post_init__(self) -> None:
        if self.oracles.sensor is None:
            raise GreenlocError(f"recording {self.name!r}: oracle intervals need a sensor each")
        for what, iv in (("label", self.labels), ("correction", self.corrections)):
            if iv is not None and iv.sensor is not None:
                raise GreenlocError(f"recording {self.name!r}: {what} intervals have no sensor")
        for key in ("start_s", "end_s"):
            value = getattr(self, key)
            if value is not None and not (isinstance(value, int | float)
                                          and not isinstance(value, bool)
                                          and math.isfinite(value)
                                          and abs(value) <= TIME_LIMIT_S):
                raise GreenlocError(f"{self.span_origin}: recording {self.name!r}: {key} must "
                                    f"be a finite number of seconds within "
                                    f"+-{TIME_LIMIT_S:g} (check its start and end times), "
                                    f"got {value!r}")
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise GreenlocError(f"recording {self.name!r}: end ({self.end_s}) must be after "
                                f"start ({self.start_s})")


# ----------------------------------------------------------------------------- checks


def _finite(origin: Origin, v: FloatArray, col: str, *, limited: bool = False) -> None:
    """Times: finite and, when ``limited`` (the packets' times, which set the
    windows), of magnitude at most :data:`TIME_LIMIT_S`. Intervals far outside the
    windows are clipped, so only their finiteness matters."""
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        row = int(bad[0])
        what = "is empty" if np.isnan(v[row]) else f"is {v[row]}, not a finite number"
        raise GreenlocError(f"{origin.where(row)}: column {col} {what}")
    far = np.flatnonzero(np.abs(v) > TIME_LIMIT_S) if limited else np.zeros(0, dtype=int)
    if far.size:
        row = int(far[0])
        raise GreenlocError(f"{origin.where(row)}: column {col}: {v[row]:g} s is beyond "
                            f"+-{TIME_LIMIT_S:g} s (times are seconds: not milliseconds, "
                            "nor a time far off)")


def _rss_values(rss: RssTable, deployment: Deployment) -> FloatArray:
    """(P, M) RSS in the deployment's AP order, checked."""
    origin = rss.origin
    unknown = [a for a in rss.ap_names if a not in deployment.ap_names]
    if unknown:
        raise GreenlocError(
            f"{origin.header}: unknown access point column(s) {', '.join(map(repr, unknown))}; "
            f"the deployment's access points: {', '.join(deployment.ap_names)}")
    if len(set(rss.ap_names)) != len(rss.ap_names):
        raise GreenlocError(f"{origin.header}: an access point column appears twice")
    if not rss.ap_names:
        raise GreenlocError(f"{origin.header}: no access point column; expected t and one "
                            f"column per access point ({', '.join(deployment.ap_names)})")
    if rss.t_s.size == 0:
        raise GreenlocError(f"{origin.name}: no packets (only a header): an empty recording, "
                            "no RSS at all")
    _finite(origin, rss.t_s, "t", limited=True)
    check_non_decreasing(origin, rss.t_s, "t")
    v = rss.rss_dbm
    bad = np.isinf(v) | (v > RSS_MAX_DBM) | (v < RSS_MIN_DBM)
    if bad.any():
        row, col = (int(x[0]) for x in np.nonzero(bad))
        raise GreenlocError(
            f"{origin.where(row)}: column {rss.ap_names[col]}: {v[row, col]} dBm is outside "
            f"the physical range of RSS [{RSS_MIN_DBM:g}, {RSS_MAX_DBM:g}] dBm")
    if np.isnan(v).all():
        raise GreenlocError(
            f"{origin.name}: no RSS at all: every value of {', '.join(rss.ap_names)} is empty "
            "(no access point heard the wearable)")
    out = np.full((v.shape[0], len(deployment.ap_names)), np.nan)
    for j, ap in enumerate(rss.ap_names):
        out[:, deployment.ap_names.index(ap)] = v[:, j]
    return out


def _check_intervals(iv: Intervals) -> None:
    _finite(iv.origin, iv.start_s, "start")
    _finite(iv.origin, iv.end_s, "end")
    bad = np.flatnonzero(iv.start_s > iv.end_s)
    if bad.size:
        row = int(bad[0])
        raise GreenlocError(
            f"{iv.origin.where(row)}: timestamps go backwards: interval start "
            f"{iv.start_s[row]} > end {iv.end_s[row]}")


def _no_overlap(iv: Intervals, rows: IntArray, what: str) -> None:
    """Intervals ``rows`` (of one sensor, or the labels) must not overlap."""
    if rows.size < 2:
        return
    order = rows[np.argsort(iv.start_s[rows], kind="stable")]
    s, e = iv.start_s[order], iv.end_s[order]
    hit = np.flatnonzero(s[1:] < e[:-1] - OVERLAP_TOL_S)
    if hit.size:
        later, earlier = int(order[hit[0] + 1]), int(order[hit[0]])
        raise GreenlocError(
            f"{iv.origin.where(later)}: interval [{iv.start_s[later]}, {iv.end_s[later]}] "
            f"overlaps [{iv.start_s[earlier]}, {iv.end_s[earlier]}] "
            f"({iv.origin.where(earlier)}): {what} must not overlap")


def _location_index(iv: Intervals, row: int, name: str, deployment: Deployment) -> int:
    try:
        return deployment.locations.index(name)
    except ValueError:
        raise GreenlocError(
            f"{iv.origin.where(row)}: unknown location {name!r}; valid locations: "
            f"{', '.join(deployment.locations)}") from None


def _oracle_rows(iv: Intervals, deployment: Deployment) -> tuple[IntArray, IntArray]:
    """Per row, the index of its oracle in ``deployment.oracles`` and of its location."""
    assert iv.sensor is not None
    by_name = {o.name: k for k, o in enumerate(deployment.oracles)}
    names, inverse = np.unique(iv.sensor, return_inverse=True)
    codes = np.empty(names.size, dtype=np.int64)
    for u, name in enumerate(names.tolist()):
        if name not in by_name:
            row = int(np.flatnonzero(inverse == u)[0])
            what = "an empty sensor name" if not name else f"unknown sensor {name!r}"
            raise GreenlocError(
                f"{iv.origin.where(row)}: {what}; the deployment's oracles: "
                f"{', '.join(by_name) or '(none)'}")
        codes[u] = by_name[name]
    sensor = codes[inverse]
    _check_intervals(iv)
    loc = np.empty(len(iv), dtype=np.int64)
    for k, o in enumerate(deployment.oracles):
        rows = np.flatnonzero(sensor == k)
        if rows.size == 0:
            continue
        loc[rows] = _covered_locations(iv, rows, o, deployment)
        _no_overlap(iv, rows, f"the detections of {o.name}")
    return sensor, loc


def _covered_locations(iv: Intervals, rows: IntArray, oracle: Oracle,
                       deployment: Deployment) -> IntArray:
    given = iv.location[rows]
    out = np.empty(rows.size, dtype=np.int64)
    for value in np.unique(given).tolist():
        sel = given == value
        first = int(rows[np.flatnonzero(sel)[0]])
        if value == "":
            if len(oracle.covers) != 1:
                raise GreenlocError(
                    f"{iv.origin.where(first)}: no location for {oracle.name}, which covers "
                    f"{', '.join(oracle.covers)}: name the location of each of its rows")
            value = oracle.covers[0]
        else:
            _location_index(iv, first, value, deployment)
            if value not in oracle.covers:
                raise GreenlocError(
                    f"{iv.origin.where(first)}: {oracle.name} does not cover {value!r} "
                    f"(it covers {', '.join(oracle.covers)})")
        out[sel] = deployment.locations.index(value)
    return out


def _location_codes(iv: Intervals, deployment: Deployment) -> IntArray:
    """Location index of each interval (none may be empty or unknown)."""
    empty = np.flatnonzero(iv.location == "")
    if empty.size:
        raise GreenlocError(f"{iv.origin.where(int(empty[0]))}: empty location")
    names, inverse = np.unique(iv.location, return_inverse=True)
    codes = np.array([_location_index(iv, int(np.flatnonzero(inverse == u)[0]), n, deployment)
                      for u, n in enumerate(names.tolist())], dtype=np.int64)
    return codes[inverse].astype(np.int64)


def _correction_rows(iv: Intervals, deployment: Deployment) -> IntArray:
    """Location index of each correction, the corrections checked: a known location,
    ``start <= end``, no two overlapping (in any order)."""
    codes = _location_codes(iv, deployment)
    _check_intervals(iv)
    _no_overlap(iv, np.arange(len(iv)), "corrections (one person, one place: merge or "
                "split them)")
    return codes


def _label_rows(iv: Intervals, deployment: Deployment) -> IntArray:
    """Location index of each label interval, the intervals checked."""
    codes = _location_codes(iv, deployment)
    _check_intervals(iv)
    back = np.flatnonzero(np.diff(iv.start_s) < 0)
    if back.size:
        row = int(back[0]) + 1
        raise GreenlocError(
            f"{iv.origin.where(row)}: timestamps go backwards: interval start "
            f"{iv.start_s[row]} before the previous interval's start {iv.start_s[row - 1]}; "
            "intervals must be sorted")
    _no_overlap(iv, np.arange(len(iv)), "location labels (one person, one place)")
    return codes


# ----------------------------------------------------------------------------- windowing


class OutsideWarning(UserWarning):
    """Rows of a labels or oracles file that lie outside the recording's windows and
    are dropped (:func:`window_tables`)."""


def _check_overlap(iv: Intervals | None, win: Windows, rss: RssTable) -> None:
    """Refuse a labels or oracles table none of whose intervals overlaps the
    recording's windows (its times on another clock: shifted, or Unix time against
    times from 0); warn, per file with the share it drops, where only some rows lie
    outside."""
    if iv is None or len(iv) == 0:
        return
    outside = (iv.end_s < win.t0_s) | (iv.start_s >= win.end_s)
    span = (f"the recording's RSS [{win.t0_s:.10g}, {win.end_s:.10g}) s "
            f"({rss.origin.name})")
    if outside.all():
        raise GreenlocError(
            f"{', '.join(iv.origin.files)}: its times [{iv.start_s.min():.10g}, "
            f"{iv.end_s.max():.10g}] s do not overlap {span}; times are seconds on the clock "
            f"of {Path(rss.origin.name).name} (correct the times, or check that both files "
            "come from the same recording)")
    for k, name in enumerate(iv.origin.files):
        of_file = iv.origin.file_index == k
        n, total = int((outside & of_file).sum()), int(of_file.sum())
        if n:
            warnings.warn(f"{name}: {n} of {total} rows ({100 * n / total:.3g} %) lie outside "
                          f"{span} and are dropped", OutsideWarning, stacklevel=3)


def _check_window(window_s: float) -> float:
    if isinstance(window_s, bool) or not isinstance(window_s, int | float) \
            or not (math.isfinite(window_s) and window_s > 0):
        raise GreenlocError(f"window_s must be a positive number of seconds, got {window_s!r}")
    return float(window_s)


def recording_windows(tables: RecordingTables, window_s: float) -> Windows:
    """The windows of a recording (``docs/format.md``, "Windowing").

    The first window starts at ``start_s`` if given, else at the first packet's
    time floored to the window grid (a multiple of ``window_s``). With
    ``end_s`` the windows are those that start before it; without, they run up
    to the one holding the last packet.
    """
    t = tables.rss.t_s
    if tables.start_s is not None:
        t0 = float(tables.start_s)
    else:
        t0 = math.floor(t[0] / window_s) * window_s
        if t0 > t[0]:  # rounding of the division put t0 past the first packet
            t0 -= window_s
    end = float(tables.end_s) if tables.end_s is not None else float(t[-1]) + window_s
    _check_gaps(tables, t0, end)
    if (end - t0) / window_s > MAX_WINDOWS:
        origin = tables.rss.origin
        where = (f"{tables.span_origin}: " if tables.end_s is not None or
                 tables.start_s is not None else f"{origin.where(t.size - 1)}: ")
        raise GreenlocError(
            f"{where}recording {tables.name!r} spans {end - t0:.6g} s from {t0:.6g} s, more "
            f"than {MAX_WINDOWS} windows of {window_s:g} s; check its start and end times and "
            "the times of its packets (a time far off?)")
    if tables.end_s is not None:
        return Windows.until(t0, float(tables.end_s), window_s)
    return Windows.holding(t0, float(t[-1]), window_s)


def _check_gaps(tables: RecordingTables, t0: float, end: float) -> None:
    """Refuse a recording that is mostly one gap without packets (a stray timestamp):
    a gap longer than :data:`GAP_MIN_S` and than :data:`GAP_MAX_SHARE` of the span."""
    t = tables.rss.t_s
    span = end - t0
    limit = max(GAP_MIN_S, GAP_MAX_SHARE * span)
    origin = tables.rss.origin
    share = "that gap is {:.6g} % of the recording's span; a stray timestamp? Correct or " \
            "remove the row (or check the recording's start and end times), or split the " \
            "recording at the gap into two folders"
    if tables.start_s is not None and t[0] - t0 > limit:
        raise GreenlocError(
            f"{tables.span_origin}: start = {t0:g} s is {t[0] - t0:.6g} s before the first "
            f"packet ({origin.where(0)}, t = {t[0]:g} s): {share.format(100 * (t[0] - t0) / span)}")
    if tables.end_s is not None and end - t[-1] > limit:
        raise GreenlocError(
            f"{tables.span_origin}: end = {end:g} s is {end - t[-1]:.6g} s after the last packet "
            f"({origin.where(t.size - 1)}, t = {t[-1]:g} s): "
            f"{share.format(100 * (end - t[-1]) / span)}")
    if t.size < 2:
        return
    gaps = np.diff(t)
    k = int(np.argmax(gaps))
    if gaps[k] <= limit:
        return
    before, after = k + 1, t.size - k - 1
    if after <= before:  # the rows after the gap are the stray ones
        row, other, how = k + 1, k, "after the packet before it"
    else:
        row, other, how = k, k + 1, "before the packet after it"
    raise GreenlocError(
        f"{origin.where(row)}: t = {t[row]:g} s is {gaps[k]:.6g} s {how} "
        f"({origin.where(other)}, t = {t[other]:g} s): {share.format(100 * gaps[k] / span)}")


def window_tables(tables: RecordingTables, deployment: Deployment, *,
                  window_s: float | None = None, require_labels: bool = False) -> Recording:
    """Check a recording's tables against the deployment and cut them into windows.

    Parameters
    ----------
    tables : RecordingTables
        The packet-level tables.
    deployment : Deployment
        Names the locations, access points and oracles the tables may use.
    window_s : float, optional
        Window length in seconds (default: the deployment's ``window_seconds``).
    require_labels : bool, default False
        Refuse a recording without labels, or whose labels cover no window
        (training data).

    Returns
    -------
    Recording
        RSS = mean of the readings per AP per window (NaN if none); labels =
        location of the label interval holding the window's centre; corrections =
        location of the correction overlapping the window; hard oracle
        labels = the oracle's location in every window a detection overlaps,
        with the number of detections in ``oracle_frames``; weak labels
        likewise, with the seconds of activity in ``weak_active_s``.

    Raises
    ------
    GreenlocError
        For every rule of ``docs/format.md`` the tables break, naming the file
        and the line.
    """
    w = _check_window(deployment.timing.window_seconds if window_s is None else window_s)
    values = _rss_values(tables.rss, deployment)
    oracles = tables.oracles
    sensor, loc = _oracle_rows(oracles, deployment)
    label_loc = _label_rows(tables.labels, deployment) if tables.labels is not None else None
    fix_loc = (_correction_rows(tables.corrections, deployment)
               if tables.corrections is not None else None)
    if require_labels:
        if tables.labels is None:
            raise GreenlocError(f"recording {tables.name!r} has no labels ({LABELS_FILE}); "
                                "training data needs them")
        if len(tables.labels) == 0:
            raise GreenlocError(f"{tables.labels.origin.name}: no labelled interval (only a "
                                "header); training data needs labels")

    win = recording_windows(tables, w)
    rss_w = window_means(win, tables.rss.t_s, values)
    if np.isnan(rss_w).all():
        raise GreenlocError(
            f"{tables.rss.origin.name}: no RSS at all within the recording's time span "
            f"[{win.t0_s}, {win.end_s}] s")
    _check_overlap(tables.labels, win, tables.rss)
    _check_overlap(oracles, win, tables.rss)
    labels = np.full(win.n, NO_LABEL, dtype=np.int64)
    if tables.labels is not None and label_loc is not None:
        labels = centre_labels(win, tables.labels.start_s, tables.labels.end_s, label_loc)
        if require_labels and not (labels != NO_LABEL).any():
            raise GreenlocError(f"{tables.labels.origin.name}: no window's centre falls in a "
                                "labelled interval; training data needs labels")
    corrections = np.full(win.n, NO_LABEL, dtype=np.int64)
    if tables.corrections is not None and fix_loc is not None:
        corrections = correction_windows(win, tables.corrections, fix_loc)

    oracle_labels: dict[str, IntArray] = {}
    oracle_frames: dict[str, IntArray] = {}
    weak_labels: dict[str, IntArray] = {}
    weak_active_s: dict[str, FloatArray] = {}
    for k, o in enumerate(deployment.oracles):
        rows = np.flatnonzero(sensor == k)
        if o.is_hard:
            counts = interval_counts(win, oracles.start_s[rows], oracles.end_s[rows])
            room = deployment.locations.index(o.covers[0])
            oracle_labels[o.name] = np.where(counts > 0, room, NO_LABEL).astype(np.int64)
            oracle_frames[o.name] = counts
        else:
            weak_labels[o.name], weak_active_s[o.name] = weak_windows(
                win, oracles.start_s[rows], oracles.end_s[rows], loc[rows],
                [deployment.locations.index(c) for c in o.covers])
    return Recording(
        name=tables.name, ap_names=deployment.ap_names, window_s=w,
        window_start_s=win.starts, rss_dbm=rss_w, labels=labels,
        oracle_labels=oracle_labels, weak_labels=weak_labels, house=deployment.house,
        oracle_frames=oracle_frames, weak_active_s=weak_active_s, corrections=corrections)


def correction_windows(win: Windows, corrections: Intervals, locations: IntArray) -> IntArray:
    """(W,) the corrected location of each window, ``NO_LABEL`` where none: a
    correction labels every window its span overlaps (the rule of an oracle's
    detection: an instant labels the window holding it). A correction that overlaps
    no window is refused, naming its line (a time in another unit, another day?)."""
    out = np.full(win.n, NO_LABEL, dtype=np.int64)
    for row in range(len(corrections)):
        counts = interval_counts(win, corrections.start_s[row:row + 1],
                                 corrections.end_s[row:row + 1])
        if not counts.any():
            raise GreenlocError(
                f"{corrections.origin.where(row)}: the correction [{corrections.start_s[row]}, "
                f"{corrections.end_s[row]}] s lies outside the recording's windows "
                f"[{win.t0_s}, {win.end_s}) s; times are seconds on the clock of rss.csv")
        out[counts > 0] = locations[row]
    return out


# ----------------------------------------------------------------------------- files


def _strict_columns(table: Table, allowed: Sequence[str]) -> None:
    unknown = [c for c in table.columns if c not in allowed]
    if unknown:
        raise GreenlocError(f"{table.path}: line 1: unknown column(s) "
                            f"{', '.join(map(repr, unknown))}; the columns are "
                            f"{', '.join(allowed)}")


def _read_span(path: Path) -> tuple[float | None, float | None]:
    if not path.exists():
        return None, None
    if not path.is_file():
        raise GreenlocError(f"{path}: not a file (the recording's time span, a TOML file)")
    try:
        doc = tomllib.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise GreenlocError(f"{path}: not valid TOML ({exc})") from None
    unknown = [k for k in doc if k not in _SPAN_KEYS]
    if unknown:
        raise GreenlocError(f"{path}: unknown key(s) {', '.join(map(repr, unknown))}; valid "
                            f"keys: {', '.join(_SPAN_KEYS)}")
    values: list[float | None] = []
    for key in _SPAN_KEYS:
        value = doc.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                                  or not math.isfinite(value)
                                  or abs(value) > TIME_LIMIT_S):
            raise GreenlocError(f"{path}: {key} must be a finite number of seconds within "
                                f"+-{TIME_LIMIT_S:g}, got {value!r}")
        values.append(None if value is None else float(value))
    start, end = values
    if start is not None and end is not None and end <= start:
        raise GreenlocError(f"{path}: end ({end}) must be after start ({start})")
    return start, end


def read_tables(folder: str | os.PathLike[str]) -> RecordingTables:
    """Read a recording folder's files into :class:`RecordingTables` (unchecked
    against any deployment: :func:`window_tables` does that).

    Raises
    ------
    GreenlocError
        For a missing folder or file, a malformed CSV or TOML file, unknown
        columns and values that are not numbers, naming the file and line.
    """
    where = Path(folder)
    if not where.is_dir():
        raise GreenlocError(f"{where}: recording folder not found")
    rss_t = read_table(where / RSS_FILE, required=["t"], numeric=["t"], others="numeric",
                       what="the packets and their RSS per access point")
    t = rss_t.frame["t"].to_numpy(dtype=np.float64)
    aps = tuple(c for c in rss_t.columns if c != "t")
    rss = RssTable(t_s=t, rss_dbm=rss_t.frame[list(aps)].to_numpy(dtype=np.float64),
                   ap_names=aps, origin=Origin.of_table(rss_t))

    ora_t = read_table(where / ORACLES_FILE, required=_ORACLE_COLUMNS[:3],
                       numeric=["start", "end"], text=["sensor", "location"],
                       what="the oracle sensors' detection intervals")
    _strict_columns(ora_t, _ORACLE_COLUMNS)
    oracles = Intervals(start_s=ora_t.frame["start"].to_numpy(dtype=np.float64),
                        end_s=ora_t.frame["end"].to_numpy(dtype=np.float64),
                        location=text_column(ora_t, "location"),
                        sensor=text_column(ora_t, "sensor"), origin=Origin.of_table(ora_t))

    labels = _read_located(where / LABELS_FILE, "the location labels")
    start, end = _read_span(where / SPAN_FILE)
    return RecordingTables(name=where.name, rss=rss, oracles=oracles, labels=labels,
                           start_s=start, end_s=end, span_origin=str(where / SPAN_FILE),
                           corrections=_read_located(where / CORRECTIONS_FILE,
                                                     "the user's corrections"))


def _read_located(path: Path, what: str) -> Intervals | None:
    """An optional ``start,end,location`` file (labels, corrections), None if absent."""
    if path.exists() and not path.is_file():
        raise GreenlocError(f"{path}: not a file ({what})")
    if not path.is_file():
        return None
    table = read_table(path, required=_LABEL_COLUMNS, numeric=["start", "end"],
                       text=["location"], what=what)
    _strict_columns(table, _LABEL_COLUMNS)
    return Intervals(start_s=table.frame["start"].to_numpy(dtype=np.float64),
                     end_s=table.frame["end"].to_numpy(dtype=np.float64),
                     location=text_column(table, "location"), origin=Origin.of_table(table))


def read_recording(folder: str | os.PathLike[str], deployment: Deployment, *,
                   window_s: float | None = None, require_labels: bool = False) -> Recording:
    """Read a recording folder and cut it into windows (:func:`window_tables`).

    Parameters
    ----------
    folder : path
        The recording folder (``rss.csv``, ``oracles.csv``, optional
        ``labels.csv``, ``corrections.csv`` and ``recording.toml``).
    deployment : Deployment
        The deployment the recording belongs to.
    window_s : float, optional
        Window length in seconds (default: the deployment's ``window_seconds``).
    require_labels : bool, default False
        Training data: refuse a recording without ``labels.csv`` or whose labels
        cover no window.

    Raises
    ------
    GreenlocError
        For bad input, naming the file and the line.
    """
    where = Path(folder)
    if require_labels and where.is_dir() and not (where / LABELS_FILE).is_file():
        raise GreenlocError(f"{where / LABELS_FILE}: file not found (the location labels; "
                            "training data needs them)")
    return window_tables(read_tables(where), deployment, window_s=window_s,
                         require_labels=require_labels)


def list_recordings(root: str | os.PathLike[str]) -> list[Path]:
    """Recording folders (folders holding ``rss.csv``) directly under ``root``, or
    ``root`` itself if it is one; sorted by name."""
    base = Path(root)
    if not base.is_dir():
        raise GreenlocError(f"{base}: folder not found")
    if (base / RSS_FILE).is_file():
        return [base]
    found = sorted(p.parent for p in base.glob(f"*/{RSS_FILE}"))
    if not found:
        raise GreenlocError(f"{base}: no recording folder (no <name>/{RSS_FILE}) below it")
    return found


def _number_text(x: float) -> str:
    """Shortest text that reads back as exactly ``x``; empty for NaN."""
    if x != x:
        return ""
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _csv_text(header: Sequence[str], columns: Sequence[Sequence[str]]) -> str:
    rows = [",".join(r) for r in zip(*columns, strict=True)]
    return "\n".join([",".join(header), *rows]) + "\n"


def _numbers(v: FloatArray) -> list[str]:
    return [_number_text(x) for x in np.asarray(v, dtype=np.float64).tolist()]


def _check_writable(values: StrArray, what: str) -> None:
    bad = [v for v in np.unique(values).tolist() if any(c in v for c in ',"\r\n')]
    if bad:
        raise GreenlocError(f"cannot write {what} {bad[0]!r}: names must not hold a comma, "
                            "a double quote or a line break")


def write_recording(tables: RecordingTables, folder: str | os.PathLike[str]) -> Path:
    """Write a recording's tables as a recording folder, each file atomically.

    Writes ``rss.csv`` and ``oracles.csv``, ``labels.csv`` and ``corrections.csv``
    when the tables have labels and corrections, and ``recording.toml`` when they
    have a time span; such a file left from an earlier write is removed when the
    tables have none. Numbers are written as the shortest text that
    reads back exactly. Returns the folder.
    """
    where = Path(folder)
    rss = tables.rss
    _check_writable(np.asarray(rss.ap_names, dtype=str), "the access point")
    write_text(where / RSS_FILE, _csv_text(
        ["t", *rss.ap_names], [_numbers(rss.t_s), *(_numbers(c) for c in rss.rss_dbm.T)]))
    ora = tables.oracles
    assert ora.sensor is not None
    _check_writable(ora.sensor, "the sensor")
    _check_writable(ora.location, "the location")
    write_text(where / ORACLES_FILE, _csv_text(
        _ORACLE_COLUMNS, [ora.sensor.tolist(), _numbers(ora.start_s), _numbers(ora.end_s),
                          ora.location.tolist()]))
    for name, located in ((LABELS_FILE, tables.labels), (CORRECTIONS_FILE, tables.corrections)):
        if located is not None:
            _check_writable(located.location, "the location")
            write_text(where / name, _csv_text(
                _LABEL_COLUMNS, [_numbers(located.start_s), _numbers(located.end_s),
                                 located.location.tolist()]))
        else:
            (where / name).unlink(missing_ok=True)
    span = [f"{k} = {float(v)!r}" for k, v in (("start", tables.start_s), ("end", tables.end_s))
            if v is not None]
    if span:
        write_text(where / SPAN_FILE, "# the recording's time span in seconds\n"
                   + "\n".join(span) + "\n")
    else:
        (where / SPAN_FILE).unlink(missing_ok=True)
    return where


def fresh_folder(dst: str | os.PathLike[str], hint: str) -> Path:
    """The folder a command writes whole (``example``, ``convert-sphere``): ``dst``
    when it is missing or an empty folder; the folder it leads to when it is a symbolic
    link to an empty folder (the link stays, and leads to what was written).

    Anything else is refused naming ``dst``: a file or a folder that is not empty
    (``hint`` says what to do), a broken link, a path under a file."""
    given = Path(dst)
    if given.is_symlink() and not given.exists():
        raise GreenlocError(f"{given}: a broken symbolic link (to {os.readlink(given)}); "
                            "remove it, or choose another folder")
    if given.exists() and (not given.is_dir() or any(given.iterdir())):
        raise GreenlocError(f"{given}: exists and is not an empty folder; {hint}")
    above = next((p for p in given.parents if p.exists() or p.is_symlink()), None)
    if above is not None and not above.is_dir():
        raise GreenlocError(f"{given}: {above} is not a folder")
    return given.resolve() if given.is_symlink() else given
