"""Atomic writing and figure saving of greenloc.reports."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
from matplotlib.figure import Figure

from greenloc.atomic import TEMP_SUFFIX, atomic_open, write_bytes, write_csv, write_text
from greenloc.errors import GreenlocError
from greenloc.reports.files import (
    FigureDrawing,
    FigureJob,
    figure_stem,
    save_figure,
    save_figures,
    slug,
)


def _temps(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(TEMP_SUFFIX)]


def test_write_text_and_bytes(tmp_path: Path) -> None:
    path = write_text(tmp_path / "sub" / "a.md", "héllo\n")
    assert path.read_text(encoding="utf-8") == "héllo\n"
    write_text(path, "second")
    assert path.read_text(encoding="utf-8") == "second"
    write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert _temps(tmp_path) == []


def test_failed_writer_leaves_old_file_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "report.md"
    write_text(target, "old content")
    with pytest.raises(RuntimeError, match="boom"), atomic_open(target) as fh:
        fh.write("partial new content")
        raise RuntimeError("boom")
    assert target.read_text(encoding="utf-8") == "old content"
    assert _temps(tmp_path) == []


def test_failed_writer_creates_nothing(tmp_path: Path) -> None:
    target = tmp_path / "table.csv"

    class Exploding(pd.DataFrame):
        def to_csv(self, *args: object, **kwargs: object) -> None:  # type: ignore[override]
            args[0].write("a,b\n1,")  # type: ignore[attr-defined]
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_csv(target, Exploding({"a": [1]}))
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_write_csv_roundtrip(tmp_path: Path) -> None:
    frame = pd.DataFrame({"x": [1, 2], "y": [0.5, float("nan")]})
    write_csv(tmp_path / "t.csv", frame)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "t.csv"), frame)


def test_save_figure(tmp_path: Path) -> None:
    fig = Figure(figsize=(2, 1.5))
    fig.add_subplot().plot([0, 1], [1, 0])
    paths = save_figure(fig, tmp_path / "figures" / "fig99_test")
    assert [p.name for p in paths] == ["fig99_test.png", "fig99_test.pdf"]
    assert paths[0].read_bytes()[:4] == b"\x89PNG"
    assert paths[1].read_bytes()[:4] == b"%PDF"
    assert _temps(tmp_path) == []


def test_bad_mode(tmp_path: Path) -> None:
    with pytest.raises(GreenlocError), atomic_open(tmp_path / "x", "a"):
        pass


def test_figure_stems() -> None:
    assert figure_stem("error_vs_coverage", "epsilon-greedy") == \
        "fig03_error_vs_coverage_epsilon-greedy"
    assert figure_stem("validation_error", "softmax", "A") == "fig19_error_softmax_A"
    assert figure_stem("dependence", "always-on") == "dependence_always-on"
    assert slug("a b/c_d-e") == "a-b-c_d-e"


def _line_figure(values: list[float], title: str) -> Figure:
    fig = Figure(figsize=(3, 2))
    fig.add_subplot().plot(values)
    fig.suptitle(title)
    return fig


def test_figures_drawn_by_workers_are_those_drawn_here(tmp_path: Path) -> None:
    jobs = [FigureJob(_line_figure, ([1.0, float(i), 2.0], f"figure {i}"),
                      tmp_path / "{}" / f"f{i}", ("png",)) for i in range(3)]
    here = save_figures([replace(j, stem=Path(str(j.stem).format("here"))) for j in jobs])
    there = save_figures([replace(j, stem=Path(str(j.stem).format("there"))) for j in jobs],
                         workers=2)
    assert [[p.name for p in paths] for paths in there] == [["f0.png"], ["f1.png"], ["f2.png"]]
    for mine, theirs in zip(here, there, strict=True):
        assert mine[0].read_bytes() == theirs[0].read_bytes()
    assert save_figures([], workers=2) == []


def _slow_figure(seconds: float) -> Figure:
    time.sleep(seconds)
    return _line_figure([1.0, 2.0], "slow")


def test_figures_drawn_meanwhile_come_back_in_order(tmp_path: Path) -> None:
    with FigureDrawing(2) as drawing:
        first = drawing.start([FigureJob(_line_figure, ([1.0, float(i)], f"a{i}"),
                                         tmp_path / f"a{i}", ("png",)) for i in range(3)])
        second = drawing.start([FigureJob(_line_figure, ([2.0, 1.0], "b"), tmp_path / "b",
                                          ("png",))])
        assert [p.name for [p] in drawing.paths(second)] == ["b.png"]
        assert [p.name for [p] in drawing.paths(first)] == ["a0.png", "a1.png", "a2.png"]
    with FigureDrawing(1) as here:  # one worker: drawn in this process when asked for
        jobs = here.start([FigureJob(_line_figure, ([1.0], "c"), tmp_path / "c", ("png",))])
        assert not (tmp_path / "c.png").exists()
        assert here.paths(jobs) == [[tmp_path / "c.png"]]


def test_an_error_meanwhile_stops_the_drawing_at_once(tmp_path: Path) -> None:
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), FigureDrawing(2) as drawing:
        drawing.start([FigureJob(_slow_figure, (30.0,), tmp_path / f"s{i}", ("png",))
                       for i in range(6)])
        time.sleep(1.0)  # the workers have begun
        processes = list((drawing._pool._processes or {}).values())  # type: ignore[union-attr]
        raise KeyboardInterrupt
    assert time.monotonic() - start < 20.0
    assert processes and all(not p.is_alive() for p in processes)
    assert not list(tmp_path.glob("*.png"))
