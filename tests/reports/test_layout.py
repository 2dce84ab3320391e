"""The reports package keeps statistics, figures and text apart and no module reaches
into another's private names."""

from __future__ import annotations

import ast
from pathlib import Path

import greenloc.reports

PLOTS = Path(greenloc.reports.__file__).parent
SOURCES = sorted(PLOTS.glob("*.py"))


def _private_uses(tree: ast.AST) -> list[str]:
    """Private names taken from other greenloc modules: imported by name, imported
    from a private module, or read as an attribute of an imported module."""
    found: list[str] = []
    modules: set[str] = set()  # local names bound to greenloc modules
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("greenloc"):
            parts = (node.module or "").split(".")
            found += [node.module or "" for p in parts if p.startswith("_")]
            for alias in node.names:
                if alias.name.startswith("_"):
                    found.append(f"{node.module}.{alias.name}")
                modules.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("greenloc"):
                    found += [alias.name for p in alias.name.split(".") if p.startswith("_")]
                    modules.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and isinstance(node.value, ast.Name) and node.value.id in modules):
            found.append(f"{node.value.id}.{node.attr}")
    return found


def test_the_check_sees_private_imports() -> None:
    bad = ast.parse("from greenloc.reports.stats import _x\n"
                    "from greenloc.reports._hidden import y\n"
                    "from greenloc.reports import stats\n"
                    "z = stats._band\n")
    assert _private_uses(bad) == ["greenloc.reports.stats._x", "greenloc.reports._hidden",
                                  "stats._band"]
    assert _private_uses(ast.parse("from greenloc.reports import stats\nstats.band_from\n")) == []


def test_no_module_imports_a_private_name() -> None:
    assert SOURCES
    for source in SOURCES:
        tree = ast.parse(source.read_text(encoding="utf-8"))
        assert _private_uses(tree) == [], source.name


def _plots_imports(source: Path) -> set[str]:
    tree = ast.parse(source.read_text(encoding="utf-8"))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("greenloc.reports"):
            if node.module == "greenloc.reports":
                found |= {a.name for a in node.names}
            else:
                found.add((node.module or "").split(".")[2])
    return found


def test_statistics_figures_and_text_apart() -> None:
    # columns <- stats <- checks <- the studies' statistics <- positions, text <- figures;
    # files saves; the study modules compose
    numbers = {"paper", "columns", "stats", "checks", "energy_stats"}
    by_study = numbers | {"simulation_stats", "validation_stats"}
    below = {
        "paper": set(),
        "columns": set(),
        "stats": {"paper", "columns"},
        "checks": {"paper", "columns", "stats"},
        "energy_stats": {"columns"},
        "simulation_stats": numbers,
        "validation_stats": numbers,
        "positions": by_study,
        "text": by_study,
        "figures": by_study | {"text"},
        "files": {"paper"},
        "index": set(),
    }
    for unit, allowed in below.items():
        assert _plots_imports(PLOTS / f"{unit}.py") <= allowed, unit
    statistics = ("stats", "checks", "energy_stats", "simulation_stats", "validation_stats")
    for unit in ("columns", *statistics, "positions", "text", "figures"):  # none writes a file
        text = (PLOTS / f"{unit}.py").read_text(encoding="utf-8")
        assert "greenloc.atomic" not in text and "savefig" not in text, unit
    for unit in ("columns", *statistics, "positions", "text"):  # and only figures draw
        assert "matplotlib" not in (PLOTS / f"{unit}.py").read_text(encoding="utf-8"), unit


def test_the_statistics_check_their_records_only_at_their_boundary() -> None:
    """The records are checked by the functions of checks (prepare_*, select_*), called by
    the public statistics; no statistic tells checked records from raw ones by looking
    at their columns."""
    for unit in ("stats", "energy_stats", "simulation_stats", "validation_stats"):
        text = (PLOTS / f"{unit}.py").read_text(encoding="utf-8")
        assert "check_records(" not in text and "check_modes(" not in text, unit
        assert '" in records.columns' not in text, unit
