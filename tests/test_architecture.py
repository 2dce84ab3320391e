"""The one-way data flow: each package imports only what stands below it, no module
imports itself back through others, and the drivers share the core."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import greenloc

ROOT = Path(greenloc.__file__).parent
BASE = {"errors", "seeding", "atomic", "geometry", "observations", "records", "settings",
        "processes"}
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "seeding": {"errors"},
    "geometry": {"errors"},
    "records": {"errors"},
    "atomic": {"errors"},
    "processes": set(),
    "settings": {"errors"},
    "observations": {"errors", "geometry"},
    "hmm": {"errors"},
    "reestimate": BASE | {"hmm"},
    "agents": {"errors"},
    "sim": BASE | {"hmm"},  # the simulator builds its reference models
    "home": BASE | {"energy"},  # the sensor types are those with power figures
    "datasets": BASE | {"home", "energy"},  # SPHERE, converted into the home's format
    "localiser": BASE | {"hmm", "reestimate", "agents"},
    "controller": BASE | {"hmm", "reestimate", "agents", "localiser"},
    "envs": BASE | {"controller", "localiser", "sim"},
    "experiments": BASE | {"hmm", "reestimate", "agents", "sim", "home", "datasets",
                           "controller", "envs", "localiser", "energy", "reports"},
    "offline": BASE | {"reestimate", "localiser", "controller", "home", "energy", "envs",
                       "experiments"},  # experiments: the scoring and the episode only
    "live": BASE | {"reestimate", "agents", "localiser", "controller", "energy",
                    "home"},
    "reports": {"errors", "atomic", "records", "energy", "processes"},  # energy: the one
    # share-saved rule; processes: stopping the drawing workers
    "energy": {"errors"},
}


def _imports(source: Path) -> list[tuple[str, str | None]]:
    """``(module, name)`` of every greenloc import (``name`` None for ``import x``)."""
    found: list[tuple[str, str | None]] = []
    for node in ast.walk(ast.parse(source.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("greenloc"):
                found += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            found += [(a.name, None) for a in node.names if a.name.startswith("greenloc")]
    return found


def _greenloc_imports(source: Path) -> set[str]:
    return {m.split(".")[1] for m, _ in _imports(source) if "." in m}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for module, item in _imports(path):
            full = f"{module}.{item}"
            deps.add(full if full in modules else module)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_layers_import_only_downwards() -> None:
    for unit, allowed in ALLOWED.items():
        path = ROOT / unit
        files = sorted(path.rglob("*.py")) if path.is_dir() else [ROOT / f"{unit}.py"]
        assert files, unit
        for source in files:
            bad = _greenloc_imports(source) - allowed - {unit}
            assert not bad, f"{source.relative_to(ROOT)} imports greenloc.{sorted(bad)}"


def test_every_package_has_a_layer() -> None:
    units = {p.stem for p in ROOT.glob("*.py")} | {p.name for p in ROOT.iterdir()
                                                   if (p / "__init__.py").is_file()}
    assert units - {"__init__", "__main__", "cli"} <= set(ALLOWED)


def test_every_folder_of_modules_is_a_package() -> None:
    """A folder of modules without __init__.py would be a namespace package, which the
    package finder leaves out of an install (with its data files)."""
    for folder in sorted(p for p in ROOT.rglob("*") if p.is_dir() and any(p.glob("*.py"))):
        assert (folder / "__init__.py").is_file(), folder.relative_to(ROOT)


def test_no_import_cycle() -> None:
    assert _cycles(_import_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_nothing_imports_the_cli() -> None:
    for source in ROOT.rglob("*.py"):
        if source.name not in ("cli.py", "__main__.py"):
            assert "cli" not in _greenloc_imports(source), source


def test_reports_never_use_pyplot() -> None:
    for source in (ROOT / "reports").rglob("*.py"):
        assert "matplotlib.pyplot" not in source.read_text(encoding="utf-8"), source


def test_live_computes_no_emission_and_runs_no_experiment() -> None:
    """The service estimates online with the localiser's OnlineEstimate and steps with
    the controller's sensing_step: it imports nothing of the engine (greenloc.hmm) and has
    no Gaussian density or forward recursion of its own."""
    for source in (ROOT / "live").rglob("*.py"):
        text = source.read_text(encoding="utf-8")
        for module, name in _imports(source):
            assert not module.startswith(("greenloc.experiments", "greenloc.envs")), source
            assert not module.startswith("greenloc.hmm"), (source, module, name)
        for maths in ("math.pi", "np.pi", "transmat_", "means_", "stds_"):
            assert maths not in text, (source, maths)


def test_the_environment_takes_its_source_and_the_registration_its_default() -> None:
    """SensingEnv takes any play source as an argument; only the registration (the default
    of ``gym.make``) knows the simulator."""
    for source in (ROOT / "envs").rglob("*.py"):
        if source.name != "registration.py":
            assert "sim" not in _greenloc_imports(source), source


def test_drivers_share_one_algorithm1_step() -> None:
    """The environment and the live service both step through controller.sensing_step;
    neither rebuilds the reward or the agent."""
    users = [ROOT / "envs" / "sensing.py", *(ROOT / "live").rglob("*.py")]
    stepping = [p for p in users if "sensing_step(" in p.read_text(encoding="utf-8")]
    assert ROOT / "envs" / "sensing.py" in stepping
    assert any(p.is_relative_to(ROOT / "live") for p in stepping)
    for source in users:
        text = source.read_text(encoding="utf-8")
        for copy in ("base_reward(", "make_agent(", "spaces.Discrete("):
            assert copy not in text, (source, copy)


def test_live_learns_only_through_the_step() -> None:
    """The live service computes no update of its own: a play (and the user's
    corrections of it) is learned inside sensing_step, never by the service calling an
    update method or swapping the localiser's model."""
    for source in (ROOT / "live").rglob("*.py"):
        text = source.read_text(encoding="utf-8")
        for module, name in _imports(source):
            assert not (module.startswith("greenloc.reestimate")
                        and name in ("PlayEvidence", "UpdateMethod")), (source, name)
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                owner = node.func.value
                assert not (node.func.attr == "update" and isinstance(owner, ast.Attribute)
                            and owner.attr == "method"), (source, node.lineno)
            if isinstance(node, ast.Assign | ast.AugAssign | ast.AnnAssign):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for target in targets:
                    assert not (isinstance(target, ast.Attribute) and target.attr == "model"
                                and isinstance(target.value, ast.Attribute)
                                and target.value.attr == "localiser"), (source, node.lineno)


