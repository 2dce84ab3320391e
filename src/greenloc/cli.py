"""The ``greenloc`` command line: parses, calls, prints."""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import gc
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import click

from greenloc import __version__
from greenloc.atomic import check_not_an_input, check_output_dir
from greenloc.controller import KEY_ALIASES, ControllerTable
from greenloc.datasets import ENV_VAR
from greenloc.errors import GreenlocError
from greenloc.experiments.config import (
    AuditOptions,
    ExecutionOptions,
    SimulationConfig,
    ValidationConfig,
    build_config,
    read_section,
)
from greenloc.live.options import BROKER_KEYS, ReplayOptions, ServeOptions
from greenloc.localiser.bootstrap import BootstrapRule
from greenloc.settings import OneOf, default_text, flat_keys, flat_values, read


class _OneLineError(click.ClickException):
    """An error shown as one line, ``greenloc: error: ...``, with exit code 2."""

    exit_code = 2

    def show(self, file: Any = None) -> None:
        click.echo(f"greenloc: error: {self.format_message()}", file=file, err=file is None)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _usage_error(exc: click.UsageError, ctx: click.Context | None) -> _OneLineError:
    """Click's usage error (unknown option, missing or bad value) as one line, with
    the help command of its context (else of ``ctx``)."""
    where = exc.ctx or ctx
    hint = f" (see '{where.command_path} --help')" if where is not None else ""
    return _OneLineError(_one_line(exc.format_message()) + hint)


class _Group(click.Group):
    """Every error as one line ``greenloc: error: ...`` and exit code 2: bad input
    (:class:`GreenlocError`), file-system refusals and Click's usage errors; help
    and version output are unchanged."""

    def make_context(self, info_name: str | None, args: list[str],
                     parent: click.Context | None = None, **extra: Any) -> click.Context:
        try:
            return super().make_context(info_name, args, parent, **extra)
        except click.exceptions.NoArgsIsHelpError:
            raise
        except click.UsageError as exc:
            raise _usage_error(exc, parent) from None

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except click.exceptions.NoArgsIsHelpError:
            raise
        except click.UsageError as exc:
            raise _usage_error(exc, ctx) from None
        except GreenlocError as exc:
            raise _OneLineError(_one_line(str(exc))) from None
        except OSError as exc:
            if exc.errno == errno.EPIPE:
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            raise _OneLineError(f"{where}{exc.strerror or exc}") from None
        except KeyboardInterrupt:
            command = ctx.invoked_subcommand or ""
            if command in _RESUMABLE:
                text = "finished tasks are saved, run the same command again to resume"
            else:
                text = (f"{command or 'the command'} saves nothing before it finishes (it does "
                        "not resume): run the same command again to start over")
            click.echo(f"greenloc: interrupted; {text}", err=True)
            # the interpreter's teardown then collects no garbage: a second or more
            # on a loaded machine, after numba and pandas, that a Ctrl-C should not wait
            gc.freeze()
            sys.exit(130)


_RESUMABLE = ("simulate", "validate", "reproduce", "serve")
"""Commands that keep their finished work and resume it when run again."""


class _PathType(click.Path):
    """A path option or argument; an empty path (which would mean the current
    folder), one with a NUL character or a loop of symbolic links is refused."""

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        if isinstance(value, str) and (not value.strip() or "\0" in value):
            self.fail("an empty path (or one with a NUL character) is not a path", param, ctx)
        try:
            os.stat(value)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                self.fail(f"{value}: a loop of symbolic links (a link that leads back to "
                          "itself); give the folder or file itself", param, ctx)
        return super().convert(value, param, ctx)


_PATH = _PathType(path_type=Path)


def _distinct(option: str, values: Sequence[Any]) -> None:
    twice = sorted({str(v) for v in values if list(values).count(v) > 1})
    if twice:
        raise GreenlocError(f"{option} gives {', '.join(twice)} more than once; give each once")


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="greenloc")
def main() -> None:
    """Energy-aware adaptive indoor localisation (HMM + reinforcement-learning controller)."""
    warnings.showwarning = _show_warning
    _quiet_resource_tracker()


_TRACKER_WARNINGS = "ignore::UserWarning:multiprocessing.resource_tracker"


def _quiet_resource_tracker() -> None:
    """A study stopped at once (a second Ctrl-C) leaves its pool's semaphores to
    multiprocessing's resource tracker, which removes them and warns about each, in
    Python's words, after greenloc's one line: those warnings are not shown. The tracker
    takes this interpreter's warning options when it starts."""
    warnings.filterwarnings("ignore", category=UserWarning,
                            module="multiprocessing.resource_tracker")
    if _TRACKER_WARNINGS not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_WARNINGS)


