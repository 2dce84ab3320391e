"""Atomic file writing: a finished file is either complete or absent, never partial.

Each writer writes into a temporary file in the target's own folder and then
moves it over the target with :func:`os.replace`, which is atomic on POSIX and
Windows when both paths are on the same file system. A reader therefore sees
either the old file or the complete new one; if the writer raises (or the
process is killed), the target is left untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import pandas as pd

from greenloc.errors import GreenlocError

TEMP_SUFFIX = ".tmp"
"""Suffix of the temporary files (their names also start with a dot)."""


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_current_umask()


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
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GreenlocError(f"cannot create folder {target.parent}: {exc}") from exc
    fd, tmp_name = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=TEMP_SUFFIX
    )
    tmp = Path(tmp_name)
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


