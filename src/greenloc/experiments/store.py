"""A results folder that survives interruption: one atomic file per finished task.

The folder belongs to one run **identity**: a hash of the run's resolved config
and of a fingerprint of its input data (:func:`input_fingerprint`). The identity
and what went into it are saved in ``identity.json``; resuming in a folder that
holds another identity's results, or results without a recorded identity, is
refused, so that results of two configurations or of two versions of the input
data are never mixed. Each finished task's records are a Parquet file under
``parts/`` that names its identity and task, with page checksums; a part that
fails to read or to match is removed, with a warning, and its task runs again.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from greenloc.atomic import create_text, remove_stale_temp_files, write_text, write_with
from greenloc.errors import GreenlocError
from greenloc.experiments.config import to_toml

CONFIG_NAME = "config.toml"
IDENTITY_NAME = "identity.json"
PARTS_DIR = "parts"
_PART_META = b"greenloc"
_CHUNK_BYTES = 1 << 20
_SHOWN = 3  # differing names quoted in a message


class DamagedPartWarning(UserWarning):
    """A finished task's file could not be read or does not match; it runs again."""


def input_fingerprint(paths: Iterable[str | os.PathLike[str]],
                      root: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """The sha256 of each input file, by its path relative to ``root``.

    Parameters
    ----------
    paths : iterable of path
        Input files, or folders (every file below them counts).
    root : path, optional
        The names are relative to it (every path must lie below it); by default,
        relative to each given path's parent.

    Returns
    -------
    dict
        ``relative path -> sha256 hex digest`` of the file's size and content
        (read in chunks), sorted by path.
    """
    base = None if root is None else Path(os.path.abspath(root))
    found: dict[str, str] = {}
    for given in paths:
        start = Path(given)
        if not start.exists():
            raise GreenlocError(f"{start}: input file or folder not found")
        files = sorted(p for p in start.rglob("*") if p.is_file()) if start.is_dir() else [start]
        # absolute, symbolic links kept: a linked data file is named where it is linked
        anchor = base if base is not None else Path(os.path.abspath(start)).parent
        for file in files:
            try:
                name = Path(os.path.abspath(file)).relative_to(anchor).as_posix()
            except ValueError:
                raise GreenlocError(f"{file}: input file outside {anchor}") from None
            found[name] = _file_digest(file)
    return dict(sorted(found.items()))


def _file_digest(path: Path) -> str:
    digest = hashlib.sha256(f"{path.stat().st_size}\n".encode())
    with path.open("rb") as fh:
        while chunk := fh.read(_CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


def run_identity(config: Mapping[str, Any], inputs: Mapping[str, str]) -> str:
    """The sha256 of a run's resolved config and input fingerprint."""
    return hashlib.sha256(_canonical({"config": config, "inputs": inputs}).encode()).hexdigest()


class ResultStore:
    """A folder holding a run's identity, resolved config, finished tasks and records.

    Parameters
    ----------
    root : path
        The output folder (created if missing).
    config : dict
        The resolved configuration.
    inputs : mapping, optional
        Fingerprint of the input data (see :func:`input_fingerprint`); none for a
        run without input files.
    keep_saved : bool, default False
        Keep the records of the tasks this object saves, for :meth:`gather` to take
        instead of reading their files back: for a study of many small parts (the
        validation's 1 632, 6 ms each to read), at the cost of holding them in memory
        during the run.

    Raises
    ------
    GreenlocError
        If the folder holds results of another identity (another config or other
        input data), or results without a recorded identity.
    """

    def __init__(self, root: str | Path, config: dict[str, Any],
                 inputs: Mapping[str, str] | None = None, *, keep_saved: bool = False) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise GreenlocError(f"{self.root}: exists and is not a folder")
        self.root.mkdir(parents=True, exist_ok=True)
        self.config = config
        self.inputs = dict(inputs or {})
        self.identity = run_identity(config, self.inputs)
        self._keep_saved = keep_saved
        self._saved: dict[str, pd.DataFrame] = {}
        """With ``keep_saved``, the records of the tasks saved by this object, for
        :meth:`gather` (the frame its file reads back as: a Parquet round trip is exact
        for these frames)."""
        self._claim()
        write_text(self.root / CONFIG_NAME, to_toml(config))
        parts = self.root / PARTS_DIR
        parts.mkdir(exist_ok=True)
        # a process killed while writing leaves its temporary file behind: drop those
        # (their tasks are not done and run again), never a live writer's
        for folder in (self.root, parts):
            remove_stale_temp_files(folder)

    # ----------------------------------------------------------------- identity

    def _claim(self) -> None:
        path = self.root / IDENTITY_NAME
        if not path.exists() and self._holds_results():
            raise GreenlocError(
                f"{self.root} holds results without a record of their configuration and input "
                f"data ({IDENTITY_NAME} is missing), so they cannot be resumed safely; use "
                "another --out folder or delete that one")
        record = {"identity": self.identity, "config": self.config, "inputs": self.inputs}
        if create_text(path, json.dumps(record, indent=1, sort_keys=True, default=str) + "\n"):
            return
        saved = _read_identity(path)
        if saved.get("identity") != self.identity:
            raise GreenlocError(f"{self.root} holds results of {self._difference(saved)}; use "
                                "another --out folder or delete that one")

    def _holds_results(self) -> bool:
        parts = self.root / PARTS_DIR
        return (self.root / "records.parquet").exists() or (
            parts.is_dir() and any(parts.glob("*.parquet")))

    def _difference(self, saved: dict[str, Any]) -> str:
        """What differs between this run and the one that wrote ``saved``."""
        what = []
        config = _flatten(self.config)
        old = _flatten(saved.get("config") or {})
        keys = sorted(k for k in set(config) | set(old) if _canonical(config.get(k, None))
                      != _canonical(old.get(k, None)))
        if keys:
            what.append(f"another configuration (differs in: {_some(keys)})")
        inputs = self.inputs
        old_inputs = saved.get("inputs") or {}
        changes = [*(f"{n} changed" for n in sorted(set(inputs) & set(old_inputs))
                     if inputs[n] != old_inputs[n]),
                   *(f"{n} new" for n in sorted(set(inputs) - set(old_inputs))),
                   *(f"{n} gone" for n in sorted(set(old_inputs) - set(inputs)))]
        if changes:
            what.append(f"other input data ({_some(changes)})")
        return " and ".join(what) or "another run identity"

    # ----------------------------------------------------------------- parts

    def part_path(self, key: str) -> Path:
        """Where the records of task ``key`` live."""
        return self.root / PARTS_DIR / f"{key}.parquet"

    def is_done(self, key: str) -> bool:
        """Whether task ``key`` has finished: its file exists, reads and matches.

        A damaged file is removed (with a :class:`DamagedPartWarning`), so that
        the task runs again.
        """
        return self.load_part(key) is not None

    def save_part(self, key: str, frame: pd.DataFrame) -> None:
        """Store the records of a finished task atomically, with this run's identity."""
        table = pa.Table.from_pandas(frame, preserve_index=False)
        stamp = {"identity": self.identity, "key": key, "rows": table.num_rows,
                 "columns": table.column_names}
        table = table.replace_schema_metadata(
            {**(table.schema.metadata or {}), _PART_META: json.dumps(stamp).encode()})
        write_with(self.part_path(key),
                   lambda fh: pq.write_table(table, fh, write_page_checksum=True), binary=True)
        if self._keep_saved:
            self._saved[key] = frame

    def load_part(self, key: str) -> pd.DataFrame | None:
        """The records of task ``key``; ``None`` if it has not finished or was damaged.

        A damaged file (it does not read, fails its checksums, or its identity,
        task, columns or row count do not match) is removed with a
        :class:`DamagedPartWarning`.
        """
        path = self.part_path(key)
        if not path.exists():
            return None
        try:
            table = pq.read_table(path, page_checksum_verification=True)
            problem = self._mismatch(key, table)
            frame = None if problem else table.to_pandas()
        except (OSError, ValueError, TypeError, KeyError, pa.ArrowException) as exc:
            problem = f"it does not read: {exc}"
        if problem:
            warnings.warn(f"{path}: damaged result file ({problem}); removed, its task runs "
                          "again", DamagedPartWarning, stacklevel=2)
            path.unlink(missing_ok=True)
            return None
        return frame

    def _mismatch(self, key: str, table: pa.Table) -> str:
        """Why ``table`` is not task ``key``'s records of this run ('' if it is)."""
        raw = (table.schema.metadata or {}).get(_PART_META)
        if raw is None:
            return "no greenloc stamp"
        stamp = json.loads(raw)
        if stamp.get("identity") != self.identity:
            return "written by another run"
        if stamp.get("key") != key:
            return f"it holds task {stamp.get('key')!r}"
        if stamp.get("rows") != table.num_rows or stamp.get("columns") != table.column_names:
            return (f"{table.num_rows} rows of {table.num_columns} columns instead of "
                    f"{stamp.get('rows')} of {len(stamp.get('columns') or [])}")
        return ""

    def gather(self, keys: Iterable[str], sort_by: list[str]) -> pd.DataFrame:
        """All tasks' records in one frame, in a canonical order.

        With ``keep_saved``, a task saved by this object is taken as it was saved (and
        let go: gathered once); the others are read from their files.
        """
        frames = []
        for key in keys:
            frame = self._saved.pop(key, None)
            if frame is None:
                frame = self.load_part(key)
            if frame is None:
                raise GreenlocError(
                    f"{self.root}: the records of task {key} are missing or were damaged; "
                    "run the same command again to compute them")
            frames.append(frame)
        if not frames:
            raise GreenlocError(f"{self.root}: no finished task to gather")
        records = pd.concat(frames, ignore_index=True)
        frames.clear()  # the parts' frames go before the sort copies the whole
        return records.sort_values(sort_by, kind="stable", ignore_index=True)

    def write_records(self, records: pd.DataFrame, name: str = "records.parquet") -> Path:
        """Write the gathered records atomically."""
        return write_with(self.root / name, lambda fh: records.to_parquet(fh, index=False),
                          binary=True)


class StoreSet:
    """Several studies' stores behind one: their tasks run as one batch (one pool of
    workers) and each task's records are saved in its own study's store.

    A task's key in the set is ``<label>/<key>``, its study's label (which may hold
    ``/`` itself: a folder below the study's) and its key there (which does not); the
    set's identity is that of all its stores.
    """

    def __init__(self, stores: Mapping[str, ResultStore]) -> None:
        if not stores or not all(stores):
            raise GreenlocError("a store set needs at least one store, each with a label")
        self.stores = dict(stores)
        joined = "\n".join(f"{label}={store.identity}" for label, store in self.stores.items())
        self.identity = hashlib.sha256(joined.encode()).hexdigest()

    def _route(self, key: str) -> tuple[ResultStore, str]:
        label, sep, inner = key.rpartition(SEP)
        store = self.stores.get(label)
        if not sep or store is None:
            raise GreenlocError(f"task {key!r} names no store of this set (labels: "
                                f"{', '.join(self.stores)})")
        return store, inner

    def is_done(self, key: str) -> bool:
        """Whether task ``<label>/<key>`` has finished in its study's store."""
        store, inner = self._route(key)
        return store.is_done(inner)

    def save_part(self, key: str, frame: pd.DataFrame) -> None:
        """Save task ``<label>/<key>``'s records in its study's store."""
        store, inner = self._route(key)
        store.save_part(inner, frame)


SEP = "/"
"""Between a study's label and a task's key in a :class:`StoreSet`."""


def _read_identity(path: Path) -> dict[str, Any]:
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise GreenlocError(f"{path}: unreadable ({exc}); use another --out folder or delete "
                            f"{path.parent}") from None
    if not isinstance(saved, dict):
        raise GreenlocError(f"{path}: not a greenloc identity record; use another --out folder "
                            f"or delete {path.parent}")
    return saved


def _flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted keys: ``{"simulation": {"seed": 1}}`` -> ``simulation.seed``."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _some(names: list[str]) -> str:
    shown = ", ".join(names[:_SHOWN])
    return shown + (f" and {len(names) - _SHOWN} more" if len(names) > _SHOWN else "")


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)