_python_showwarning = warnings.showwarning


def _show_warning(message: Warning | str, category: type[Warning], filename: str,
                  lineno: int, file: Any = None, line: str | None = None) -> None:
    """greenloc's own warnings as one line ``greenloc: warning: ...`` on stderr; any
    other as Python shows it."""
    if category.__module__.startswith("greenloc."):
        click.echo(f"greenloc: warning: {_one_line(str(message))}", err=True)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


def _execution_options(fn: Any) -> Any:
    fn = _options_of(ExecutionOptions, ("workers",))(fn)
    fn = click.option("--dask-scheduler", "dask_scheduler", default=None, metavar="ADDRESS",
                      help="Run the tasks on an existing Dask cluster (e.g. tcp://host:8786).")(fn)
    fn = click.option("--no-progress", is_flag=True, help="Hide the progress bar.")(fn)
    return fn


def _check_execution(workers: int | None, dask_scheduler: str | None) -> None:
    """The execution options checked before anything is written (the Dask cluster
    reached once: a study's folder is not begun for a cluster that cannot run it)."""
    from greenloc.experiments.runner import check_scheduler

    build_config(ExecutionOptions, None, {"workers": workers})
    if dask_scheduler is not None:
        if workers is not None:
            raise GreenlocError("--workers sets the local worker processes; with "
                                "--dask-scheduler the cluster's workers run the tasks: give "
                                "one of the two")
        check_scheduler(dask_scheduler)


def _help(doc: str, default: Any) -> str:
    """An option's help: its key's doc, then its default as the docs show it (none for
    an optional key that is off by default: its doc says what that means)."""
    if default is None:
        return f"{doc[:1].upper()}{doc[1:]}."
    if isinstance(default, tuple):
        shown = ",".join(map(str, default)) or "none"
    else:
        shown = default_text(default)
    return f"{doc[:1].upper()}{doc[1:]} (default {shown})."


def _defaults(cls: type) -> dict[str, Any]:
    """The defaults of a settings model's keys, by key (a required key has none)."""
    fields = cls.__pydantic_fields__  # type: ignore[attr-defined]
    if not any(info.is_required() for info in fields.values()):
        return flat_values(cls())
    return {name: info.default for name, info in fields.items() if not info.is_required()}


def _joined(ctx: click.Context, param: click.Parameter, values: tuple[str, ...]
            ) -> str | None:
    """A repeatable option's values as one comma-separated text (None: not given)."""
    return ",".join(values) if values else None


def _options_of(cls: type, names: Sequence[str], *, options: Mapping[str, str] | None = None,
                context: str = "", metavars: Mapping[str, str] | None = None,
                choices: Sequence[str] = (), shown_defaults: bool = True
                ) -> Callable[[Any], Any]:
    """The click options of the keys ``names`` of a settings model, made from their
    keys (type, range, doc) and defaults: ``--name`` for ``name`` (and ``--old`` for an
    old name of :data:`KEY_ALIASES`), a comma-separated list for a list, a path for a
    path, a flag for a flag (``--no-name`` for one on by default, which turns it off), a
    repeatable option (its values joined by commas) for a key whose rule says
    ``multiple``, a required option for a key without a default; the help gives the
    range of a rule that says ``in_help``. ``options`` names a key's option otherwise
    (serve's ``bootstrap_windows`` is the rule's ``min_windows``); ``context`` begins
    each help; ``metavars`` (else the rule's ``metavar``) names a value in the help;
    the keys of ``choices`` (:class:`~greenloc.settings.OneOf` names) are click's
    choices, refused by click; without ``shown_defaults`` the help shows no default
    (an option that turns a feature on). Every option not required defaults to None
    (not given)."""
    keys, defaults = flat_keys(cls), _defaults(cls)
    old = {new: name for name, new in KEY_ALIASES.items()}

    def add(fn: Any) -> Any:
        for name in reversed(names):
            key = keys[name]
            param = (options or {}).get(name, name)
            flags = [f"--{n.replace('_', '-')}" for n in (param, old.get(name)) if n]
            required = name not in defaults and not key.optional
            default = defaults.get(name) if shown_defaults else None
            doc = key.doc
            if getattr(key.range, "in_help", False):
                doc = f"{doc}, {key.range.requirement(key.kind is int)}"
            text = _help(context + doc, default)
            if key.kind is bool and defaults.get(name) is True:
                flags = [f"--no-{param.replace('_', '-')}"]
                doc = f"do not {key.doc}"
                fn = click.option(*flags, param, is_flag=True, flag_value=False, default=None,
                                  help=_help(context + doc, None))(fn)
                continue
            if key.kind is bool:
                fn = click.option(*flags, param, is_flag=True, default=None, help=text)(fn)
                continue
            kind: Any = str if key.many else key.kind
            if name in choices:
                assert isinstance(key.range, OneOf), name
                kind = click.Choice(key.range.choices)
            elif key.kind is Path:
                kind = click.Path(path_type=Path)
            metavar = (metavars or {}).get(name, getattr(key.range, "metavar", None))
            extra: dict[str, Any] = {"multiple": True, "callback": _joined} \
                if getattr(key.range, "multiple", False) else {}
            if required:
                extra["required"] = True
            else:
                extra["default"] = None
            fn = click.option(*flags, param, type=kind, metavar=metavar, help=text,
                              **extra)(fn)
        return fn
    return add


