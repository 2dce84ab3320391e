"""The boundary of the plots package: input checks, Markdown, atomic files.

Records come in as pandas DataFrames and are checked here (:func:`check_records`)
before anything is computed; tables go out as Markdown (:func:`markdown_table`)
and every file is written atomically.

Atomic writing (PNG, PDF, CSV, Markdown): each writer writes into a temporary file in the target's own folder and then
moves it over the target with :func:`os.replace`, which is atomic on POSIX and
Windows when both paths are on the same file system. A reader therefore sees
either the old file or the complete new one, never a half-written file; if the
writer raises, the temporary file is removed and the target is left untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from greenloc.errors import GreenlocError

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from matplotlib.figure import Figure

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


def save_figure(fig: Figure, stem: str | os.PathLike[str],
                formats: tuple[str, ...] = ("png", "pdf"), dpi: int = 150) -> list[Path]:
    """Save ``fig`` as ``stem.<format>`` for each format, each file atomically."""
    stem = Path(stem)
    paths = []
    for fmt in formats:
        target = stem.with_name(f"{stem.name}.{fmt}")
        with atomic_open(target, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=dpi, bbox_inches="tight")
        paths.append(target)
    return paths


def check_records(records: object, required: Iterable[str], what: str) -> pd.DataFrame:
    """Check that ``records`` is a non-empty DataFrame holding ``required`` columns.

    Raises :class:`GreenlocError` naming ``what`` (e.g. "simulation records") and
    every missing column. Returns the DataFrame itself (not a copy).
    """
    if not isinstance(records, pd.DataFrame):
        raise GreenlocError(
            f"{what} must be a pandas DataFrame, got {type(records).__name__}"
        )
    missing = [col for col in required if col not in records.columns]
    if missing:
        raise GreenlocError(
            f"{what} lack the column(s) {', '.join(missing)}; "
            f"they have {', '.join(map(str, records.columns)) or 'no columns'}"
        )
    if records.empty:
        raise GreenlocError(f"{what} are empty: there is nothing to summarise or plot")
    return records


def check_modes(records: pd.DataFrame, what: str) -> pd.Series:
    """Return a boolean Series "this play was in S1", checking ``mode`` is S1 or S2."""
    mode = records["mode"].astype(str)
    bad = sorted(set(mode.unique()) - {"S1", "S2"})
    if bad:
        raise GreenlocError(
            f"{what}: column 'mode' must hold 'S1' or 'S2', found {', '.join(bad[:5])}"
        )
    return mode == "S1"


def fmt_num(value: object, digits: int = 2) -> str:
    """A number for a Markdown table: rounded, ``n/a`` when missing."""
    if value is None:
        return "n/a"
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value)
    if not np.isfinite(number):
        return "n/a"
    text = f"{number:.{digits}f}"
    return "0." + "0" * digits if text == "-0." + "0" * digits else text


def fmt_mean_std(mean: object, std: object, digits: int = 2) -> str:
    """``mean (std)``, the paper's "mean (+- std)" layout."""
    return f"{fmt_num(mean, digits)} ({fmt_num(std, digits)})"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]],
                   align: Sequence[str] | None = None) -> str:
    """A GitHub-flavoured Markdown table; ``align`` holds ``"l"`` or ``"r"`` per column."""
    def cell(value: object) -> str:
        return str(value).replace("|", "\\|").replace("\n", " ")

    align = align or ["l"] * len(header)
    rule = ["---:" if a == "r" else ":---" for a in align]
    lines = ["| " + " | ".join(cell(h) for h in header) + " |",
             "| " + " | ".join(rule) + " |"]
    for row in rows:
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"
