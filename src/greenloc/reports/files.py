"""Saving figures: every file atomically, through :mod:`greenloc.atomic`.

A reader sees either the old file or the complete new one, never a half-written
file (tables and reports are written with :func:`greenloc.atomic.write_csv` and
:func:`greenloc.atomic.write_text`).
"""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.figure import Figure

from greenloc.atomic import atomic_open
from greenloc.reports import paper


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


def slug(text: str) -> str:
    """``text`` with every character but letters, digits, ``-`` and ``_`` made ``-``."""
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text)


def figure_stem(kind: str, policy: str, suffix: str = "") -> str:
    """File stem of a figure: ``figNN_<kind>_<policy>[_<suffix>]`` with the paper's
    figure number NN, or without the number for a policy the paper did not run."""
    number = paper.figure_number(kind, policy)
    short = kind.removeprefix("validation_")
    stem = f"{short}_{slug(policy)}" + (f"_{suffix}" if suffix else "")
    return f"fig{number:02d}_{stem}" if number is not None else stem