_BOOTSTRAP_OPTIONS = {"min_windows": "bootstrap_windows", "max_seconds": "bootstrap_seconds"}
"""The bootstrap rule's keys as options of serve and run (``--bootstrap-seconds``)."""
_CONTROLLER_KEYS = ("policies", "seed", "agent", "alpha", "gamma", "epsilon", "tau",
                    "oracle_weight", "label_mode", "method")
"""The controller's options, shared by simulate and validate (ControllerConfig)."""
_simulation_options = _options_of(SimulationConfig, (
    "aps", "cells", "coverage", "layouts", "plays", "steps", *_CONTROLLER_KEYS, "snr_db",
    "calibration_draws", "sensitivity_dbm", "missing"))


def _simulation_config(file_values: dict[str, Any] | None, config_file: Path | None,
                       options: dict[str, Any]) -> SimulationConfig:
    """Defaults, then the config file (top level or its [simulation] table), then options."""
    overrides = {k: options.get(k) for k in flat_keys(SimulationConfig) if k in options}
    config: SimulationConfig = build_config(SimulationConfig, file_values, overrides,
                                            config_file)
    return config


@contextlib.contextmanager
def _simulation_then_report(out: Path, config: SimulationConfig, workers: int | None,
                            dask_scheduler: str | None,
                            progress: bool) -> Iterator[Callable[[], Path]]:
    """The simulation study's records, then its report written meanwhile by a process
    of its own while the caller runs the next study (one core is idle otherwise: the
    report is one process's work); the report's path once written. One local worker:
    the report is written here first, as the study alone writes it."""
    from greenloc.experiments.runner import default_workers, in_background
    from greenloc.experiments.simulation import run_simulation, write_study_report

    if dask_scheduler is None and (workers or default_workers()) <= 1:
        report = _run_simulation(out, config, workers, dask_scheduler, progress)
        yield lambda: report
        return
    start = time.perf_counter()
    records = run_simulation(config, out, workers=workers, dask_scheduler=dask_scheduler,
                             progress=progress)
    click.echo(f"simulation: {len(records)} plays in {time.perf_counter() - start:.1f} s -> "
               f"{out / 'records.parquet'}; its report is written meanwhile")
    del records
    with in_background(write_study_report, out, config) as written:
        yield written.result
    click.echo(f"simulation report: {written.result()}")


def _run_simulation(out: Path, config: SimulationConfig, workers: int | None,
                    dask_scheduler: str | None, progress: bool) -> Path:
    from greenloc.experiments.simulation import run_simulation_study

    start = time.perf_counter()
    records, report = run_simulation_study(config, out, workers=workers,
                                           dask_scheduler=dask_scheduler, progress=progress)
    click.echo(f"simulation: {len(records)} plays in {time.perf_counter() - start:.1f} s -> "
               f"{out / 'records.parquet'}, {report}")
    return report


@main.command()
@click.option("--out", type=_PATH, required=True,
              help="Output folder (created; rerun to resume).")
@click.option("--config", "config_file", type=_PATH, default=None,
              help="TOML file with the same keys as the options.")
@_simulation_options
@_execution_options
def simulate(out: Path, config_file: Path | None, workers: int | None,
             dask_scheduler: str | None, no_progress: bool, **options: Any) -> None:
    """Run the simulation study (paper section 4): records, summary, figures, report."""
    config = _simulation_config(read_section(config_file, "simulation", required=True),
                                config_file, options)
    _check_execution(workers, dask_scheduler)
    check_output_dir(out)
    _run_simulation(out, config, workers, dask_scheduler, not no_progress)


