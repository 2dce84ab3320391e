"""The boundary of the plots package: input checks, Markdown, atomic files.

Records come in as pandas DataFrames and are checked here (:func:`check_records`)
before anything is computed; tables go out as Markdown (:func:`markdown_table`)
and every file is written atomically.

Files are written with :mod:`greenloc.atomic`: a reader sees either the old file
or the complete new one, never a half-written file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from greenloc.atomic import TEMP_SUFFIX, atomic_open, write_bytes, write_csv, write_text, write_with
from greenloc.errors import GreenlocError

__all__ = ["TEMP_SUFFIX", "atomic_open", "check_modes", "check_records", "fmt_mean_std", "fmt_num",
           "markdown_table", "save_figure", "write_bytes", "write_csv", "write_text", "write_with"]

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from matplotlib.figure import Figure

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
