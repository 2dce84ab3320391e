"""Dataset-neutral recorded data: a house (locations and their centroids) and a
recording (windowed RSS, ground truth, oracle and weak-sensor labels).

Nothing here knows SPHERE's file layout (:mod:`greenloc.datasets.sphere` converts it
into the home's folder format) or any controller: a :class:`Recording` is plain
arrays.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.errors import GreenlocError
from greenloc.geometry import NO_LABEL, distance_matrix_m
from greenloc.home.audit_result import CameraAudit
from greenloc.observations import with_corrections

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class House:
    """The locations of a deployment and where they are.

    Attributes
    ----------
    name : str
        Name of the house (``"sphere"``).
    locations : tuple of str
        Location names in state order: state ``i`` of every model and label array
        is ``locations[i]``.
    centroids_m : ndarray (N, 3)
        Centroid (x, y, z) of each location in metres, one frame for all floors.
    oracle_locations : dict of str to str
        Hard oracle sensor name (``"camera:hallway"``) -> the location it covers
        (``"hall"``).
    ap_names : tuple of str
        Names of the access points of the deployment (may be empty).
    floors : tuple of str
        Floor of each location (``"ground"``, ``"first"``, ``"both"``), or empty.
    """

    name: str
    locations: tuple[str, ...]
    centroids_m: FloatArray
    oracle_locations: dict[str, str] = field(default_factory=dict)
    ap_names: tuple[str, ...] = ()
    floors: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.locations)
        if n == 0:
            raise GreenlocError(f"house {self.name!r} has no locations")
        if len(set(self.locations)) != n:
            raise GreenlocError(f"house {self.name!r} lists a location twice: {self.locations}")
        c = np.asarray(self.centroids_m, dtype=np.float64)
        if c.shape != (n, 3) or not np.isfinite(c).all():
            raise GreenlocError(
                f"house {self.name!r}: centroids_m must be finite with shape ({n}, 3), "
                f"got {c.shape}")
        object.__setattr__(self, "centroids_m", c)
        for sensor, loc in self.oracle_locations.items():
            if loc not in self.locations:
                raise GreenlocError(
                    f"house {self.name!r}: oracle {sensor!r} covers unknown location {loc!r}; "
                    f"valid locations: {', '.join(self.locations)}")
        if self.floors and len(self.floors) != n:
            raise GreenlocError(f"house {self.name!r}: floors must list one floor per location")

    @property
    def n_locations(self) -> int:
        """Number of locations N."""
        return len(self.locations)

    def index(self, name: str) -> int:
        """State index of location ``name``.

        Raises
        ------
        GreenlocError
            For a name the house does not know (the message lists the valid ones).
        """
        try:
            return self.locations.index(name)
        except ValueError:
            raise GreenlocError(
                f"unknown location {name!r} in house {self.name!r}; "
                f"valid locations: {', '.join(self.locations)}") from None

    def oracle_index(self, sensor: str) -> int:
        """State index of the location the oracle ``sensor`` covers."""
        try:
            return self.index(self.oracle_locations[sensor])
        except KeyError:
            raise GreenlocError(
                f"unknown oracle sensor {sensor!r} in house {self.name!r}; "
                f"valid sensors: {', '.join(self.oracle_locations) or '(none)'}") from None

    @property
    def distance_matrix_m(self) -> FloatArray:
        """(N, N) Euclidean distances between the location centroids in metres."""
        return distance_matrix_m(self.centroids_m)


def _as_int_labels(a: ArrayLike, n_windows: int, what: str, n_states: int) -> IntArray:
    arr = np.asarray(a)
    if arr.shape != (n_windows,):
        raise GreenlocError(f"Recording.{what} must have shape ({n_windows},), got {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise GreenlocError(f"Recording.{what} must hold integer location indices")
    arr = arr.astype(np.int64, copy=False)
    bad = (arr != NO_LABEL) & ((arr < 0) | (arr >= n_states))
    if bad.any():
        raise GreenlocError(f"Recording.{what} holds {int(arr[bad][0])}, not a location index")
    return arr


def combine_sensors(labels: Mapping[str, IntArray], scores: Mapping[str, NDArray[Any]],
                    n_windows: int) -> IntArray:
    """Per window, the label of the sensor with the highest score (``NO_LABEL`` on a tie
    between sensors reporting different locations, or when none reported).

    The one rule for combining oracles of a kind, in a recording and live: hard
    oracles scored by their detections (frames) in the window, weak ones by their
    active seconds. A sensor without scores scores 1 wherever it reports.
    """
    if not labels:
        return np.full(n_windows, NO_LABEL, dtype=np.int64)
    keys = sorted(labels)
    lab = np.stack([labels[k] for k in keys])
    sc = np.stack([np.asarray(scores[k], dtype=np.float64) if k in scores
                   else np.ones(n_windows) for k in keys])
    sc = np.where(lab == NO_LABEL, -np.inf, np.maximum(sc, 1e-12))
    best = np.argmax(sc, axis=0)
    top = sc[best, np.arange(n_windows)]
    best_lab = lab[best, np.arange(n_windows)]
    rival = ((sc == top[None, :]) & (lab != best_lab[None, :])).any(axis=0)
    return np.where(np.isfinite(top) & ~rival, best_lab, NO_LABEL).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Recording:
    """One recorded sequence cut into fixed windows.

    Attributes
    ----------
    name : str
        Name of the sequence (``"00001"``).
    ap_names : tuple of str
        Access points, in column order of ``rss_dbm``; the dataset's full list, so
        that recordings of one dataset can be pooled.
    window_s : float
        Window length in seconds.
    window_start_s : ndarray (W,)
        Start time of each window in seconds.
    rss_dbm : ndarray (W, M)
        Mean RSS in dBm of the packets each AP heard in each window; NaN if the AP
        heard none (an AP absent from the whole sequence is an all-NaN column).
    labels : ndarray (W,) of int
        Ground-truth location index per window, ``-1`` where not labelled.
    oracle_labels : dict of str to ndarray (W,) of int
        Per hard oracle sensor (``"camera:kitchen"``): the location index that
        sensor reports in each window, ``-1`` when it saw nobody.
    weak_labels : dict of str to ndarray (W,) of int
        Per weak oracle (``"pir:kitchen"``, ``"door:front"``): location index in
        each window it was active in, ``-1`` when silent.
    house : House
        The house the location indices refer to.
    camera_remap : dict of str to str
        Oracle sensor -> location it was found to actually cover, as applied by the
        camera audit (empty if none was applied).
    oracle_frames : dict of str to ndarray (W,) of int
        Per hard oracle: number of detections (camera frames) in each window;
        missing keys count one detection per labelled window.
    weak_active_s : dict of str to ndarray (W,) of float
        Per weak sensor: seconds of activity in each window (summed over its
        intervals); missing keys count as equal.
    camera_audit : CameraAudit or None
        The camera audit the loader ran on this recording (its result, whether
        or not it led to a remap); None if none was run.
    corrections : ndarray (W,) of int
        The location a user's correction gives each window, ``-1`` where none
        (``corrections.csv``): a hard label for learning, as a camera's, in S1 and
        S2 plays alike. Default: none.
    """

    name: str
    ap_names: tuple[str, ...]
    window_s: float
    window_start_s: FloatArray
    rss_dbm: FloatArray
    labels: IntArray
    oracle_labels: dict[str, IntArray]
    weak_labels: dict[str, IntArray]
    house: House
    camera_remap: dict[str, str] = field(default_factory=dict)
    oracle_frames: dict[str, IntArray] = field(default_factory=dict)
    weak_active_s: dict[str, FloatArray] = field(default_factory=dict)
    camera_audit: CameraAudit | None = None
    corrections: IntArray = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        rss = np.asarray(self.rss_dbm, dtype=np.float64)
        if rss.ndim != 2:
            raise GreenlocError(f"Recording.rss_dbm must be (W, M), got shape {rss.shape}")
        w, m = rss.shape
        if m != len(self.ap_names):
            raise GreenlocError(
                f"Recording.rss_dbm has {m} columns but {len(self.ap_names)} AP names")
        if not (np.isfinite(self.window_s) and self.window_s > 0):
            raise GreenlocError(f"Recording.window_s must be > 0, got {self.window_s}")
        starts = np.asarray(self.window_start_s, dtype=np.float64)
        if starts.shape != (w,):
            raise GreenlocError(f"Recording.window_start_s must have shape ({w},)")
        n = self.house.n_locations
        set_ = object.__setattr__
        set_(self, "rss_dbm", rss)
        set_(self, "window_start_s", starts)
        set_(self, "labels", _as_int_labels(self.labels, w, "labels", n))
        set_(self, "corrections", _as_int_labels(
            np.full(w, NO_LABEL, dtype=np.int64) if self.corrections is None
            else self.corrections, w, "corrections", n))
        set_(self, "oracle_labels", {k: _as_int_labels(v, w, f"oracle_labels[{k!r}]", n)
                                     for k, v in self.oracle_labels.items()})
        set_(self, "weak_labels", {k: _as_int_labels(v, w, f"weak_labels[{k!r}]", n)
                                   for k, v in self.weak_labels.items()})
        for what, d in (("oracle_frames", self.oracle_frames),
                        ("weak_active_s", self.weak_active_s)):
            for k, v in d.items():
                if np.shape(v) != (w,):
                    raise GreenlocError(f"Recording.{what}[{k!r}] must have shape ({w},)")
        set_(self, "oracle_frames", {k: np.asarray(v, dtype=np.int64)
                                     for k, v in self.oracle_frames.items()})
        set_(self, "weak_active_s", {k: np.asarray(v, dtype=np.float64)
                                     for k, v in self.weak_active_s.items()})

    @property
    def n_windows(self) -> int:
        """Number of windows W."""
        return int(self.rss_dbm.shape[0])

    @property
    def is_labelled(self) -> bool:
        """Whether any window carries a ground-truth label."""
        return bool((self.labels != NO_LABEL).any())

    def __len__(self) -> int:
        return self.n_windows

    def oracle_states(self) -> IntArray:
        """(W,) location per window from the hard oracles (cameras) combined.

        A window gets the location of the camera that saw the person; if cameras
        reporting different locations saw the person in the same window, the one
        with more frames in the window wins, and an exact tie gives ``-1``.
        """
        return combine_sensors(self.oracle_labels, self.oracle_frames, self.n_windows)

    def hard_states(self) -> IntArray:
        """(W,) location per window from the hard evidence: a user's correction where
        there is one (it wins over a camera), else the cameras combined
        (:meth:`oracle_states`).

        The hard labels of ``greenloc fit`` and of the bootstrap. A stream's plays
        carry the corrections apart from the cameras' labels
        (:class:`~greenloc.home.stream.StreamSequence`), so that the one step
        learns them in S2 plays too."""
        return with_corrections(self.oracle_states(), self.corrections)

    def weak_states(self) -> IntArray:
        """(W,) location per window from the weak oracles combined.

        A window gets the location of the weak oracle that was active longest in
        it; an exact tie between weak oracles of different locations gives ``-1``.
        """
        return combine_sensors(self.weak_labels, self.weak_active_s, self.n_windows)