@main.command()
@click.option("--out", type=_PATH, default=Path("greenloc-results"),
              show_default=True, help="Output folder.")
@click.option("--config", "config_file", type=_PATH, default=None,
              help="TOML file with a [simulation] and/or a [validation] table.")
@click.option("--sphere", type=_PATH, default=None,
              help=f"SPHERE data folder (default: ${ENV_VAR}; without either the SPHERE "
                   "study is skipped).")
@_execution_options
def reproduce(out: Path, config_file: Path | None, sphere: Path | None, workers: int | None,
              dask_scheduler: str | None, no_progress: bool) -> None:
    """Reproduce the paper's studies on their defaults into one folder.

    The simulation study goes to OUT/simulation; with SPHERE data (--sphere or
    $GREENLOC_SPHERE) the validation's scenarios A, B and L (leave one recording
    out, its runs rounded up to a multiple of the recordings) go to OUT/sphere.
    """
    config = _simulation_config(read_section(config_file, "simulation"), config_file, {})
    root = _sphere_or_none(sphere)
    base = _validation_config(read_section(config_file, "validation"), config_file, {})
    _check_execution(workers, dask_scheduler)
    check_output_dir(out)
    if root is not None:
        check_not_an_input(out, [("SPHERE data folder", root)])
    from greenloc.experiments.validation import (
        LEAVE_ONE_OUT,
        SEQUENTIAL,
        balanced_config,
        check_config_on_data,
        load_study,
        scenario_config,
    )
    from greenloc.reports.index import write_index_report

    configs = [scenario_config(name, base) for name in ("A", "B")]
    # the SPHERE study is loaded and checked before the simulation writes anything
    loaded = None if root is None else load_study(root, configs)
    if loaded is not None:
        for name in (LEAVE_ONE_OUT, SEQUENTIAL):
            configs.append(balanced_config(name, base, len(loaded.data.sequences)))
            check_config_on_data(loaded.data, configs[-1])
    sim_title = "Simulation study (paper section 4, Figs 2-10)"
    if root is None or loaded is None:
        sim_report = _run_simulation(out / "simulation", config, workers, dask_scheduler,
                                     not no_progress)
        skip = (f"No SPHERE data found: pass --sphere PATH or set {ENV_VAR}=PATH to include "
                "the validation on real data.")
        click.echo(f"sphere: skipped. {skip}")
        studies = [(sim_title, sim_report, ""), ("SPHERE validation (paper section 5)", None,
                                                 skip)]
    else:
        with _simulation_then_report(out / "simulation", config, workers, dask_scheduler,
                                     not no_progress) as sim_written:
            sphere_report = _run_validation_study(root, out / "sphere", configs, workers,
                                                  dask_scheduler, not no_progress, loaded,
                                                  compare_methods=("paper",))
        studies = [(sim_title, sim_written(), ""), (
            "SPHERE validation (paper section 5, Tables 1-2, Figs 14-19), scenarios A and B, "
            "L, leave one recording out, and S, recordings streamed in sequence", sphere_report,
            _balanced_note(configs[-2].runs, configs[-1].runs, len(loaded.data.sequences)))]
    click.echo(f"report: {write_index_report(out, studies)}")


def _balanced_note(runs_l: int, runs_s: int, n_recordings: int) -> str:
    times = runs_l // n_recordings
    return (f"Scenario L: {runs_l} runs, each of the {n_recordings} recordings the test stream "
            + ("once." if times == 1 else f"{times} times.")
            + f" Scenario S: {runs_s} runs, chains of two and three recordings, each recording "
            f"in each place of a chain {runs_s // n_recordings} times.")


# ----------------------------------------------------------------------------- SPHERE


def _sphere_or_none(path: Path | None) -> Path | None:
    from greenloc.datasets import sphere_root

    if path is None and not os.environ.get(ENV_VAR):
        return None
    return sphere_root(path)


def _validation_config(file_values: dict[str, Any] | None, config_file: Path | None,
                       options: dict[str, Any]) -> ValidationConfig:
    """Defaults, then the config file, then options; then the scenario's sequences
    unless the file or the options chose them."""
    from greenloc.experiments.validation import apply_scenario

    overrides = {k: options.get(k) for k in flat_keys(ValidationConfig) if k in options}
    config: ValidationConfig = build_config(ValidationConfig, file_values, overrides,
                                            config_file)
    given = set((file_values or {}).keys()) | {k for k, v in overrides.items() if v is not None}
    return apply_scenario(config,
                          keep_sequences=bool(given & {"train_sequences", "test_sequences"}))


