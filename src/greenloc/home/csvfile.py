"""Plain CSV files with a header, read with the line number of every row.

Every recorded-data reader (:mod:`greenloc.home`, :mod:`greenloc.datasets`) reads its CSV files
through :func:`read_table`, so that every message about a bad value names the
file and the line a text editor shows (header = line 1, blank lines counted).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from greenloc.errors import GreenlocError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Table:
    """A CSV file read by :func:`read_table`.

    Attributes
    ----------
    path : Path
        The file.
    columns : tuple of str
        The header's column names (stripped), in file order.
    frame : DataFrame
        The columns that were read, one row per data line.
    lines : ndarray (K,) of int
        1-based line number in the file of each row (header = line 1).
    """

    path: Path
    columns: tuple[str, ...]
    frame: pd.DataFrame
    lines: IntArray

    def where(self, row: int) -> str:
        """``"<path>: line <n>"`` for row ``row`` (0-based) of the frame."""
        return f"{self.path}: line {int(self.lines[row])}"


def read_table(path: Path, *, required: Sequence[str], numeric: Sequence[str],
               text: Sequence[str] = (), what: str,
               others: Literal["ignore", "numeric"] = "ignore") -> Table:
    """Read a plain (unquoted) CSV file with a header, checking its shape.

    Parameters
    ----------
    path : Path
        The file.
    required : sequence of str
        Columns the header must hold.
    numeric, text : sequence of str
        Columns read as numbers (empty cell = NaN) and as text (when present).
    what : str
        What the file holds, for the message when it is missing.
    others : {"ignore", "numeric"}
        What to do with the header's other columns: drop them, or read them as
        numbers too.

    Raises
    ------
    GreenlocError
        Naming the file (and line) for a missing or empty file, a ragged or
        truncated row, missing columns and values that are not numbers.
    """
    if not path.is_file():
        raise GreenlocError(f"{path}: file not found ({what})")
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise GreenlocError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not buf.strip():
        raise GreenlocError(
            f"{path}: empty file; expected a header line with the columns {', '.join(required)}")
    arr = np.frombuffer(buf, dtype=np.uint8)
    nl = np.flatnonzero(arr == ord("\n"))
    starts = np.concatenate(([0], nl + 1))
    ends = np.concatenate((nl, [arr.size]))
    if starts[-1] == arr.size:  # nothing after the final newline
        starts, ends = starts[:-1], ends[:-1]
    lengths = ends - starts
    has_cr = (lengths > 0) & (arr[np.maximum(ends - 1, 0)] == ord("\r"))
    blank = (lengths - has_cr) == 0
    if blank[0]:
        raise GreenlocError(f"{path}: line 1 is empty; expected a header line")
    try:
        header = buf[starts[0]:ends[0]].decode("utf-8-sig").rstrip("\r")
    except UnicodeDecodeError:
        raise GreenlocError(f"{path}: line 1: the header is not UTF-8 text") from None
    cols = [c.strip() for c in header.split(",")]
    if len(set(cols)) != len(cols):
        raise GreenlocError(f"{path}: line 1: a column name appears twice in {cols}")
    missing = [c for c in required if c not in cols]
    if missing:
        raise GreenlocError(
            f"{path}: missing column(s) {', '.join(missing)}; the header has {', '.join(cols)}")
    lineno = np.arange(1, starts.size + 1)
    data = ~blank & (lineno > 1)
    quoted = b'"' in buf
    if not quoted:
        commas = np.concatenate(([0], np.cumsum(arr == ord(","))))
        n_fields = commas[ends] - commas[starts] + 1
        ragged = np.flatnonzero(data & (n_fields != len(cols)))
        if ragged.size:
            i = int(ragged[0])
            raise GreenlocError(
                f"{path}: line {i + 1}: {int(n_fields[i])} fields, expected {len(cols)} "
                f"({', '.join(cols)}): ragged or truncated row")
    numeric = [c for c in numeric if c in cols]
    text = [c for c in text if c in cols]
    if others == "numeric":
        numeric += [c for c in cols if c not in numeric and c not in text]
    usecols = [c for c in cols if c in set(numeric) | set(text)]
    try:
        frame = pd.read_csv(io.BytesIO(buf), header=0, names=cols, usecols=usecols,
                            skip_blank_lines=True, dtype={c: str for c in text},
                            encoding="utf-8", low_memory=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError,
            ValueError) as exc:
        raise GreenlocError(f"{path}: cannot parse as CSV ({exc})") from None
    lines = lineno[data]
    if lines.size != len(frame):  # quoted fields spanning lines: fall back to row numbers
        lines = np.arange(2, len(frame) + 2)
    table = Table(path=path, columns=tuple(cols), frame=frame, lines=lines.astype(np.int64))
    for c in numeric:
        col = frame[c]
        if col.dtype.kind in "fiu" or len(col) == 0:
            continue
        coerced = pd.to_numeric(col, errors="coerce") if col.dtype.kind != "b" else None
        bad = (np.ones(len(col), bool) if coerced is None
               else (coerced.isna() & col.notna()).to_numpy())
        row = int(np.flatnonzero(bad)[0]) if bad.any() else 0
        raise GreenlocError(
            f"{table.where(row)}: column {c}: {str(col.iloc[row])!r} is not a number")
    return table


def finite_column(table: Table, col: str, *, allow_missing: bool = False) -> FloatArray:
    """Column ``col`` as floats; raises for an empty cell (unless ``allow_missing``)
    or an infinite value, naming the line."""
    v = table.frame[col].to_numpy(dtype=np.float64)
    bad = ~np.isfinite(v) if not allow_missing else np.isinf(v)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        what = "is empty" if np.isnan(v[row]) else f"is {v[row]}, not a finite number"
        raise GreenlocError(f"{table.where(row)}: column {col} {what}")
    return v


def text_column(table: Table, col: str) -> NDArray[np.str_]:
    """Column ``col`` as stripped text, ``""`` for an empty cell (or a missing column)."""
    if col not in table.frame:
        return np.full(len(table.frame), "", dtype=str)
    values = table.frame[col].fillna("").str.strip()
    return np.asarray(values.to_numpy(dtype=str), dtype=str)


class Located(Protocol):
    """Rows that know where they come from (a :class:`Table`, an ``Origin``)."""

    @property
    def lines(self) -> IntArray:
        """The line of each row in its file."""
        ...

    def where(self, row: int) -> str:
        """``file, line N`` of row ``row``."""
        ...


def check_non_decreasing(rows: Located, v: FloatArray, col: str) -> None:
    """Refuse a column of times that goes backwards, naming the file and line."""
    back = np.flatnonzero(np.diff(v) < 0)
    if back.size:
        row = int(back[0]) + 1
        raise GreenlocError(
            f"{rows.where(row)}: timestamps go backwards: {col} = {v[row]} after {v[row - 1]} "
            f"(line {int(rows.lines[row - 1])}); {col} must be non-decreasing")
