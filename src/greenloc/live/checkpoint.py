"""The service's state folder: its description, the checkpoints, the logs.

Layout::

    service.json                    the play grid and the broker client id (written once)
    stats.json                      the latest counters
    journal/<play>.jsonl            every accepted message since the start of that play
    devices/<device>/localiser.npz  the device's localiser, agent and controller
    devices/<device>/plays.csv      one row per play
    devices/<device>/locations.csv  one row per window
    bootstrap.npz                   without --model: the bootstrap's evidence and cost
    model/                          the model folder the bootstrap fitted

A device's checkpoint is written atomically (:func:`greenloc.localiser.save_state`)
after each of its plays, by a writer thread so that the message loop never waits
on the disk. On restart :func:`resume_devices` reads the checkpoints and cuts the
logs back to the plays they hold; the journal (:mod:`greenloc.live.journal`)
then brings the service to where it stopped.
"""

from __future__ import annotations

import csv
import fcntl
import hashlib
import io
import json
import math
import os
import queue
import re
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from greenloc.atomic import check_not_an_input, check_output_dir, write_text
from greenloc.errors import GreenlocError
from greenloc.home.deployment import DEPLOYMENT_FILE, Deployment
from greenloc.home.folder import RSS_FILE
from greenloc.live.device import DeviceTrack
from greenloc.localiser import (
    MODEL_INFO_FILE,
    STATE_FILE,
    LocaliserState,
    load_state,
    save_state,
)
from greenloc.records import LIVE_LOCATIONS, LIVE_PLAYS, Column

SERVICE_FILE = "service.json"
STATS_FILE = "stats.json"
LOCK_FILE = "lock"
JOURNAL_DIR = "journal"
DEVICES_DIR = "devices"
PLAYS_FILE = "plays.csv"
LOCATIONS_FILE = "locations.csv"

_SAFE = re.compile(r"[^A-Za-z0-9._-]")


def safe_name(device: str) -> str:
    """A file and Home Assistant object-id name for ``device``: its letters, digits,
    ``.``, ``_`` and ``-``, others as ``_``, plus a short hash when anything changed."""
    safe = _SAFE.sub("_", device)
    if safe != device or safe.startswith("."):
        digest = hashlib.blake2b(device.encode("utf-8"), digest_size=4).hexdigest()
        safe = f"{safe.lstrip('.')}-{digest}"
    return safe


def _holder(fd: int) -> str:
    """Who holds a lock file (the pid written in it), for the message."""
    try:
        text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
    except OSError:
        text = ""
    return f"pid {text}" if text.isdigit() else "another process"


def _locked(root: Path, holder: str) -> str:
    return (f"{root}: the state folder is in use by another greenloc serve ({holder}); "
            "stop it, or give this one another --state")


_INPUT_MARKS = ((DEPLOYMENT_FILE, "deployment's folder"), (RSS_FILE, "recording"),
                (MODEL_INFO_FILE, "model folder"), (STATE_FILE, "model folder"))
"""Files that mark a folder as an input (a state folder holds none at its top)."""


def _read_service(root: Path) -> dict[str, Any] | None:
    """``root``'s ``service.json``, or None when there is none."""
    path = root / SERVICE_FILE
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise GreenlocError(f"{path}: unreadable ({exc}); the state folder is damaged") \
            from None
    if not isinstance(doc, dict):
        raise GreenlocError(f"{path}: not a service description")
    return doc


def _service_of(deployment: Deployment) -> dict[str, Any]:
    """What ``service.json`` records of the deployment (a restart must match it)."""
    return {"deployment": deployment.name, "window_seconds": deployment.timing.window_seconds,
            "play_windows": deployment.timing.play_windows,
            "n_locations": deployment.n_locations, "ap_names": list(deployment.ap_names)}


def _check_service(root: Path, doc: dict[str, Any], deployment: Deployment) -> None:
    """Refuse a ``service.json`` written for another deployment or timing."""
    changed = [k for k, v in _service_of(deployment).items() if doc.get(k) != v]
    if doc.get("format") != "greenloc-serve" or changed:
        raise GreenlocError(
            f"{root / SERVICE_FILE}: this state folder belongs to another deployment "
            f"or timing ({', '.join(changed) or 'format'} differ); use a new --state "
            "folder")