def _run_validation_study(root: Path, out: Path, configs: list[ValidationConfig],
                          workers: int | None, dask_scheduler: str | None,
                          progress: bool, loaded: Any = None,
                          compare_methods: tuple[str, ...] = ()) -> Path:
    from greenloc.experiments.validation import run_validation_study

    start = time.perf_counter()
    records, report = run_validation_study(root, out, configs, workers=workers,
                                           dask_scheduler=dask_scheduler, progress=progress,
                                           log=click.echo, loaded=loaded,
                                           compare_methods=compare_methods)
    click.echo(f"validation: {len(records)} plays in {time.perf_counter() - start:.1f} s -> "
               f"{out / 'records.parquet'}, {report}")
    return report


_validation_options = _options_of(ValidationConfig, (
    "scenario", "runs", "train_count", "train_sequences", "test_sequences", "play_seconds",
    "window_seconds", *_CONTROLLER_KEYS, "min_mass", "emission_pseudocounts", "weak_model",
    "weak_hit_prob", "trust_cameras"))


@main.command()
@click.option("--sphere", type=_PATH, default=None,
              help=f"SPHERE data folder (default: ${ENV_VAR}).")
@click.option("--out", type=_PATH, required=True,
              help="Output folder (created; rerun to resume).")
@click.option("--config", "config_file", type=_PATH, default=None,
              help="TOML file with the same keys as the options (a [validation] table or "
                   "the top level).")
@_validation_options
@_execution_options
def validate(sphere: Path | None, out: Path, config_file: Path | None, workers: int | None,
             dask_scheduler: str | None, no_progress: bool, **options: Any) -> None:
    """Validate on the SPHERE data (paper section 5): records, Tables 1-2, figures, report."""
    from greenloc.datasets import sphere_root
    from greenloc.experiments.validation import BALANCED, load_balanced_study

    if options.get("train_count") is not None and options.get("train_sequences"):
        raise GreenlocError("pass either --train-count or --train-sequences, not both")
    file_values = read_section(config_file, "validation", required=True)
    config = _validation_config(file_values, config_file, options)
    _check_execution(workers, dask_scheduler)
    check_output_dir(out)
    root = sphere_root(sphere)
    check_not_an_input(out, [("SPHERE data folder", root)])
    loaded = None
    runs_chosen = options.get("runs") is not None or "runs" in (file_values or {})
    if config.scenario in BALANCED and not runs_chosen:
        # each recording the test stream (or in each place) equally often: the default
        # runs rounded up
        config, loaded = load_balanced_study(root, config)
    _run_validation_study(root, out, [config], workers, dask_scheduler, not no_progress,
                          loaded)


_method_options = _options_of(ControllerTable, ("seed", "oracle_weight", "label_mode",
                                                "method"))
"""Method options of fit and run; every other setting is in the deployment's [controller]."""


def _method_overrides(options: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in options.items() if v is not None}


@main.command()
@click.option("--deployment", "deployment_file", type=_PATH,
              required=True, help="The deployment.toml (see docs/format.md).")
@click.option("--train", "train_dirs", type=_PATH, multiple=True,
              required=True, help="A recording folder to fit on (repeatable): from its "
                                  "labels.csv where it has one, else from its oracles and "
                                  "corrections.csv.")
@click.option("--out", type=_PATH, required=True,
              help="The model folder to write.")
