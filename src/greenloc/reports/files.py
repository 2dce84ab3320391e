"""Saving figures: every file atomically, through :mod:`greenloc.atomic`.

A reader sees either the old file or the complete new one, never a half-written
file (tables and reports are written with :func:`greenloc.atomic.write_csv` and
:func:`greenloc.atomic.write_text`).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from greenloc.atomic import atomic_open
from greenloc.processes import stop_pool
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
    with FigureDrawing(workers) as drawing:
        return drawing.paths(drawing.start(jobs))


class FigureDrawing:
    """Figures drawn by ``workers`` worker processes while the caller goes on (writing
    its tables, say); with one worker, each is drawn here when its paths are asked for.

    Use it as a context manager: leaving it waits for the figures started, or, on an
    exception (Ctrl-C), stops the workers at once (the figures not begun are not drawn).
    """

    def __init__(self, workers: int = 1) -> None:
        self._workers = int(workers)
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> FigureDrawing:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if self._pool is None:
            return
        if kind is None:
            self._pool.shutdown(wait=True)
            return
        stop_pool(self._pool)

    def start(self, jobs: Sequence[FigureJob]) -> list[Future[list[Path]] | FigureJob]:
        """Start drawing ``jobs``; pass the result to :meth:`paths`.

        All are handed to the workers at once: the executor pickles a job only as a
        worker is about to take it, so the jobs waiting cost no memory of their own.
        """
        if self._workers <= 1 or not jobs:
            return list(jobs)
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self._workers,
                                             mp_context=get_context("spawn"),
                                             initializer=_ignore_sigint)
        return [self._pool.submit(_save, job) for job in jobs]

    @staticmethod
    def paths(started: Sequence[Future[list[Path]] | FigureJob]) -> list[list[Path]]:
        """Each started job's paths, in their order, once drawn (here, for a job that
        no worker draws)."""
        return [item.result() if isinstance(item, Future) else item() for item in started]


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
