"""Atomic file writing: a finished file is either complete or absent, never partial.

Each writer writes into a temporary file in the target's own folder and then
moves it over the target with :func:`os.replace`, which is atomic on POSIX and
Windows when both paths are on the same file system. A reader therefore sees
either the old file or the complete new one; if the writer raises (or the
process is killed), the target is left untouched.

A temporary file's name carries its writer's process id and host, so that the
leftovers of a killed writer can be told apart from the files that a live
writer (another run in the same folder) is still writing: see
:func:`remove_stale_temp_files`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import socket
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from greenloc.errors import GreenlocError

if TYPE_CHECKING:  # a CSV writer needs no pandas import: reading a home must not load it
    import pandas as pd

TEMP_SUFFIX = ".tmp"
"""Suffix of the temporary files (their names also start with a dot)."""

_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
"""This host, as it appears in the names of the temporary files."""

# .<target name>.<writer pid>-<writer host>.<random>.tmp
_TEMP_NAME = re.compile(
    r"^\..+\.(?P<pid>\d+)-(?P<host>[0-9a-f]{8})\.[^.]+" + re.escape(TEMP_SUFFIX) + "$")


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_current_umask()


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Check, before anything is written, that ``path`` can be an output folder.

    It must be an existing folder, or a path whose nearest existing ancestor is a
    folder, writable by this process (its missing folders are then created by
    the writers). Nothing is created here.

    Raises
    ------
    GreenlocError
        For an empty path, a path that exists and is not a folder, a path under a
        file, or a folder this process cannot write into.
    """
    if not os.fspath(path).strip():
        raise GreenlocError("the output folder is an empty path; give a folder name")
    target = Path(path)
    try:
        probe = target
        while not _exists(probe, os.stat):
            if _exists(probe, os.lstat):
                raise GreenlocError(f"{target}: {probe} is a broken symbolic link")
            if probe.parent == probe:
                break
            probe = probe.parent
        is_dir = probe.is_dir()
        writable = os.access(probe, os.W_OK | os.X_OK)
    except OSError as exc:
        raise GreenlocError(f"{target}: cannot be an output folder ({exc.strerror})") from None
    if not is_dir:
        what = "exists and is not a folder" if probe == target else f"{probe} is not a folder"
        raise GreenlocError(f"{target}: cannot be an output folder: {what}")
    if not writable:
        where = "it" if probe == target else probe
        raise GreenlocError(f"{target}: cannot be an output folder: no permission to write "
                            f"into {where}")
    return target


def check_not_an_input(out: str | os.PathLike[str],
                       inside: Sequence[tuple[str, str | os.PathLike[str]]] = (),
                       equal: Sequence[tuple[str, str | os.PathLike[str]]] = ()) -> None:
    """Refuse an output folder that is, or lies inside, an input folder.

    ``inside`` lists ``(what, folder)`` pairs that ``out`` may neither be nor lie
    inside (recordings, a model folder, a data source); ``equal`` pairs that ``out``
    may not be (a deployment's folder, which may hold the outputs' folders).
    Paths are compared after resolving symbolic links.
    """
    target = Path(out).resolve()
    for what, folder, strict in [*((w, f, False) for w, f in inside),
                                 *((w, f, True) for w, f in equal)]:
        base = Path(folder).resolve()
        if target == base:
            raise GreenlocError(f"{out}: the output folder is the {what} {folder}; greenloc "
                                "never writes into its inputs: choose another output folder")
        if not strict and base in target.parents:
            raise GreenlocError(f"{out}: the output folder is inside the {what} {folder}; "
                                "greenloc never writes into its inputs: choose another output "
                                "folder")


def _exists(path: Path, stat: Callable[[Path], object]) -> bool:
    """Whether ``stat`` finds ``path``; an error other than "not there" (a name too
    long, a loop of links, no permission) is raised."""
    try:
        stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return False
    return True


def _new_temp(target: Path) -> tuple[int, Path]:
    """A new temporary file beside ``target`` (its folder created): (descriptor, path)."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GreenlocError(f"cannot create folder {target.parent}: {exc}") from exc
    try:
        fd, name = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.{os.getpid()}-{_HOST}.",
            suffix=TEMP_SUFFIX)
    except OSError as exc:
        raise GreenlocError(f"cannot write into folder {target.parent}: {exc}") from exc
    return fd, Path(name)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success move it over ``path``.

    ``mode`` is ``"w"`` (text, UTF-8, ``\\n`` line endings) or ``"wb"``. The
    parent folder is created when missing. If the body of the ``with`` block
    raises, the temporary file is deleted and ``path`` keeps its old content
    (or stays absent).
    """
    if mode not in ("w", "wb"):
        raise GreenlocError(f"atomic_open supports modes 'w' and 'wb', not {mode!r}")
    target = Path(path)
    fd, tmp = _new_temp(target)
    try:
        if mode == "wb":
            handle: IO[Any] = os.fdopen(fd, "wb")
        else:
            handle = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically and return the path."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_with(path: str | os.PathLike[str], writer: Callable[[IO[Any]], object],
               binary: bool = False) -> Path:
    """Call ``writer(file_object)`` on a temporary file, then move it to ``path``."""
    with atomic_open(path, "wb" if binary else "w") as fh:
        writer(fh)
    return Path(path)


def write_csv(path: str | os.PathLike[str], frame: pd.DataFrame) -> Path:
    """Write a DataFrame as CSV (no index column) atomically."""
    return write_with(path, lambda fh: frame.to_csv(fh, index=False))




def create_text(path: str | os.PathLike[str], text: str) -> bool:
    """Write ``text`` to ``path`` atomically unless ``path`` already exists.

    Of several processes creating the same file at once, exactly one succeeds;
    the others find the complete file. Returns whether this call created it.
    """
    target = Path(path)
    fd, tmp = _new_temp(target)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _FILE_MODE)
        try:
            os.link(tmp, target)  # atomic, and fails if the target exists
        except FileExistsError:
            return False
        except OSError:  # a file system without hard links: check, then move
            if target.exists():
                return False
            os.replace(tmp, target)
        return True
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def temp_writer(path: str | os.PathLike[str]) -> tuple[int, bool] | None:
    """The writer of a temporary file: (process id, whether it ran on this host).

    ``None`` if ``path`` is not named as :func:`atomic_open` names its temporary
    files.
    """
    match = _TEMP_NAME.match(Path(path).name)
    if match is None:
        return None
    return int(match["pid"]), match["host"] == _HOST


def _process_alive(pid: int) -> bool:
    if os.name != "posix":  # no harmless probe of another process: assume it runs
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # it exists but belongs to someone else
        return True
    return True


def remove_stale_temp_files(folder: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary files in ``folder`` whose writer process has ended.

    A process killed while writing leaves its temporary file behind; the file of a
    writer that still runs (on this host), or of a writer on another host, is
    kept. Returns the files deleted.
    """
    removed = []
    for candidate in sorted(Path(folder).glob(f".*{TEMP_SUFFIX}")):
        writer = temp_writer(candidate)
        if writer is None:
            continue
        pid, this_host = writer
        if this_host and not _process_alive(pid):
            with contextlib.suppress(FileNotFoundError):
                candidate.unlink()
            removed.append(candidate)
    return removed