def test_fit_and_run_are_not_built_on_the_studies() -> None:
    """greenloc fit and run take from the studies their scoring and their episode, nothing
    of the SPHERE study, the simulation or the studies' configs."""
    for source in (ROOT / "offline").rglob("*.py"):
        for module, _ in _imports(source):
            if module.startswith("greenloc.experiments"):
                assert module in ("greenloc.experiments.evaluation",
                                  "greenloc.experiments.adaptive"), (source, module)
            assert not module.startswith(("greenloc.datasets", "greenloc.sim",
                                          "greenloc.reports")), (source, module)


def test_update_methods_are_built_by_the_registry_only() -> None:
    for source in ROOT.rglob("*.py"):
        if source.parent.name == "reestimate":
            continue
        text = source.read_text(encoding="utf-8")
        for direct in ("PaperUpdate(", "AdaptiveUpdate("):
            assert direct not in text, (source, direct)


def test_import_greenloc_is_light() -> None:
    assert loaded_by("import greenloc", ("pandas", "gymnasium", "matplotlib", "dask",
                                         "greenloc.experiments", "greenloc.envs",
                                         "greenloc.live")) == []


HEAVY = ("pandas", "matplotlib", "gymnasium", "dask", "greenloc.datasets", "greenloc.experiments",
         "greenloc.reports", "greenloc.sim", "greenloc.envs", "greenloc.live", "greenloc.offline")


def loaded_by(code: str, modules: tuple[str, ...] = HEAVY) -> list[str]:
    """The ``modules`` (default :data:`HEAVY`) a fresh interpreter has loaded after
    ``code``."""
    probe = f"import sys\n{code}\nprint(','.join(m for m in {modules!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True)
    return [m for m in out.stdout.strip().split(",") if m]


def test_reading_a_home_loads_no_study() -> None:
    """deployment.toml is read without pandas, the SPHERE loader or any study; a recording
    folder (CSV through pandas) without the SPHERE loader, the studies or the reports."""
    example = ROOT / "home" / "data" / "example"
    deployment = loaded_by("from greenloc.home.deployment import read_deployment\n"
                            f"read_deployment({str(example)!r})")
    assert deployment == []
    recording = loaded_by("from greenloc.home.deployment import read_deployment\n"
                           "from greenloc.home.folder import read_recording\n"
                           f"d = read_deployment({str(example)!r})\n"
                           f"read_recording({str(example / 'stream')!r}, d)")
    assert recording == ["pandas"]
    example = loaded_by("from greenloc.home.example import copy_example")  # greenloc example
    assert set(example) <= {"pandas"}


def test_the_probe_sees_a_study_loaded() -> None:
    assert {"pandas", "greenloc.datasets"} <= set(loaded_by("import greenloc.datasets"))


MAX_CLASS_LINES = 200
"""The most lines a class may span, decorators and docstring included (issue 26)."""
LONG_CLASSES_ALLOWED = frozenset({"greenloc.hmm.model.GaussianHMM"})
"""The estimator, ``GaussianHMM``: its surface is hmmlearn's."""


def _long_classes(text: str, module: str) -> list[tuple[str, int]]:
    """``(module.Class, lines)`` of the classes in ``text`` over :data:`MAX_CLASS_LINES`
    (nested ones too), but those of :data:`LONG_CLASSES_ALLOWED`."""
    found = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef) and node.end_lineno is not None:
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            lines = node.end_lineno - first + 1
            name = f"{module}.{node.name}"
            if lines > MAX_CLASS_LINES and name not in LONG_CLASSES_ALLOWED:
                found.append((name, lines))
    return found


def test_no_class_is_over_200_lines() -> None:
    """Each class does one thing, the live service's too."""
    long = [hit for path in sorted(ROOT.rglob("*.py"))
            for hit in _long_classes(path.read_text(encoding="utf-8"), _module_name(path))]
    assert long == [], f"split these classes by role: {long}"


def test_the_class_length_check_finds_a_long_class() -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_CLASS_LINES - 1))
    assert _long_classes(f"@dataclass\nclass Big:\n{body}", "m") == [("m.Big", 201)]
    assert _long_classes(f"class Fits:\n{body}", "m") == []
    assert _long_classes(f"class GaussianHMM:\n{body}    y = 0\n", "greenloc.hmm.model") == []
    nested = "".join(f"        x{i} = {i}\n" for i in range(MAX_CLASS_LINES))
    assert _long_classes(f"def f():\n    class Inner:\n{nested}", "m") == [("m.Inner", 201)]