@_method_options
def fit(deployment_file: Path, train_dirs: tuple[Path, ...], out: Path,
        **options: Any) -> None:
    """Fit the initial model of a deployment on recordings, labelled or not.

    A recording with labels.csv is fitted from its labels; one without, from the
    oracles' evidence (the cameras pin their windows, the motion sensors weigh
    theirs, the user's corrections.csv pins its windows). Writes
    OUT/localiser.npz (the localiser's state file), OUT/weak_table.npy and
    OUT/model.toml (with where each location's statistics came from);
    `greenloc run --model OUT` and `greenloc serve --model OUT` start from it.
    """
    from greenloc.localiser.fitting import WEAK_MIN_RELIABILITY
    from greenloc.offline.fit import fit_command

    check_output_dir(out)
    check_not_an_input(out, [("training recording (--train)", p) for p in train_dirs],
                       [("deployment's folder", _folder_of(deployment_file))])
    result = fit_command(deployment_file, train_dirs, out, _method_overrides(options))
    if result.labelled:
        counts = ", ".join(f"{name} {n}" for name, n in result.windows_per_location.items())
        evidence, what = "labelled window", "labelled windows with RSS per location"
    else:
        counts = ", ".join(f"{name} {round(e.windows)} ({e.source})"
                           for name, e in result.evidence.items())
        evidence = "labelled or oracle window"
        what = "windows with RSS per location, from labels, oracles or the prior"
    if result.unseen:
        click.echo(f"greenloc: warning: no {evidence} with RSS for location(s) "
                   f"{', '.join(result.unseen)}: the model knows them only by the "
                   f"{result.prior} prior ({what}: {counts})", err=True)
    if result.labelled:
        click.echo(f"fit: model of {len(train_dirs)} recording(s) ({counts} labelled windows "
                   f"with RSS per location) -> {result.folder}")
    else:
        left_out = ", ".join(f"{name} {q:.2f}" for name, q in result.weak_left_out.items())
        click.echo(f"fit: model of {len(train_dirs)} recording(s) ({what}: {counts}; no "
                   f"evidence: {', '.join(result.unseen) or 'none'}; weak reports left out "
                   f"by the audit (reliability < {WEAK_MIN_RELIABILITY:g}): "
                   f"{left_out or 'none'}) -> "
                   f"{result.folder}")


def _folder_of(deployment_file: Path) -> Path:
    """The folder of a deployment (a ``deployment.toml`` or its folder)."""
    return deployment_file if deployment_file.is_dir() else deployment_file.parent



@main.command()
@click.option("--deployment", "deployment_file", type=_PATH,
              required=True, help="The deployment.toml (see docs/format.md).")
@click.option("--train", "train_dirs", type=_PATH, multiple=True,
              help="A recording folder to fit on (repeatable; labelled or not, as for "
                   "greenloc fit); or --model.")
@click.option("--model", "model_dir", type=_PATH, default=None,
              help="A model folder written by greenloc fit; or --train.")
@click.option("--stream", "stream_dirs", type=_PATH, multiple=True,
              required=True, help="A recording folder to localise (repeatable; in time order).")
@click.option("--out", type=_PATH, required=True, help="Output folder.")
@click.option("--policy", default=None,
              help="greedy, epsilon-greedy, softmax, always-on or always-off (default: the "
                   "deployment's [controller] policy, else epsilon-greedy).")
@click.option("--no-progress", is_flag=True, help="Hide the progress bar.")
@_method_options
@_options_of(BootstrapRule, ("min_windows",), options={"min_windows": "bootstrap"},
             metavars={"min_windows": "N"}, shown_defaults=False,
             context="instead of --train or --model: greenloc serve's bootstrap (the "
                     "oracles on, the first model fitted from them, the rest of the stream "
                     "run), N = ")
@_options_of(BootstrapRule, ("max_seconds",), options=_BOOTSTRAP_OPTIONS,
             context="with --bootstrap: ")
def run(deployment_file: Path, train_dirs: tuple[Path, ...], model_dir: Path | None,
        stream_dirs: tuple[Path, ...], out: Path, policy: str | None, no_progress: bool,
        bootstrap: int | None, bootstrap_seconds: float | None, **options: Any) -> None:
    """Run the adaptive localiser over a deployment's recordings.

    Localises each --stream recording window by window while the controller
    decides, play by play, whether to switch the oracles on; a stream
    recording's corrections.csv is learned like a camera's labels (in every
    play, with the oracles on or off). Writes OUT/windows.csv (t, location, probability,
    mode per window), OUT/plays.csv (decisions, energy, errors where labels
    exist), OUT/summary.json and .md (with the corrected windows), and
    OUT/config.toml.
    """
    from greenloc.home.deployment import read_deployment
    from greenloc.live.config import live_config
    from greenloc.offline.run import run_command

    rule = None if bootstrap is None else build_config(BootstrapRule, None, {
        "min_windows": bootstrap, "max_seconds": bootstrap_seconds})
    if bootstrap_seconds is not None and rule is None:
        raise GreenlocError("--bootstrap-seconds goes with --bootstrap N")
    if bool(train_dirs) + (model_dir is not None) + (rule is not None) != 1:
        raise GreenlocError("give one of --train recordings, --model (a folder written by "
                            "greenloc fit) or --bootstrap N, not both")
    check_output_dir(out)
    check_not_an_input(out, [*(("stream recording (--stream)", p) for p in stream_dirs),
                             *(("training recording (--train)", p) for p in train_dirs),
                             *(() if model_dir is None else [("model folder (--model)",
                                                              model_dir)])],
                       [("deployment's folder", _folder_of(deployment_file))])
    # [live] checked as serve checks it; its excluded cameras stay on, as in serve
    excluded = live_config(read_deployment(deployment_file), deployment_file).safety.exclude
    start = time.perf_counter()
    result = run_command(deployment_file, stream_dirs, out, train_dirs=train_dirs,
                         model_dir=model_dir, policy=policy, bootstrap=rule,
                         overrides=_method_overrides(options), progress=not no_progress,
                         always_on=excluded)
    s = result.summary
    click.echo(f"run: {s['windows']} windows in {s['plays']} plays "
               f"({time.perf_counter() - start:.1f} s); oracles on {s['oracle_share']:.0%} of "
               f"the time, {s['energy_j']:.0f} J ({s['saved_vs_always_on_pct']:.1f} % saved "
               f"against always on) -> {out / 'windows.csv'}")
    if "bootstrap" in s:
        b = s["bootstrap"]
        click.echo(f"run: after a bootstrap of {b['plays']} plays with the oracles on "
                   f"({b['oracle_seconds']:.0f} s, {b['energy_j']:.0f} J)")



