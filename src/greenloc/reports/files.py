"""Saving figures: every file atomically, through :mod:`greenloc.atomic`.

A reader sees either the old file or the complete new one, never a half-written
file (tables and reports are written with :func:`greenloc.atomic.write_csv` and
:func:`greenloc.atomic.write_text`).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class FigureJob:
    """A figure to draw and save: ``make(*args, **kwargs)`` saved as ``stem.<format>``
    for each format (:func:`save_figure`). ``make`` is a module-level builder (of
    :mod:`greenloc.reports.figures`), so that a worker process can run the job."""

    make: Callable[..., Figure]
    args: tuple[Any, ...]
    stem: Path
    formats: tuple[str, ...] = ("png", "pdf")
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self) -> list[Path]:
        return save_figure(self.make(*self.args, **self.kwargs), self.stem, self.formats)


def save_figures(jobs: Sequence[FigureJob], workers: int = 1) -> list[list[Path]]:
    """Draw and save every job's figure; return each job's paths, in the jobs' order.

    With ``workers`` > 1, that many worker processes draw them (a figure is drawn from
    its job alone, so its files are those drawn here, byte for byte); a report of many
    figures takes a fraction of the time on several cores.
    """
    n = min(int(workers), len(jobs))
    if n <= 1:
        return [job() for job in jobs]
    paths: dict[int, list[Path]] = {}
    with ProcessPoolExecutor(max_workers=n, mp_context=get_context("spawn"),
                             initializer=_ignore_sigint) as pool:
        pending: dict[Future[list[Path]], int] = {}
        for index, job in enumerate(jobs):
            # a bounded number in flight: each job holds its records, pickled until run
            while len(pending) >= 2 * n:
                _collect(pending, paths)
            pending[pool.submit(_save, job)] = index
        while pending:
            _collect(pending, paths)
    return [paths[i] for i in range(len(jobs))]


def _collect(pending: dict[Future[list[Path]], int], paths: dict[int, list[Path]]) -> None:
    """Wait for a job in flight to end and keep its paths."""
    done, _ = wait(pending, return_when=FIRST_COMPLETED)
    for future in done:
        paths[pending.pop(future)] = future.result()


def _save(job: FigureJob) -> list[Path]:
    return job()


def _ignore_sigint() -> None:
    """A drawing worker leaves Ctrl-C to the main process (no traceback of its own)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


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