class StateDir:
    """The state folder of one service, locked while the service runs (``lock``: an
    exclusive ``flock`` and the holder's pid), so that a second service on the same folder
    refuses to start.

    Parameters
    ----------
    root : path
        The folder (created).
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self._lock: int | None = None
        try:
            (self.root / JOURNAL_DIR).mkdir(parents=True, exist_ok=True)
            (self.root / DEVICES_DIR).mkdir(exist_ok=True)
            fd = os.open(self.root / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise GreenlocError(f"{self.root}: cannot create the state folder ({exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _holder(fd)
            os.close(fd)
            raise GreenlocError(_locked(self.root, holder)) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self._lock = fd

    @staticmethod
    def check_place(root: str | os.PathLike[str], model_dir: str | os.PathLike[str] | None,
                    deployment_file: str | os.PathLike[str]) -> None:
        """Refuse, creating nothing, a state folder that cannot be one (a file, not
        writable), that is or lies inside the model folder, that is the deployment's
        folder (it may hold the state folder), or that is or lies inside any recording
        or model folder, or is any deployment's folder (by the files that mark them)."""
        check_output_dir(root)
        deployment = Path(deployment_file)
        check_not_an_input(root, [] if model_dir is None else [("model folder (--model)",
                                                                 model_dir)],
                           [("deployment's folder", deployment if deployment.is_dir()
                             else deployment.parent)])
        target = Path(root).resolve()
        for folder in (target, *target.parents):
            for name, what in _INPUT_MARKS:
                if (folder / name).is_file() and (folder == target or name != DEPLOYMENT_FILE):
                    where = "it" if folder == target else f"{folder}, which holds it,"
                    raise GreenlocError(f"{root}: {where} holds {name}: a {what}, not a state "
                                        "folder; greenloc never writes into its inputs: give "
                                        "--state a folder of its own")

    @classmethod
    def check_resumable(cls, root: str | os.PathLike[str], deployment: Deployment) -> None:
        """Refuse, creating nothing, a state folder another service holds, one written
        for another deployment or timing, or one whose device checkpoints do not resume
        (unreadable, or not of this deployment's sizes)."""
        cls.check_unlocked(root)
        doc = _read_service(Path(root))
        if doc is not None:
            _check_service(Path(root), doc, deployment)
        devices = Path(root) / DEVICES_DIR
        for folder in sorted(devices.iterdir()) if devices.is_dir() else []:
            if (folder / STATE_FILE).is_file():
                _resume_track(folder / STATE_FILE, deployment)

    @classmethod
    def check_unlocked(cls, root: str | os.PathLike[str]) -> None:
        """Refuse a state folder another service holds, creating nothing."""
        path = Path(root) / LOCK_FILE
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return  # no lock file: nobody holds it (or a new folder)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            holder = _holder(fd)
            raise GreenlocError(_locked(Path(root), holder)) from None
        finally:
            os.close(fd)

    def release(self) -> None:
        """Let the folder go (the process's end does it too)."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def read_service(self) -> dict[str, Any] | None:
        """``service.json``, or None in a new state folder."""
        return _read_service(self.root)

    def write_service(self, doc: dict[str, Any]) -> None:
        """Write ``service.json`` atomically."""
        write_text(self.root / SERVICE_FILE, json.dumps(doc, indent=1, sort_keys=True) + "\n")

    def open_service(self, deployment: Deployment) -> dict[str, Any]:
        """``service.json``, written for ``deployment`` in a new state folder; refused
        when it was written for another deployment or timing."""
        doc = self.read_service()
        if doc is None:
            digest = hashlib.blake2b(str(self.root.resolve()).encode("utf-8"),
                                     digest_size=6).hexdigest()
            doc = {"format": "greenloc-serve", "version": 1, "client_id": f"greenloc-{digest}",
                   **_service_of(deployment), "origin_s": None}
            self.write_service(doc)
        _check_service(self.root, doc, deployment)
        return doc

    def set_origin(self, origin_s: float) -> None:
        """Record the play grid's origin in ``service.json``."""
        doc = self.read_service() or {}
        doc["origin_s"] = origin_s
        self.write_service(doc)

    def read_stats(self) -> dict[str, Any] | None:
        """``stats.json``, or None (none yet, or unreadable)."""
        try:
            doc = json.loads((self.root / STATS_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return doc if isinstance(doc, dict) else None

    def write_stats(self, doc: dict[str, Any]) -> None:
        """Write ``stats.json`` atomically."""
        write_text(self.root / STATS_FILE, json.dumps(doc, indent=1, sort_keys=True) + "\n")

    def device_dir(self, device: str) -> Path:
        """The folder of one device."""
        return self.root / DEVICES_DIR / safe_name(device)

    def device_dirs(self) -> list[Path]:
        """Every device folder."""
        return sorted(p for p in (self.root / DEVICES_DIR).iterdir() if p.is_dir())

    @staticmethod
    def checkpoint(folder: Path) -> Path:
        """The checkpoint file of a device folder."""
        return folder / STATE_FILE

    @property
    def journal_dir(self) -> Path:
        """The journal's folder."""
        return self.root / JOURNAL_DIR


class DeviceLogs:
    """Every device's ``plays.csv`` and ``locations.csv``, opened when first written.

    Parameters
    ----------
    state : StateDir
        The state folder.
    """

    def __init__(self, state: StateDir) -> None:
        self.state = state
        self._logs: dict[str, tuple[AppendLog, AppendLog]] = {}

    @staticmethod
    def of_folder(folder: Path) -> tuple[AppendLog, AppendLog]:
        """The plays and locations logs of a device folder."""
        return (AppendLog(folder / PLAYS_FILE, LIVE_PLAYS.columns),
                AppendLog(folder / LOCATIONS_FILE, LIVE_LOCATIONS.columns))

    def append(self, device: str, record: dict[str, Any], rows: list[dict[str, Any]]) -> None:
        """One play of ``device``: its record and its per-window rows."""
        logs = self._logs.get(device)
        if logs is None:
            logs = self._logs[device] = self.of_folder(self.state.device_dir(device))
        logs[0].append([record])
        logs[1].append(rows)


def resume_devices(state: StateDir, deployment: Deployment) -> list[DeviceTrack]:
    """The devices of a state folder from their checkpoints, each log cut back to the
    plays its checkpoint holds (the journal's replay writes the others again)."""
    tracks = []
    for folder in state.device_dirs():
        path = state.checkpoint(folder)
        done = 0
        if path.is_file():
            track = _resume_track(path, deployment)
            tracks.append(track)
            done = track.plays_logged
        for log in DeviceLogs.of_folder(folder):
            log.keep_below(done)
    return tracks


def _resume_track(path: Path, deployment: Deployment) -> DeviceTrack:
    """The device of the checkpoint ``path``, refused unless it fits ``deployment``."""
    n_aps = len(deployment.ap_names)
    state = load_state(path)  # its refusals name the file
    try:
        track = DeviceTrack.resume(state, deployment.timing.play_windows, n_aps)
    except GreenlocError as exc:
        raise GreenlocError(f"{path}: {exc}") from None
    if track.localiser.n_states != deployment.n_locations or \
            track.localiser.model.n_aps != n_aps:
        raise GreenlocError(f"{path}: the checkpoint's model does not fit the deployment")
    return track


class CheckpointWriter:
    """A thread that writes checkpoints (and runs other disk jobs) in order."""

    def __init__(self) -> None:
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="greenloc-checkpoints",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            try:
                if job is None:
                    return
                if self._error is None:
                    job()
            except BaseException as exc:  # reported to the message loop by check()
                self._error = exc
            finally:
                self._jobs.task_done()

    def check(self) -> None:
        """Raise the first error a job met."""
        if self._error is not None:
            raise GreenlocError(f"writing the state folder failed: {self._error}")

    def save(self, path: Path, state: LocaliserState) -> None:
        """Write ``state`` to ``path`` (the caller hands over a state it no longer changes)."""
        self.check()
        def job() -> None:
            save_state(path, state)

        self._jobs.put(job)

    def call(self, job: Callable[[], None]) -> None:
        """Run ``job`` after the jobs submitted so far."""
        self.check()
        self._jobs.put(job)

    def flush(self) -> None:
        """Wait until every job submitted so far is done."""
        self._jobs.join()
        self.check()

    def close(self) -> None:
        """Finish the jobs and stop the thread."""
        self._jobs.put(None)
        self._thread.join()
        self.check()


def _text(value: Any) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


class AppendLog:
    """A CSV log with a ``play`` column, appended play by play."""

    def __init__(self, path: Path, columns: Sequence[Column]) -> None:
        self.path = path
        self.names = [c.name for c in columns]
        self._play = self.names.index("play")

    def append(self, rows: Sequence[dict[str, Any]]) -> None:
        """Append rows (one ``write`` call), with the header in a new file."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        if not self.path.exists():
            writer.writerow(self.names)
        writer.writerows([[_text(r[n]) for n in self.names] for r in rows])
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, buffer.getvalue().encode("utf-8"))
        finally:
            os.close(fd)

    def keep_below(self, play: int) -> None:
        """Cut off the rows of plays ``>= play`` and any partial last line."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        header_end = data.find(b"\n") + 1
        cut = end
        while cut > header_end:
            start = data.rfind(b"\n", 0, cut - 1) + 1
            row = next(csv.reader([data[start:cut - 1].decode("utf-8")]))
            if int(row[self._play]) < play:
                break
            cut = start
        if cut != len(data):
            os.truncate(self.path, max(cut, header_end))