@main.command()
@click.argument("dst", type=_PATH)
def example(dst: Path) -> None:
    """Copy the example deployment shipped with greenloc into DST.

    DST/deployment.toml (6 locations, 4 APs, a camera, two PIRs) and three
    5-minute recordings: train-1 and train-2 (labelled), stream (to localise).
    """
    from greenloc.home.example import copy_example

    click.echo(f"example: deployment and 3 recordings -> {copy_example(dst)}")


@main.command("convert-sphere")
@click.argument("src", type=_PATH)
@click.argument("dst", type=_PATH)
@click.option("--sequence", "sequences", multiple=True,
              help="A sequence to convert (repeatable; default: all).")
@click.option("--trust-cameras", is_flag=True, default=False,
              help="Write the camera files as they are (no audit remap).")
def convert_sphere(src: Path, dst: Path, sequences: tuple[str, ...],
                   trust_cameras: bool) -> None:
    """Write SPHERE Challenge sequences in greenloc's recording format.

    SRC is a SPHERE data folder (with metadata/), DST the folder to write:
    DST/deployment.toml and one recording folder per sequence.
    """
    from greenloc.datasets import convert_sphere as convert

    _distinct("--sequence", sequences)
    check_output_dir(dst)
    check_not_an_input(dst, [("SPHERE data folder", src)])
    written = convert(src, dst, sequences=sequences or None, audit=not trust_cameras)
    click.echo(f"convert-sphere: {len(written)} sequence(s) -> {dst}")


@main.command("sphere-audit")
@click.argument("path", type=_PATH, required=False)
@_options_of(AuditOptions, ("window_seconds", "min_windows", "min_share"))
def sphere_audit(path: Path | None, window_seconds: float | None, min_windows: int | None,
                 min_share: float | None) -> None:
    """Audit each camera of every labelled SPHERE sequence against the room labels.

    PATH is the data folder (default: $GREENLOC_SPHERE). Prints, per sequence and
    camera, the agreement with the labels and the remap that it implies.
    """
    from greenloc.datasets import format_audit, load_sphere, sphere_root

    audit: AuditOptions = build_config(AuditOptions, None, {
        "window_seconds": window_seconds, "min_windows": min_windows, "min_share": min_share})
    root = sphere_root(path)
    recs = load_sphere(root, window_s=audit.window_seconds, audit_cameras=True,
                       min_audit_windows=audit.min_windows, min_audit_share=audit.min_share)
    audits = [r.camera_audit for r in recs if r.is_labelled and r.camera_audit is not None]
    if not audits:
        raise GreenlocError(f"{root}: no labelled sequence to audit")
    click.echo(format_audit(audits), nl=False)
    remaps = [a for a in audits if a.status == "remap"]
    click.echo(f"{len(remaps)} of {len(audits)} labelled sequences need a camera remap"
               + (": " + ", ".join(a.sequence for a in remaps) if remaps else "")
               + "; the loader applies them unless --trust-cameras.")


# ----------------------------------------------------------------------------- live


_BROKER = tuple(BROKER_KEYS)
"""The broker's options, the same keys in serve and replay."""


@main.command()
@_options_of(ServeOptions, ("deployment", "model", "state", "clock", "devices"),
             options={"devices": "device"}, choices=("clock",))
