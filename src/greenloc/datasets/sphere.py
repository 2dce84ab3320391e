"""Loader for the SPHERE Challenge recordings (Twomey et al., 2016).

Layout read (one folder per sequence, plus a shared ``metadata`` folder that sits
beside the sequence folders or one level up, as in ``root/train/<seq>`` +
``root/metadata``)::

    <seq>/acceleration.csv      t,x,y,z,<AP columns>     one row per packet
    <seq>/location_<k>.csv      start,end,name[,index]   annotator k's room intervals
    <seq>/video_<camera>.csv    t,...                    one row per camera detection
    <seq>/pir.csv               start,end,name[,index]   PIR activation intervals
    <seq>/meta.json             {"start": .., "end": .., "annotators": [..]}
    metadata/rooms.json, access_point_names.json, video_locations.json[, pir_locations.json]

The loader reads a sequence into the packet-level tables of the recording-folder
format (:mod:`greenloc.home.folder`) and windows them with the same code as
any recording folder; :func:`convert_sphere` writes those tables as recording
folders. Windows are fixed, ``window_s`` long, from ``meta.json`` ``start`` (0 if
absent) until they cover ``end``. See ``docs/sphere.md`` for the SPHERE rules and
``docs/format.md`` for the format.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.atomic import write_text
from greenloc.datasets import audit as _audit
from greenloc.datasets.house import load_house
from greenloc.errors import GreenlocError
from greenloc.home.csvfile import (
    Table,
    check_non_decreasing,
    finite_column,
    read_table,
    text_column,
)
from greenloc.home.deployment import (
    DEPLOYMENT_FILE,
    Deployment,
    Oracle,
    write_deployment,
)
from greenloc.home.folder import (
    Intervals,
    Origin,
    RecordingTables,
    RssTable,
    fresh_folder,
    window_tables,
    write_recording,
)
from greenloc.home.recording import House, Recording

FloatArray = NDArray[np.float64]

ENV_VAR = "GREENLOC_SPHERE"
"""Environment variable naming the SPHERE data folder."""

CAMERA_PREFIX = "camera:"
PIR_PREFIX = "pir:"
SPHERE_N_APS = 4
"""Access points installed in the SPHERE house (Kitchen, Lounge, Upstairs, Study)."""


# ----------------------------------------------------------------------------- paths


def sphere_root(path: str | os.PathLike[str] | None = None) -> Path:
    """The SPHERE data folder: ``path`` if given, else ``$GREENLOC_SPHERE``.

    Raises
    ------
    GreenlocError
        If neither is given, or the folder does not exist.
    """
    if path is not None and str(path) != "":
        where = Path(path).expanduser()
        if not where.is_dir():
            raise GreenlocError(f"{where}: SPHERE data folder not found")
        return where
    env = os.environ.get(ENV_VAR, "")
    if env:
        where = Path(env).expanduser()
        if not where.is_dir():
            raise GreenlocError(f"{where} (from ${ENV_VAR}): SPHERE data folder not found")
        return where
    raise GreenlocError(
        f"no SPHERE data folder given: pass --sphere PATH or set {ENV_VAR}=PATH "
        "(the folder holding train/<sequence>/ and metadata/)")


def list_sequences(root: str | os.PathLike[str]) -> list[Path]:
    """Sequence folders (folders holding ``acceleration.csv``) under ``root``.

    ``root`` may be a sequence folder itself, a folder of sequence folders, or a
    folder of such folders (``root/train/<seq>``). Sorted by path.
    """
    base = Path(root)
    if not base.is_dir():
        raise GreenlocError(f"{base}: folder not found")
    if (base / "acceleration.csv").is_file():
        return [base]
    found = sorted({p.parent for pattern in ("*/acceleration.csv", "*/*/acceleration.csv")
                    for p in base.glob(pattern)})
    if not found:
        raise GreenlocError(
            f"{base}: no SPHERE sequence found (no <seq>/acceleration.csv or "
            "<split>/<seq>/acceleration.csv below it)")
    return found


def find_metadata_dir(sequence: Path) -> Path:
    """The ``metadata`` folder of a sequence: beside it, or one level up."""
    candidates = [sequence / "metadata", sequence.parent / "metadata",
                  sequence.parent.parent / "metadata"]
    for c in candidates:
        if (c / "rooms.json").is_file():
            return c
    raise GreenlocError(
        f"{sequence}: metadata folder not found (looked for rooms.json in "
        f"{', '.join(str(c) for c in candidates)}); pass metadata_dir=")


# ----------------------------------------------------------------------------- metadata


@dataclass(frozen=True)
class SphereMetadata:
    """The dataset-wide metadata files."""

    path: Path
    rooms: tuple[str, ...]
    ap_names: tuple[str, ...]
    cameras: tuple[str, ...]
    pir_locations: tuple[str, ...]


def _read_json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise GreenlocError(f"{path}: file not found ({what})")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise GreenlocError(
            f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GreenlocError(f"{path}: cannot read ({exc})") from None


def _str_list(path: Path, what: str, *, required: bool = True) -> tuple[str, ...] | None:
    if not required and not path.is_file():
        return None
    doc = _read_json(path, what)
    if not isinstance(doc, list) or not doc or not all(isinstance(x, str) and x for x in doc):
        raise GreenlocError(f"{path}: expected a non-empty JSON list of names ({what})")
    if len(set(doc)) != len(doc):
        raise GreenlocError(f"{path}: a name is listed twice ({what})")
    return tuple(doc)


def read_metadata(metadata_dir: str | os.PathLike[str], house: House) -> SphereMetadata:
    """Read and check ``metadata/`` against the house geometry."""
    d = Path(metadata_dir)
    if not d.is_dir():
        raise GreenlocError(f"{d}: metadata folder not found")
    rooms = _str_list(d / "rooms.json", "the room names")
    aps = _str_list(d / "access_point_names.json", "the access point names")
    cams = _str_list(d / "video_locations.json", "the camera names")
    pirs = _str_list(d / "pir_locations.json", "the PIR rooms", required=False)
    assert rooms is not None and aps is not None and cams is not None
    unknown = [r for r in rooms if r not in house.locations]
    if unknown:
        raise GreenlocError(
            f"{d / 'rooms.json'}: unknown room(s) {', '.join(map(repr, unknown))} for house "
            f"{house.name!r}; valid rooms: {', '.join(house.locations)}")
    for cam in cams:
        if CAMERA_PREFIX + cam not in house.oracle_locations:
            known = ", ".join(k[len(CAMERA_PREFIX):] for k in house.oracle_locations)
            raise GreenlocError(
                f"{d / 'video_locations.json'}: camera {cam!r} has no room in house "
                f"{house.name!r}; known cameras: {known or '(none)'}")
    if pirs is None:
        pirs = rooms
    bad = [r for r in pirs if r not in house.locations]
    if bad:
        raise GreenlocError(
            f"{d / 'pir_locations.json'}: unknown room(s) {', '.join(map(repr, bad))}; "
            f"valid rooms: {', '.join(house.locations)}")
    return SphereMetadata(path=d, rooms=rooms, ap_names=aps, cameras=cams, pir_locations=pirs)


# ----------------------------------------------------------------------------- deployment


def _names(argument: str, names: Sequence[str] | None, valid: Sequence[str],
           what: str) -> tuple[str, ...]:
    if names is None:
        return tuple(valid)
    if isinstance(names, str):
        raise GreenlocError(f"{argument} must be a sequence of {what}, got the string "
                            f"{names!r}; write ({names!r},)")
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise GreenlocError(f"{argument}: {unknown} are not SPHERE {what}; "
                            f"choose from {list(valid)}")
    return tuple(names)


SPHERE_ACTUATOR = "tasmota"
"""How the SPHERE oracles are switched: each sensor node behind a plug (a Tasmota
switch, ``cmnd/sphere_<sensor>/POWER``, the live service's convention
``greenloc.live.switches.SWITCH_PRESETS``), so that off cuts the whole node, as the
paper books it; the plugs' names serve replays of converted SPHERE into
``greenloc serve``."""


def sphere_switch(sensor: str) -> dict[str, str]:
    """The plug of SPHERE sensor node ``sensor`` as ``deployment.toml`` describes it
    (:data:`SPHERE_ACTUATOR` and the device's name)."""
    device = "sphere_" + "".join(c if c.isalnum() else "_" for c in sensor)
    return {"type": SPHERE_ACTUATOR, "device": device}


def sphere_oracles(house: House | None = None, cameras: Sequence[str] | None = None,
                   pir_rooms: Sequence[str] | None = None) -> tuple[Oracle, ...]:
    """The oracle sensors of the SPHERE house, each with its physical type.

    One hard oracle per camera, ``camera:<camera>`` (sensor ``"camera"``),
    covering the room the house geometry gives it; one weak oracle per PIR room,
    ``pir:<room>`` (sensor ``"pir"``). Each is switched whole, its node powered
    down (:data:`SPHERE_ACTUATOR`: the paper's premise of oracles switched off, and of
    the SPHERE house, whose sensors are its own nodes, not Frigate's detectors). These
    are the oracles of
    :func:`sphere_deployment`, and what the SPHERE power model is built from
    (``greenloc.energy.deployment_energy_model(sphere_oracles(), SPHERE_N_APS)``).

    Parameters
    ----------
    house : House, optional
        The geometry (default: ``load_house("sphere")``).
    cameras : sequence of str, optional
        Camera names (``"hallway"``, ``"kitchen"``, ``"living_room"``, as in
        ``metadata/video_locations.json``); default: every camera of the house.
    pir_rooms : sequence of str, optional
        Rooms with a PIR; default: every room of the house (the release's
        ``pir_locations``).

    Raises
    ------
    GreenlocError
        For a camera or room the house does not know.
    """
    house = house if house is not None else load_house("sphere")
    known = [k[len(CAMERA_PREFIX):] for k in house.oracle_locations
             if k.startswith(CAMERA_PREFIX)]
    oracles = [Oracle(name=CAMERA_PREFIX + cam, kind="hard", sensor="camera",
                      covers=(house.oracle_locations[CAMERA_PREFIX + cam],),
                      actuator="switch", switch=sphere_switch(f"camera_{cam}"))
               for cam in _names("cameras", cameras, known, "cameras")]
    oracles += [Oracle(name=PIR_PREFIX + room, kind="weak", sensor="pir", covers=(room,),
                       actuator="switch", switch=sphere_switch(f"pir_{room}"))
                for room in _names("pir_rooms", pir_rooms, house.locations, "rooms")]
    return tuple(oracles)


def sphere_deployment(meta: SphereMetadata, house: House) -> Deployment:
    """The SPHERE house as a :class:`Deployment`: the house's locations and
    centroids, the access points of ``metadata/``, and :func:`sphere_oracles` for
    the cameras and PIR rooms of ``metadata/``. The release gives no AP positions
    and no power figures."""
    return Deployment(name=house.name, locations=house.locations, coords_m=house.centroids_m,
                      floors=house.floors, ap_names=meta.ap_names,
                      oracles=sphere_oracles(house, meta.cameras, meta.pir_locations))


# ----------------------------------------------------------------------------- tables


def _room_names(table: Table, valid: Sequence[str], what: str) -> NDArray[np.str_]:
    names = table.frame["name"]
    empty = names.isna().to_numpy()
    if empty.any():
        raise GreenlocError(f"{table.where(int(np.flatnonzero(empty)[0]))}: empty room name")
    stripped = text_column(table, "name")
    unknown = np.flatnonzero(~np.isin(stripped, list(valid)))
    if unknown.size:
        row = int(unknown[0])
        raise GreenlocError(
            f"{table.where(row)}: unknown {what} {str(stripped[row])!r}; valid: {', '.join(valid)}")
    return stripped


def _sequence_span(seq: Path, t_packets: FloatArray) -> tuple[float, float]:
    path = seq / "meta.json"
    meta = _read_json(path, "the sequence's start and end")
    if not isinstance(meta, dict):
        raise GreenlocError(f"{path}: expected a JSON object with start and end")
    values: dict[str, float] = {}
    for key, default in (("start", 0.0), ("end", None)):
        raw = meta.get(key, default)
        if raw is None:  # no end: up to the last packet
            raw = float(t_packets.max()) if t_packets.size else 0.0
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not np.isfinite(raw):
            raise GreenlocError(f"{path}: {key} must be a finite number of seconds, got {raw!r}")
        values[key] = float(raw)
    if values["end"] <= values["start"]:
        raise GreenlocError(
            f"{path}: end ({values['end']}) must be after start ({values['start']})")
    return values["start"], values["end"]


def _rss_table(seq: Path, meta: SphereMetadata) -> RssTable:
    aps = list(meta.ap_names)
    table = read_table(seq / "acceleration.csv", required=["t", *aps], numeric=["t", *aps],
                       what="the wearable's packets and their RSS")
    t = finite_column(table, "t")
    return RssTable(t_s=t, rss_dbm=table.frame[aps].to_numpy(dtype=np.float64),
                    ap_names=meta.ap_names, origin=Origin.of_table(table))


def _camera_intervals(seq: Path, meta: SphereMetadata) -> list[Intervals]:
    """One zero-length detection per camera frame (``start = end = t``)."""
    parts = []
    for cam in meta.cameras:
        table = read_table(seq / f"video_{cam}.csv", required=["t"], numeric=["t"],
                           what=f"the {cam} camera's detections")
        t = finite_column(table, "t")
        check_non_decreasing(table, t, "t")
        parts.append(Intervals(start_s=t, end_s=t.copy(), location=np.full(t.size, ""),
                               sensor=np.full(t.size, CAMERA_PREFIX + cam),
                               origin=Origin.of_table(table)))
    return parts


def _pir_intervals(seq: Path, meta: SphereMetadata) -> Intervals:
    table = read_table(seq / "pir.csv", required=["start", "end", "name"],
                       numeric=["start", "end"], text=["name"],
                       what="the PIR activation intervals")
    rooms = _room_names(table, meta.pir_locations, "PIR room")
    return Intervals(start_s=table.frame["start"].to_numpy(dtype=np.float64),
                     end_s=table.frame["end"].to_numpy(dtype=np.float64),
                     location=np.full(rooms.size, ""),
                     sensor=np.char.add(PIR_PREFIX, rooms) if rooms.size
                     else np.zeros(0, dtype=str),
                     origin=Origin.of_table(table))


def _label_intervals(path: Path, meta: SphereMetadata) -> Intervals:
    table = read_table(path, required=["start", "end", "name"], numeric=["start", "end"],
                       text=["name"], what="the ground-truth room intervals")
    return Intervals(start_s=table.frame["start"].to_numpy(dtype=np.float64),
                     end_s=table.frame["end"].to_numpy(dtype=np.float64),
                     location=_room_names(table, meta.rooms, "room"),
                     origin=Origin.of_table(table))


def sphere_tables(path: str | os.PathLike[str], meta: SphereMetadata, *, annotator: int = 0,
                  require_labels: bool = False) -> RecordingTables:
    """A SPHERE sequence folder as packet-level tables (the recording-folder format).

    Every packet of ``acceleration.csv`` is a row of RSS; every camera frame of
    ``video_<camera>.csv`` a zero-length detection of ``camera:<camera>`` at
    its time; every ``pir.csv`` interval a detection of ``pir:<room>``;
    ``location_<annotator>.csv`` the labels (None if absent); ``meta.json``
    the time span. Rows keep the file and line they come from, so that the
    checks of :func:`~greenloc.home.folder.window_tables` name the SPHERE
    file.
    """
    seq = Path(path)
    if not seq.is_dir():
        raise GreenlocError(f"{seq}: sequence folder not found")
    if isinstance(annotator, bool) or not isinstance(annotator, int) or annotator < 0:
        raise GreenlocError(f"annotator must be an integer >= 0, got {annotator!r}")
    rss = _rss_table(seq, meta)
    start, end = _sequence_span(seq, rss.t_s)
    loc_path = seq / f"location_{annotator}.csv"
    if loc_path.is_file():
        labels: Intervals | None = _label_intervals(loc_path, meta)
    elif require_labels:
        raise GreenlocError(f"{loc_path}: file not found (the ground-truth room intervals)")
    else:
        labels = None
    oracles = Intervals.concat([*_camera_intervals(seq, meta), _pir_intervals(seq, meta)])
    return RecordingTables(name=seq.name, rss=rss, oracles=oracles, labels=labels,
                           start_s=start, end_s=end, span_origin=str(seq / "meta.json"))


def _sphere_inputs(seq: Path, metadata_dir: str | os.PathLike[str] | None,
                   house: House | None) -> tuple[SphereMetadata, Deployment]:
    house = house if house is not None else load_house("sphere")
    meta = read_metadata(metadata_dir if metadata_dir is not None
                         else find_metadata_dir(seq), house)
    return meta, sphere_deployment(meta, house)


# ----------------------------------------------------------------------------- loader


def load_sphere_sequence(
    path: str | os.PathLike[str],
    *,
    metadata_dir: str | os.PathLike[str] | None = None,
    window_s: float = 1.0,
    annotator: int = 0,
    audit_cameras: bool = True,
    require_labels: bool = False,
    camera_remap: Mapping[str, str] | None = None,
    min_audit_windows: int = _audit.DEFAULT_MIN_WINDOWS,
    min_audit_share: float = _audit.DEFAULT_MIN_SHARE,
    house: House | None = None,
) -> Recording:
    """Load one SPHERE sequence folder as a :class:`Recording` of fixed windows.

    The folder is read into the packet-level tables of the recording-folder
    format (:func:`sphere_tables`) and windowed by the same code as any
    recording folder (:func:`~greenloc.home.folder.window_tables`).

    Parameters
    ----------
    path : path
        The sequence folder (``.../train/00001``).
    metadata_dir : path, optional
        The ``metadata`` folder; by default found beside the sequence or one up.
    window_s : float, default 1.0
        Window length in seconds.
    annotator : int, default 0
        Which ground truth to read (``location_<annotator>.csv``). A missing file
        means an unlabelled sequence (all labels -1) unless ``require_labels``.
    audit_cameras : bool, default True
        Audit the cameras against the labels (:func:`greenloc.datasets.audit_cameras`),
        keep the result in ``Recording.camera_audit`` and apply the remap it
        finds (``Recording.camera_remap``). An unlabelled sequence cannot be
        audited: its audit has status ``"unlabelled"`` and its camera files are
        used as they are.
    require_labels : bool, default False
        Raise if the sequence has no labels (``location_<annotator>.csv``
        missing, empty, or covering no window).
    camera_remap : mapping, optional
        An explicit remap (``{"camera:kitchen": "living", ...}``) to apply instead
        of the audit's (for unlabelled sequences of an affected deployment); no
        audit is run (``camera_audit`` is None).
    min_audit_windows, min_audit_share :
        Evidence the audit needs before it remaps a camera (see
        :func:`greenloc.datasets.audit_cameras`).
    house : House, optional
        The geometry the location indices refer to (default: ``load_house()``).

    Raises
    ------
    GreenlocError
        For bad input, naming the file (and line) and what is wrong.
    """
    seq = Path(path)
    if not seq.is_dir():
        raise GreenlocError(f"{seq}: sequence folder not found")
    if not (isinstance(window_s, int | float) and np.isfinite(window_s) and window_s > 0):
        raise GreenlocError(f"window_s must be a positive number of seconds, got {window_s!r}")
    meta, deployment = _sphere_inputs(seq, metadata_dir, house)
    tables = sphere_tables(seq, meta, annotator=annotator, require_labels=require_labels)
    rec = window_tables(tables, deployment, window_s=float(window_s),
                        require_labels=require_labels)
    if camera_remap is not None:
        return _audit.apply_camera_remap(rec, camera_remap)
    if not audit_cameras:
        return rec
    report = _audit.audit_cameras(rec, min_windows=min_audit_windows,
                                  min_share=min_audit_share)
    rec = replace(rec, camera_audit=report)
    return _audit.apply_camera_remap(rec, report.remap) if report.status == "remap" else rec


def _select_sequences(base: Path, sequences: Iterable[str | os.PathLike[str]] | None
                      ) -> list[Path]:
    available = list_sequences(base)
    if sequences is None:
        return available
    by_name: dict[str, Path] = {}
    for p in available:
        by_name.setdefault(p.name, p)
    chosen = []
    for s in sequences:
        p = Path(s)
        if p.is_dir() and (p / "acceleration.csv").is_file():
            chosen.append(p)
        elif str(s) in by_name:
            chosen.append(by_name[str(s)])
        else:
            raise GreenlocError(
                f"{base}: no sequence {str(s)!r}; available: "
                f"{', '.join(p.name for p in available)}")
    return chosen


def load_sphere(
    root: str | os.PathLike[str],
    sequences: Iterable[str | os.PathLike[str]] | None = None,
    **kw: Any,
) -> list[Recording]:
    """Load several SPHERE sequences (all under ``root`` by default).

    ``root`` is the data folder (``root/train/<seq>`` or ``root/<seq>``, with
    ``root/metadata``). ``sequences`` selects by folder name (``"00001"``) or by
    path; keyword arguments go to :func:`load_sphere_sequence`. Each recording
    carries its camera audit (``Recording.camera_audit``).
    """
    base = Path(root)
    chosen = _select_sequences(base, sequences)
    if "metadata_dir" not in kw and (base / "metadata" / "rooms.json").is_file():
        kw["metadata_dir"] = base / "metadata"
    if "house" not in kw:
        kw["house"] = load_house("sphere")
    return [load_sphere_sequence(p, **kw) for p in chosen]


# ----------------------------------------------------------------------------- converter


CONVERSION_FILE = "conversion.json"
"""The file of a converted sequence folder that records how it was converted."""


@dataclass(frozen=True)
class ConvertedSequence:
    """One SPHERE sequence written as a recording folder by :func:`convert_sphere`.

    Attributes
    ----------
    name : str
        The sequence (``"00007"``), also the recording folder's name.
    folder : Path
        The recording folder written.
    camera_audit : CameraAudit or None
        The camera audit of the sequence (None when not audited).
    sensor_renames : dict of str to str
        Camera sensor of a SPHERE file -> the sensor its detections were written
        as (the audit's remap; empty when none was applied).
    """

    name: str
    folder: Path
    camera_audit: _audit.CameraAudit | None
    sensor_renames: dict[str, str]


def _renames(deployment: Deployment, remap: Mapping[str, str]) -> dict[str, str]:
    """The audit's remap (sensor -> room it sees) as sensor -> sensor of that room."""
    by_room: dict[str, str] = {}
    for o in deployment.hard_oracles:
        if o.covers[0] in by_room:
            raise GreenlocError(f"cannot convert a camera remap: two cameras cover "
                                f"{o.covers[0]!r} ({by_room[o.covers[0]]}, {o.name})")
        by_room[o.covers[0]] = o.name
    return {sensor: by_room[room] for sensor, room in remap.items()
            if by_room[room] != sensor}


def _renamed(tables: RecordingTables, renames: Mapping[str, str]) -> RecordingTables:
    if not renames:
        return tables
    iv = tables.oracles
    assert iv.sensor is not None
    sensor = iv.sensor.copy()
    for old, new in renames.items():
        sensor[iv.sensor == old] = new
    return replace(tables, oracles=replace(iv, sensor=sensor))


def _json_ready(value: Any) -> Any:
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    return value


def _conversion_record(seq: Path, annotator: int, tables: RecordingTables,
                       report: _audit.CameraAudit | None, renames: Mapping[str, str],
                       window_s: float) -> str:
    doc = {
        "converter": "greenloc.datasets.convert_sphere",
        "source": str(seq),
        "labels": f"location_{annotator}.csv" if tables.labels is not None else None,
        "span_s": [tables.start_s, tables.end_s],
        "camera_audit_window_s": window_s if report is not None else None,
        "camera_audit": _json_ready(asdict(report)) if report is not None else None,
        "sensor_renames": dict(renames),
        "note": ("oracles.csv holds the camera detections under the sensor that the camera "
                 "audit found to see them (sensor_renames: SPHERE file's sensor -> sensor "
                 "written); reading this folder needs no remap")
        if renames else "oracles.csv holds the camera files' detections as they are",
    }
    return json.dumps(doc, indent=2) + "\n"


def convert_sphere(
    src_root: str | os.PathLike[str],
    dst_root: str | os.PathLike[str],
    *,
    sequences: Iterable[str | os.PathLike[str]] | None = None,
    audit: bool = True,
    annotator: int = 0,
    min_audit_windows: int = _audit.DEFAULT_MIN_WINDOWS,
    min_audit_share: float = _audit.DEFAULT_MIN_SHARE,
) -> list[ConvertedSequence]:
    """Convert SPHERE sequences into a deployment folder of the recording format.

    Writes ``dst_root/deployment.toml`` (:func:`sphere_deployment`) and, per
    sequence, ``dst_root/<sequence>/`` with ``rss.csv``, ``oracles.csv``,
    ``labels.csv`` (when ``location_<annotator>.csv`` exists),
    ``recording.toml`` (the span of ``meta.json``) and ``conversion.json``
    (source, camera audit, renames). Reading a converted folder with
    :func:`~greenloc.home.folder.read_recording` gives the arrays
    :func:`load_sphere_sequence` gives, at every window length.

    Parameters
    ----------
    src_root : path
        The SPHERE data folder (as for :func:`load_sphere`).
    dst_root : path
        The deployment folder to write (created if missing).
    sequences : iterable of str or path, optional
        Sequences to convert (default: all under ``src_root``).
    audit : bool, default True
        Audit the cameras of each labelled sequence (at the deployment's
        window length, 1 s) and, when the audit finds a remap, write the
        detections of each swapped camera file under the camera that sees them.
    annotator : int, default 0
        Which ``location_<annotator>.csv`` becomes ``labels.csv``.
    min_audit_windows, min_audit_share :
        Evidence the audit needs before it remaps a camera.

    Returns
    -------
    list of ConvertedSequence
        One per sequence written, with its camera audit.
    """
    base = Path(src_root)
    chosen = _select_sequences(base, sequences)
    names = [p.name for p in chosen]
    if len(set(names)) != len(names):
        raise GreenlocError(f"{base}: two sequences share a name ({sorted(names)}): convert "
                            "them into different folders")
    if (base / "metadata" / "rooms.json").is_file():
        meta_dirs = {base / "metadata"}
    else:
        meta_dirs = {find_metadata_dir(p) for p in chosen}
    if len(meta_dirs) != 1:
        raise GreenlocError(f"{base}: the sequences have different metadata folders "
                            f"({', '.join(map(str, sorted(meta_dirs)))}): convert them apart")
    meta, deployment = _sphere_inputs(chosen[0], meta_dirs.pop(), None)
    dst = fresh_folder(dst_root, "convert-sphere writes a fresh folder (remove it, or "
                                 "choose another)")
    window_s = deployment.timing.window_seconds
    checked = []
    for seq in chosen:  # every sequence read and checked before anything is written
        tables = sphere_tables(seq, meta, annotator=annotator)
        rec = window_tables(tables, deployment)
        report = None
        renames: dict[str, str] = {}
        if audit:
            report = _audit.audit_cameras(rec, min_windows=min_audit_windows,
                                          min_share=min_audit_share)
            if report.status == "remap":
                renames = _renames(deployment, report.remap)
        checked.append((seq, tables, report, renames))
    return _write_fresh(dst, deployment, checked, annotator, window_s)


def _write_fresh(dst: Path, deployment: Deployment,
                 checked: list[tuple[Path, RecordingTables, Any, dict[str, str]]],
                 annotator: int, window_s: float) -> list[ConvertedSequence]:
    """Write the converted deployment into a temporary folder beside ``dst``, then
    move it to ``dst``: a reader sees no folder or the whole conversion."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent))
    try:
        write_deployment(deployment, tmp / DEPLOYMENT_FILE)
        out = []
        for seq, tables, report, renames in checked:
            folder = write_recording(_renamed(tables, renames), tmp / seq.name)
            write_text(folder / CONVERSION_FILE,
                       _conversion_record(seq, annotator, tables, report, renames, window_s))
            out.append(ConvertedSequence(name=seq.name, folder=dst / seq.name,
                                         camera_audit=report, sensor_renames=renames))
        os.chmod(tmp, 0o777 & ~_umask())
        if dst.is_dir():
            dst.rmdir()  # empty (checked above)
        os.replace(tmp, dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