@_options_of(BootstrapRule, ("min_windows", "max_seconds"), options=_BOOTSTRAP_OPTIONS,
             context="without --model: ")
@click.option("--forget", "forget_devices", multiple=True, metavar="DEVICE|PATTERN",
              help="Instead of serving: remove the broker's retained topics (discovery, "
                   "location, play, stats, presence) of the devices matched (repeatable, "
                   "fnmatch patterns) that the stopped --state folder does not serve, then "
                   "exit; the user must be able to read those topics.")
@_options_of(ServeOptions, _BROKER)
def serve(bootstrap_windows: int | None, bootstrap_seconds: float | None,
          forget_devices: tuple[str, ...], device: str | None, **given: Any) -> None:
    """Localise live on an MQTT broker (ESPresense RSS, Frigate events, PIR states).

    Publishes <base>/<device>/location every window (with Home Assistant
    discovery), switches each oracle as its deployment's actuator says (Frigate's
    detect/set by default, a Frigate camera, a plug), counts a switch once its state
    topic confirms it, and logs a row per play in STATE/devices/<device>/plays.csv.
    Without --model it first keeps the oracles on and fits the first model from them
    (the bootstrap). Stops on SIGTERM or Ctrl-C; a restart resumes from STATE. See
    docs/live.md.
    """
    from greenloc.hmm.kernel_cache import KernelCacheWarning
    from greenloc.live import serve as run_service
    from greenloc.live.console import log_to_console

    # the start-up log says where the kernels are cached (the state folder at the latest)
    warnings.filterwarnings("ignore", category=KernelCacheWarning)

    if forget_devices:
        from greenloc.live.forget import forget
        from greenloc.live.mqtt import read_credentials

        state_dir = given["state"]
        result = forget(given["deployment"], state_dir, forget_devices, given["broker"],
                        read_credentials(given["username"], given["password_file"],
                                         bool(given["insecure"])), given["ca_file"],
                        click.echo)
        click.echo(f"serve --forget: {len(result['removed'])} device(s) removed, "
                   f"{len(result['kept'])} kept (served by {state_dir})")
        return

    if given["model"] is not None and (bootstrap_windows, bootstrap_seconds) != (None, None):
        raise GreenlocError("--bootstrap-windows and --bootstrap-seconds are for a service "
                            "without --model (it bootstraps its model)")
    given_rule = {"min_windows": bootstrap_windows, "max_seconds": bootstrap_seconds}
    rule, _ = read(BootstrapRule, [  # a refusal names its option, not the rule's field
        ({key: value}, f"--{_BOOTSTRAP_OPTIONS[key].replace('_', '-')}")
        for key, value in given_rule.items() if value is not None])
    options = dataclasses.replace(
        build_config(ServeOptions, None, {**given, "devices": device}), bootstrap=rule,
        prepare=_kernel_cache_in)
    log_to_console("greenloc serve", timestamps=True)
    summary = run_service(options)
    plays = ", ".join(f"{d}: {n}" for d, n in summary["devices"].items()) or "none"
    click.echo(f"serve: stopped; plays per device: {plays}; accepted {summary['accepted']}, "
               f"dropped {summary['dropped']}")


KERNEL_CACHE_DIR = "numba-cache"
"""The folder of serve's state folder that holds numba's cache when numba has none."""


def _kernel_cache_in(state: Path) -> str:
    """Cache the compiled kernels in ``state``/numba-cache when numba found no folder for
    them (NUMBA_CACHE_DIR, the package's __pycache__, the user's cache); where they are
    cached, for the log."""
    from greenloc.hmm import kernel_cache

    kernel_cache.use_folder(state / KERNEL_CACHE_DIR)
    return kernel_cache.describe()


@main.command()
@_options_of(ReplayOptions, ("recording", "deployment", "device", "speed", "sync",
                             "sync_timeout", "answer"))
@_options_of(ReplayOptions, _BROKER)
def replay(**given: Any) -> None:
    """Publish a recording as ESPresense, Frigate and PIR messages with timestamps.

    Honours the switches' commands it receives (a camera that is off sends no
    events) and answers them on their state topics, as Frigate or a plug would.
    Into `greenloc serve --clock payload` it gives the decisions of a batch run
    over the recording, at any speed.
    """
    from greenloc.live import replay_recording
    from greenloc.live.console import log_to_console

    options = build_config(ReplayOptions, None, given)
    log_to_console("replay", timestamps=False)
    replay_recording(options)
