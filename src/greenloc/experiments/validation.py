"""The SPHERE validation (paper section 5) as resumable tasks, one per run.

A run draws its training sequences (unless they are given) and a random order of
its test sequences from the study seed and the run number; it fits the Control
HMM on the training labels, cuts the test stream into plays
(:class:`greenloc.home.stream.SequenceStream`) and runs every policy over the
same plays (common random numbers), the Control and in-sample references decoded
once per play for all of them
(:meth:`greenloc.experiments.evaluation.ReferenceErrors.compute`). The test
stream's labels are used for scoring only. See ``docs/validation.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from greenloc.atomic import write_with
from greenloc.controller import FIXED_POLICIES, LEARNING_POLICIES, Controller
from greenloc.controller.policy import duty_cycle_controller
from greenloc.datasets import CameraAudit, describe_remap, format_audit, load_sphere
from greenloc.datasets.sphere import (
    SPHERE_N_APS,
    find_metadata_dir,
    list_sequences,
    sphere_oracles,
)
from greenloc.energy import deployment_energy_model
from greenloc.errors import GreenlocError
from greenloc.experiments.adaptive import play_records
from greenloc.experiments.config import ValidationConfig, check_record_count
from greenloc.experiments.evaluation import (
    ReferenceErrors,
    energy_of_run,
    room_kinds,
    stream_columns,
)
from greenloc.experiments.peer_labels import PeerFit, PeerLabels, fit_study_peers, study_fits
from greenloc.experiments.runner import default_workers, run_task_batches
from greenloc.experiments.store import ResultStore, input_fingerprint
from greenloc.hmm import GaussianHMM
from greenloc.home.stream import SequenceStream, StreamSequence, cut_plays
from greenloc.localiser import (
    AdaptiveLocaliser,
    StartingModel,
    fit_model_family,
    fit_starting_model,
)
from greenloc.records import VALIDATION, duty_cycle_name
from greenloc.seeding import DEPLOYMENT_STREAM, PLAYS_STREAM, Seed, child_rng

FloatArray = NDArray[np.float64]

LEAVE_ONE_OUT = "L"
"""The leave-one-recording-out scenario: run r tests recording r (modulo their
number, in name order), every other recording trains. Its runs must be a multiple of
the recordings, so that each is the test stream equally often
(:func:`check_config_on_data`)."""

SEQUENTIAL = "S"
"""The sequential scenario: run r streams a chain of two or three recordings one after
another (:func:`sequential_chains`), every other recording trains; what is learned on
one recording is carried into the next. Its runs must be a multiple of the
recordings, so that each is in each place of the chains equally often."""

SCENARIOS: dict[str, dict[str, tuple[str, ...]]] = {
    "A": {},
    "B": {"train_sequences": ("00001", "00002", "00003"),
          "test_sequences": ("00006", "00007", "00008")},
    LEAVE_ONE_OUT: {},
    SEQUENTIAL: {},
}
"""The studies: A, the paper's protocol (3 random training sequences, the others
as the test stream); B, a changed environment (train with the Kitchen, Lounge and
Upstairs APs, test where the Lounge AP is gone and a Study AP is new); L, leave one
recording out (:data:`LEAVE_ONE_OUT`); S, chains of recordings streamed in sequence
(:data:`SEQUENTIAL`)."""
BALANCED = (LEAVE_ONE_OUT, SEQUENTIAL)
"""The scenarios whose runs must be a multiple of the recordings."""

# --------------------------------------------------------------------------- data


@dataclass(frozen=True, eq=False)
class ValidationData:
    """The labelled sequences of a study, loaded and windowed once.

    Attributes
    ----------
    sequences : tuple of StreamSequence
        Every labelled sequence, by name.
    coords_m : ndarray (N, 3)
        Room centroids of the house.
    locations : tuple of str
        Room names in state order.
    audits : tuple of CameraAudit
        The camera audit of each sequence (on the raw camera files).
    remaps : dict
        Sequence -> camera remap applied (empty with ``trust_cameras``).
    """

    sequences: tuple[StreamSequence, ...]
    coords_m: FloatArray
    locations: tuple[str, ...]
    audits: tuple[CameraAudit, ...] = ()
    remaps: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the sequences."""
        return tuple(s.name for s in self.sequences)

    def by_name(self, names: Sequence[str]) -> list[StreamSequence]:
        """The sequences named (in that order)."""
        index = {s.name: s for s in self.sequences}
        missing = [n for n in names if n not in index]
        if missing:
            raise GreenlocError(
                f"no labelled sequence {', '.join(missing)} in the data; available: "
                f"{', '.join(self.names)}")
        return [index[n] for n in names]

    def audit_markdown(self) -> str:
        """The camera audit table and the remaps applied."""
        text = format_audit(list(self.audits)) if self.audits else "No camera audit.\n"
        applied = [f"{name}: {describe_remap(r)}" for name, r in sorted(self.remaps.items()) if r]
        text += ("\nRemaps applied: " + ("; ".join(applied) if applied else "none") + "\n")
        return text


def load_validation_data(root: str | Path, *, window_seconds: float = 1.0,
                         trust_cameras: bool = False, annotator: int = 0) -> ValidationData:
    """Load every labelled SPHERE sequence under ``root`` once.

    The loader audits the cameras and applies the remap the audit implies unless
    ``trust_cameras``; each recording's audit is kept in
    :attr:`ValidationData.audits` and the remaps in ``remaps``. Sequences without
    labels cannot be scored and are left out.
    """
    recs = load_sphere(root, window_s=window_seconds, annotator=annotator,
                       audit_cameras=not trust_cameras)
    labelled = [r for r in recs if r.is_labelled]
    if not labelled:
        raise GreenlocError(
            f"{root}: no labelled sequence: no window of {window_seconds:g} s carries a label "
            f"from a location_{annotator}.csv (is the file there, and are the windows shorter "
            "than the labelled stays?)")
    names = [r.name for r in labelled]
    if len(set(names)) != len(names):
        raise GreenlocError(f"{root}: two sequences share a name: {sorted(names)}")
    audits = tuple(r.camera_audit for r in labelled if r.camera_audit is not None)
    house = labelled[0].house
    return ValidationData(
        sequences=tuple(StreamSequence.from_recording(r) for r in labelled),
        coords_m=house.centroids_m.copy(), locations=house.locations, audits=audits,
        remaps={r.name: dict(r.camera_remap) for r in labelled})


# --------------------------------------------------------------------------- models


def fit_train(train: Sequence[StreamSequence], n_states: int,
              config: ValidationConfig) -> StartingModel:
    """The Control model and the weak sensors' table fitted on the training sequences'
    labels (:func:`greenloc.localiser.fit_starting_model`)."""
    return fit_starting_model([s.rss_dbm for s in train], [s.labels for s in train],
                              [s.weak_states for s in train], n_states, config.fit)


# --------------------------------------------------------------------------- a run


def split_for_run(names: Sequence[str], config: ValidationConfig,
                  run: int) -> tuple[list[str], list[str]]:
    """Training sequences and the test stream's order of run ``run``.

    Leave-one-out (scenario ``L``): run ``r`` tests the ``r``-th recording (modulo
    their number, in name order) and trains on all the others. Sequential (scenario
    ``S``): run ``r`` streams chain ``r`` of :func:`sequential_chains` (modulo their
    number) and trains on all the others.
    Given ``train_sequences`` are used as they are; otherwise ``train_count``
    sequences are drawn at random (from those not listed as test sequences). The
    test sequences (given, or all the others) are put in a random order. Both draws
    come from the seed ``(config.seed, run)``.
    """
    seed = (config.seed, run)
    names = list(names)
    if config.scenario == SEQUENTIAL:
        chains = sequential_chains(names)
        chain = list(chains[run % len(chains)])
        return [n for n in sorted(names) if n not in chain], chain
    if config.scenario == LEAVE_ONE_OUT:
        if len(names) < 2:
            raise GreenlocError("leave-one-out needs at least two labelled recordings")
        test_name = sorted(names)[run % len(names)]
        return [n for n in names if n != test_name], [test_name]
    unknown = [n for n in (*config.train_sequences, *config.test_sequences) if n not in names]
    if unknown:
        raise GreenlocError(
            f"no labelled sequence {', '.join(unknown)} in the data; available: "
            f"{', '.join(names)}")
    if config.train_sequences:
        train = list(config.train_sequences)
    else:
        pool = [n for n in names if n not in config.test_sequences]
        if len(pool) < config.train_count:
            raise GreenlocError(
                f"train_count={config.train_count} but only {len(pool)} sequences can train "
                f"({', '.join(pool) or 'none'})")
        pick = child_rng(seed, DEPLOYMENT_STREAM).choice(len(pool), config.train_count,
                                                         replace=False)
        train = [pool[i] for i in sorted(pick)]
    test = list(config.test_sequences) or [n for n in names if n not in train]
    if not test:
        raise GreenlocError("no test sequence left: every sequence is a training sequence")
    order = child_rng(seed, PLAYS_STREAM).permutation(len(test))
    return train, [test[i] for i in order]


def sequential_chains(names: Sequence[str]) -> list[tuple[str, ...]]:
    """The test streams of scenario S over ``names``, in run order.

    With the ``n`` recordings in name order, a chain of length ``k`` and stride ``d``
    starting at ``i`` streams recordings ``i, i + d, ..., i + (k - 1) d`` (modulo
    ``n``). The chains are every stride of length 2 (``d = 1 .. n - 1``: every ordered
    pair once), then every stride of length 3 that repeats no recording, each stride
    with its ``n`` starts in a row: any ``n`` consecutive runs put each recording in
    each place of their chains once. On 8 recordings: 56 chains of two and 48 of
    three, 104 runs, each recording first, second (and third) equally often.
    """
    ordered = sorted(names)
    n = len(ordered)
    if n < 3:
        raise GreenlocError(f"scenario {SEQUENTIAL} needs at least three labelled recordings "
                            f"(two streamed, one to train on), got {n}")
    designs = [(2, d) for d in range(1, n)] + \
              [(3, d) for d in range(1, n) if (2 * d) % n != 0 and n >= 4]
    return [tuple(ordered[(i + j * d) % n] for j in range(k))
            for k, d in designs for i in range(n)]


@dataclass(frozen=True, eq=False)
class RunSetup:
    """What one run works on: its test stream, its training sequences, its Control,
    and the in-sample reference of each test sequence."""

    stream: SequenceStream
    train_names: list[str]
    control: GaussianHMM
    in_sample: dict[str, GaussianHMM]
    peer_locations: dict[str, list[NDArray[np.int64]]] | None = None
    """Each peer's locations of every play (one array per play)."""

    def underlying_per_play(self) -> list[GaussianHMM]:
        """The in-sample model of each play's own sequence."""
        return [self.in_sample[info.sequence] for info in self.stream.infos]


def make_run(data: ValidationData, config: ValidationConfig, run: int,
             peers: PeerLabels | None = None) -> RunSetup:
    """The test stream of run ``run``, its training sequences, the Control model, the
    in-sample fit of every test sequence (:func:`fit_in_sample`) and the peers'
    locations of its plays: from ``peers`` (the study's, :func:`fit_study_peers`), or
    fitted here when not given."""
    train_names, test_names = split_for_run(data.names, config, run)
    train = data.by_name(train_names)
    test = data.by_name(test_names)
    n = len(data.locations)
    start = fit_train(train, n, config)
    stream = SequenceStream(test, config.play_windows, data.coords_m,
                            weak_table=start.weak_table)
    labels = peers if peers is not None else cached_peers(data, train_names, config.seed)
    return RunSetup(stream, train_names, start.model,
                    {s.name: fit_in_sample(s, n, config) for s in test},
                    labels.of_stream(train_names, config.seed, stream))


_PEERS_CACHE: dict[tuple[int, tuple[str, ...], int], tuple[ValidationData, PeerLabels]] = {}
_PEERS_CACHE_SIZE = 4


def cached_peers(data: ValidationData, train: Sequence[str], seed: int) -> PeerLabels:
    """The peers fitted on ``train`` of ``data`` as a study's task fits them
    (:class:`~greenloc.experiments.peer_labels.PeerFit`), kept for the next runs of
    this process on the same data that train alike (runs called one by one; a study
    fits each training set once, :func:`fit_study_peers`)."""
    key = (id(data), tuple(train), seed)
    kept = _PEERS_CACHE.get(key)
    if kept is None:
        if len(_PEERS_CACHE) >= _PEERS_CACHE_SIZE:
            _PEERS_CACHE.pop(next(iter(_PEERS_CACHE)))
        # the data are kept with their peers, so that their id is not reused
        fitted = PeerLabels.from_frame(PeerFit(tuple(train), seed)(data))
        kept = _PEERS_CACHE[key] = (data, fitted)
    return kept[1]


def fit_in_sample(sequence: StreamSequence, n_states: int,
                  config: ValidationConfig) -> GaussianHMM:
    """The headroom reference: the Control family fitted on a test sequence's own labels.

    An upper reference of what a model of the family can do on that recording
    (``err_underlying_m``), never used by the system.
    """
    return fit_model_family([sequence.rss_dbm], [sequence.labels], n_states,
                            config.fit)


def run_validation_run(data: ValidationData, config: ValidationConfig, run: int,
                       peers: PeerLabels | None = None) -> pd.DataFrame:
    """Every policy of ``config`` on run ``run``: the per-play records (the peers'
    locations from ``peers``, or fitted for the run when not given)."""
    setup = make_run(data, config, run, peers)
    stream = setup.stream
    localiser = AdaptiveLocaliser(setup.control, stream.state_coords_m,
                                  method=config.update_method())
    oracles = sphere_oracles()
    kinds = room_kinds(data.locations, [o.covers[0] for o in oracles if o.is_hard],
                       [c for o in oracles if not o.is_hard for c in o.covers])
    references = ReferenceErrors.compute(
        stream, {"control": setup.control, "underlying": setup.underlying_per_play()},
        stream.n_plays, accuracy=True,
        peers=setup.peer_locations,
        room_kinds=kinds)
    keys = {"scenario": config.scenario, "run": run,
            "train_sequences": ",".join(setup.train_names)}
    where = [stream_columns(stream, i) for i in range(stream.n_plays)]
    energy = energy_of_run(deployment_energy_model(oracles, SPHERE_N_APS))
    seed = (config.seed, run)
    rows = []
    by_policy: dict[str, list[dict[str, Any]]] = {}
    for policy in run_policies(config):
        by_policy[policy] = play_records(stream, localiser, policy=policy, config=config,
                                         seed=seed, references=references, energy=energy)
    if config.duty_cycles:
        for policy in [p for p in config.policies if p in LEARNING_POLICIES]:
            by_policy[duty_cycle_name(policy)] = play_records(
                stream, localiser, policy=policy, config=config, seed=seed,
                references=references, energy=energy,
                controller=matched_duty_cycle(by_policy[policy], seed))
    for policy, records in by_policy.items():
        rows += [{**keys, "policy": policy, **row, **where[row["play"]]} for row in records]
    return VALIDATION.frame(rows)


def run_policies(config: ValidationConfig) -> list[str]:
    """The policies a run drives: ``config.policies``, then, with ``duty_cycles``, the
    fixed controllers always-on and always-off (the two ends of the duty cycles) that
    are not among them. The duty cycles themselves follow
    (:func:`matched_duty_cycle`)."""
    fixed = [p for p in FIXED_POLICIES if p not in config.policies] if config.duty_cycles \
        else []
    return [*config.policies, *fixed]


def matched_duty_cycle(records: Sequence[Mapping[str, Any]], seed: Seed) -> Controller:
    """The duty cycle at the energy of a policy's run: ``records`` (one per play) had
    ``m`` of plays 1..n-1 with the oracles on (play 0 is in S1 for every controller),
    so the timer turns them on in ``m`` of every ``n - 1`` plays, exactly ``m`` times
    over the run, its phase drawn from ``child_rng(seed, AGENT_STREAM)``
    (:func:`greenloc.controller.policy.duty_cycle_controller`)."""
    later = [bool(r["oracles_on"]) for r in records if int(r["play"]) >= 1]
    return duty_cycle_controller(sum(later), max(len(later), 1), seed)


@dataclass(frozen=True, eq=False)
class StudyInputs:
    """What every run of a study reads: its data and, fitted once for all its runs,
    the peers' locations (None: each run fits its own)."""

    data: ValidationData
    peers: PeerLabels | None = None


@dataclass(frozen=True)
class ValidationTask:
    """One run of the validation: every policy over the run's test stream."""

    run: int
    config: ValidationConfig

    @property
    def key(self) -> str:
        """Stable file name of the task's records (``A-run0007``)."""
        return f"{self.config.scenario}-run{self.run:04d}"

    def __call__(self, shared: StudyInputs) -> pd.DataFrame:
        """The run's records on the study's inputs (sent once to each worker)."""
        return run_validation_run(shared.data, self.config, self.run, shared.peers)


def check_config_on_data(data: ValidationData, config: ValidationConfig) -> None:
    """Refuse, before any work, a config that does not fit the data: sequences it
    names that are not there, a training count the data cannot give, leave-one-out
    runs that would test some recordings more often than others, or more
    records than :data:`~greenloc.experiments.config.MAX_RECORDS` (runs x policies x
    the plays of the longest possible test stream)."""
    split_for_run(data.names, config, 0)
    check_even_runs(config, len(data.names))
    candidates = data.by_name(config.test_sequences) if config.test_sequences else [
        s for s in data.sequences if s.name not in config.train_sequences]
    plays = sum(len(cut_plays(s.n_windows, config.play_windows)) for s in candidates)
    controllers = len(run_policies(config)) + (
        sum(p in LEARNING_POLICIES for p in config.policies) if config.duty_cycles else 0)
    check_record_count(
        config.runs * controllers * plays,
        f"scenario {config.scenario}: runs {config.runs} x controllers {controllers} (the "
        f"policies, with duty_cycles their timers and the fixed ends) x up to {plays} plays "
        "per run",
        "use fewer runs or policies, or longer plays (play_seconds)")


_BALANCE = {LEAVE_ONE_OUT: "tests each of the {n} labelled recordings in turn, so runs must "
                           "be a multiple of {n} for each to be the test stream equally often",
            SEQUENTIAL: "streams chains of the {n} labelled recordings, so runs must be a "
                        "multiple of {n} for each to be in each place of a chain equally often"}


def check_even_runs(config: ValidationConfig, n_recordings: int) -> None:
    """Refuse runs of scenarios L and S that are not a multiple of the recordings: run
    ``r`` tests recording ``r`` (or starts its chain at it) modulo their number, so any
    other count weights some recordings more than others in every mean over runs."""
    if config.scenario not in BALANCED or n_recordings < 1 or \
            config.runs % n_recordings == 0:
        return
    below = config.runs // n_recordings * n_recordings
    above = below + n_recordings
    choices = f"{below} or {above}" if below else f"{above}"
    raise GreenlocError(
        f"scenario {config.scenario} {_BALANCE[config.scenario].format(n=n_recordings)}; got "
        f"runs = {config.runs}: use --runs {choices}")


def balanced_config(name: str, base: ValidationConfig, n_recordings: int) -> ValidationConfig:
    """Scenario ``name`` (L or S) on top of ``base``, its runs rounded up to a multiple of
    the recordings (``base.runs`` = 100 on 8 recordings: 104 runs; in L each recording
    the test stream 13 times), as ``greenloc reproduce`` runs it."""
    if name not in BALANCED:
        raise GreenlocError(f"scenario {name!r} has no balanced runs; those of "
                            f"{', '.join(BALANCED)} do")
    if n_recordings < 1:
        raise GreenlocError(f"scenario {name} needs labelled recordings")
    runs = -(-base.runs // n_recordings) * n_recordings
    return replace(scenario_config(name, base), runs=runs)


def validation_tasks(config: ValidationConfig, data: ValidationData) -> list[ValidationTask]:
    """One task per run."""
    # check the config on the data once here, so that it fails before any work
    check_config_on_data(data, config)
    return [ValidationTask(run, config) for run in range(config.runs)]


def run_validation(config: ValidationConfig, data: ValidationData, out_dir: str | Path, *,
                   workers: int | None = None, dask_scheduler: str | None = None,
                   progress: bool = True, extra_config: dict[str, Any] | None = None,
                   inputs: Mapping[str, str] | None = None) -> pd.DataFrame:
    """Run (or resume) the study into ``out_dir``; write and return ``records.parquet``.

    ``inputs`` is the fingerprint of the data files
    (:func:`greenloc.experiments.store.input_fingerprint`): with it, resuming after
    the files changed is refused. Each run fits its own peers (a study fits them once
    per training set: :func:`run_validations` with ``peers_dir``).
    """
    return run_validations([(config.scenario, config, Path(out_dir))], data, workers=workers,
                           dask_scheduler=dask_scheduler, progress=progress,
                           extra_config=extra_config, inputs=inputs)[0]


def run_validations(studies: Sequence[tuple[str, ValidationConfig, Path]],
                    data: ValidationData, *, workers: int | None = None,
                    dask_scheduler: str | None = None, progress: bool = True,
                    extra_config: dict[str, Any] | None = None,
                    inputs: Mapping[str, str] | None = None,
                    peers_dir: Path | None = None) -> list[pd.DataFrame]:
    """:func:`run_validation` of several configs on the same data, their runs one batch
    of tasks (one pool of workers: no start-up and no idle worker between them).

    ``studies`` holds each config's label (distinct), config and output folder; each
    folder gets its config's ``records.parquet``, and the records are returned in the
    order of ``studies``. With ``peers_dir``, the peers of every training set of the
    runs are fitted there first, once each (:func:`fit_study_peers`), after each folder
    has been checked for resuming; without it each run fits its own.
    """
    remaps = {k: v for k, v in sorted(data.remaps.items()) if v}
    stores = [ResultStore(where, {"validation": config.to_dict(), "camera_remaps": remaps,
                                  **(extra_config or {})}, inputs=inputs, keep_saved=True)
              for _, config, where in studies]
    peers = None
    if peers_dir is not None:
        configs = [config for _, config, _ in studies]
        peers = fit_study_peers(
            study_fits(training_sets(data, configs)), data, peers_dir,
            {"peers": {k: configs[0].to_dict()[k] for k in _DATA_KEYS},
             "camera_remaps": remaps, **(extra_config or {})},
            workers=workers, dask_scheduler=dask_scheduler, progress=progress, inputs=inputs)
    batches = [(label, validation_tasks(config, data), store)
               for (label, config, _), store in zip(studies, stores, strict=True)]
    all_keys = run_task_batches(
        batches, shared=StudyInputs(data, peers), workers=workers,
        dask_scheduler=dask_scheduler, progress=progress,
        description=_description([config for _, config, _ in studies]))
    out = []
    for store, keys in zip(stores, all_keys, strict=True):
        records = store.gather(keys, list(VALIDATION.sort_by))
        store.write_records(records)
        out.append(records)
    return out


def _description(configs: Sequence[ValidationConfig]) -> str:
    """The progress bar's label of a batch: ``validation A, B`` (and its methods)."""
    scenarios = ", ".join(dict.fromkeys(c.scenario for c in configs))
    methods = list(dict.fromkeys(c.method for c in configs))
    return f"validation {scenarios}" + (f" ({', '.join(methods)})" if len(methods) > 1 else "")


def apply_scenario(config: ValidationConfig, *, keep_sequences: bool = False
                   ) -> ValidationConfig:
    """``config`` with its named scenario's training and test sequences.

    A scenario of :data:`SCENARIOS` sets both lists (A: none, so 3 random training
    sequences per run; B: the changed environment) unless ``keep_sequences`` (the
    caller chose the sequences); another scenario name is a user's own, the label
    of the sequences they chose, and is left as it is. A name that differs from a
    preset only by case (``l`` for ``L``), or one of the user's own without their
    sequences, is refused: either would run the default protocol under another name.
    """
    preset = SCENARIOS.get(config.scenario)
    if preset is None:
        _check_own_scenario(config.scenario, keep_sequences)
    if preset is None or keep_sequences:
        return config
    values: dict[str, Any] = {"train_sequences": (), "test_sequences": (), **preset}
    return replace(config, **values)


def _check_own_scenario(name: str, chosen: bool) -> None:
    """Refuse a study name of the user's own that a preset's would be mistaken for, or
    that labels no sequences of theirs."""
    like = [preset for preset in SCENARIOS if preset.casefold() == name.casefold()]
    if like:
        raise GreenlocError(f"scenario {name!r} is not scenario {like[0]!r} (scenario names "
                            f"are case-sensitive): write {like[0]}, or name a study of your "
                            "own otherwise")
    if not chosen:
        raise GreenlocError(f"scenario {name!r} is none of {', '.join(SCENARIOS)}: a study of "
                            "your own names its sequences (--train-sequences or "
                            "--test-sequences, or the config file's train_sequences or "
                            "test_sequences); for a preset's protocol, choose the preset")


def scenario_config(name: str, base: ValidationConfig | None = None) -> ValidationConfig:
    """The config of a named scenario (``"A"`` or ``"B"``) on top of ``base``."""
    if name not in SCENARIOS:
        raise GreenlocError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    return apply_scenario(replace(base or ValidationConfig(), scenario=name))


def sphere_fingerprint(root: str | Path) -> dict[str, str]:
    """The fingerprint of the SPHERE files the validation reads (sequences, metadata):
    a resumed study refuses data that changed."""
    sequences = list_sequences(root)
    metadata = sorted({find_metadata_dir(s) for s in sequences})
    return input_fingerprint([*sequences, *metadata], root=root)


@dataclass(frozen=True, eq=False)
class LoadedStudy:
    """The data of a validation study, loaded once and checked against its configs."""

    data: ValidationData
    inputs: dict[str, str]
    """The fingerprint of the data files (:func:`sphere_fingerprint`)."""


def load_study(root: str | Path, configs: Sequence[ValidationConfig]) -> LoadedStudy:
    """Load the data under ``root`` once and check every config against it
    (:func:`check_config_on_data`), before anything is written."""
    if not configs:
        raise GreenlocError("a validation study needs at least one config")
    first = configs[0]
    for c in configs[1:]:
        if ((c.window_seconds, c.trust_cameras, c.annotator)
                != (first.window_seconds, first.trust_cameras, first.annotator)):
            raise GreenlocError("the scenarios of one study must share window_seconds, "
                                "trust_cameras and annotator")
    data = _study_data(root, first)
    for c in configs:
        check_config_on_data(data, c)
    return LoadedStudy(data, sphere_fingerprint(root))


def _study_data(root: str | Path, config: ValidationConfig) -> ValidationData:
    """The data under ``root`` as ``config`` reads it (windows, camera audit, annotator)."""
    return load_validation_data(root, window_seconds=config.window_seconds,
                                trust_cameras=config.trust_cameras, annotator=config.annotator)


def load_balanced_study(root: str | Path,
                        config: ValidationConfig) -> tuple[ValidationConfig, LoadedStudy]:
    """Load the data for scenario L or S on its default runs: the runs rounded up to a
    multiple of the labelled recordings (:func:`balanced_config`), then checked as
    :func:`load_study` checks them."""
    data = _study_data(root, config)
    config = balanced_config(config.scenario, config, len(data.names))
    check_config_on_data(data, config)
    return config, LoadedStudy(data, sphere_fingerprint(root))


PEERS_DIR = "peers"
"""The folder of a study's peer fits (:mod:`greenloc.experiments.peer_labels`)."""
_DATA_KEYS = ("window_seconds", "trust_cameras", "annotator")
"""The config keys that shape the data the peers are fitted on (one study shares them)."""


def training_sets(data: ValidationData, configs: Iterable[ValidationConfig]
                  ) -> list[tuple[list[str], int]]:
    """The training sequences and seed of every run of ``configs``."""
    return [(split_for_run(data.names, c, run)[0], c.seed) for c in configs
            for run in range(c.runs)]


def run_validation_study(root: str | Path, out_dir: str | Path,
                         configs: Sequence[ValidationConfig], *, workers: int | None = None,
                         dask_scheduler: str | None = None, progress: bool = True,
                         log: Callable[[str], None] = print,
                         loaded: LoadedStudy | None = None,
                         compare_methods: Sequence[str] = ()) -> tuple[pd.DataFrame, Path]:
    """Load the data once, run each config's scenario, write one report over all.

    With several configs each scenario goes to ``out_dir/scenario-<name>`` and the
    records of all of them to ``out_dir/records.parquet``. Each method of
    ``compare_methods`` runs the same runs (same seeds: same splits, plays and
    exploration) into ``out_dir/method-<name>``, and the report compares it with the
    configs' own method. The peers of each training set are fitted once for all of
    them, into ``out_dir/peers``, and every run of every config and method is one
    batch on one pool of workers (:func:`run_validations`). Returns the records and
    the report's path; ``log`` receives one line per camera remap applied. ``loaded``
    is the study's data already loaded by :func:`load_study` for these configs (so
    that a caller can check them before writing anything else).
    """
    from greenloc.reports import write_validation_report

    out = Path(out_dir)
    study = loaded if loaded is not None else load_study(root, configs)
    data, inputs = study.data, study.inputs
    for name, remap in sorted(data.remaps.items()):
        if remap:
            log(f"camera audit: {name}: camera files do not see their own rooms; "
                f"applying {describe_remap(remap)} (--trust-cameras keeps them)")

    methods = [m for m in dict.fromkeys(compare_methods) if m not in {c.method for c in configs}]
    studies = [*_studies(configs, out, ""), *(
        study for m in methods
        for study in _studies([replace(c, method=m) for c in configs], out / f"method-{m}",
                              f"method-{m}"))]
    frames = run_validations(studies, data, workers=workers, dask_scheduler=dask_scheduler,
                             progress=progress, inputs=inputs, peers_dir=out / PEERS_DIR)
    records = pd.concat(frames[:len(configs)], ignore_index=True)
    if len(configs) > 1:
        out.mkdir(parents=True, exist_ok=True)
        write_with(out / "records.parquet", lambda fh: records.to_parquet(fh, index=False),
                   binary=True)
    others = {m: pd.concat(frames[(i + 1) * len(configs):(i + 2) * len(configs)],
                           ignore_index=True) for i, m in enumerate(methods)}
    saved = {c.scenario: c.to_dict() for c in configs}

    def notes() -> str:  # written while the report's figures are drawn
        text = validation_notes(records, data, configs)
        if others:
            text += "\n" + method_comparison_markdown(configs[0].method, records, others)
        return text

    report = write_validation_report(records, out, config=saved, notes=notes,
                                     workers=workers or default_workers())
    return records, report


def _studies(configs: Sequence[ValidationConfig], root_out: Path,
             label: str) -> list[tuple[str, ValidationConfig, Path]]:
    """Each config's label and folder under ``root_out``: the folder itself for one
    config, ``scenario-<name>`` below it for several."""
    def named(c: ValidationConfig) -> str:
        return "/".join(p for p in (label, f"scenario-{c.scenario}") if p)

    if len(configs) == 1:
        return [(label or configs[0].scenario, configs[0], root_out)]
    return [(named(c), c, root_out / f"scenario-{c.scenario}") for c in configs]


def method_comparison(records_by_method: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Per scenario, policy and update method, on the same runs: Control and the
    Reinforced model (RSS only) over the whole stream and its last quarter, the share of
    the headroom closed over the whole stream with its standard error, and the
    dependence."""
    from greenloc.reports.validation_stats import headroom_share

    rows = []
    for method, records in records_by_method.items():
        share = headroom_share(records)
        whole = share[(share["stream_from"] == 0.0) & (share["stream_to"] == 1.0)]
        for (scenario, policy), sub in records.groupby(["scenario", "policy"], sort=True):
            per_run = sub.groupby("run").agg(control=("err_control_m", "mean"),
                                             reinforced=("err_reinforced_rss_m", "mean"),
                                             s1=("oracles_on", "mean"))
            last = sub[sub["fraction"] > 0.75].groupby("run")["err_reinforced_rss_m"].mean()
            closed = whole[(whole["scenario"] == scenario) & (whole["policy"] == policy)]
            rows.append({"scenario": scenario, "policy": policy, "method": method,
                         "runs": len(per_run), "control_m": float(per_run["control"].mean()),
                         "reinforced_rss_m": float(per_run["reinforced"].mean()),
                         "reinforced_rss_last_quarter_m": float(last.mean()),
                         "share_closed": float(closed["share_mean"].iloc[0])
                         if len(closed) else math.nan,
                         "share_closed_se": float(closed["share_se"].iloc[0])
                         if len(closed) else math.nan,
                         "dependence": float(per_run["s1"].mean())})
    return pd.DataFrame(rows).sort_values(["scenario", "policy", "method"], kind="stable")


def method_comparison_markdown(main: str, records: pd.DataFrame,
                               others: Mapping[str, pd.DataFrame]) -> str:
    """The report's table of the update methods compared on the same runs."""
    table = method_comparison({main: records, **others})
    lines = [f"### Update methods on the same runs ({main} above; "
             f"{', '.join(others)} in `method-<name>/`)\n",
             "Same seeds, so the same splits, plays and exploration; each cell is the mean "
             "over runs (share of the headroom closed: mean (s.e.)).\n",
             "| scenario | policy | method | Control (m) | Reinforced, RSS only (m) | last "
             "quarter (m) | headroom closed | dependence |",
             "|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(f"| {r.scenario} | {r.policy} | {r.method} | {r.control_m:.3f} | "
                     f"{r.reinforced_rss_m:.3f} | {r.reinforced_rss_last_quarter_m:.3f} | "
                     f"{r.share_closed:.3f} ({r.share_closed_se:.3f}) | {r.dependence:.2f} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- notes

PAPER_CONTROL_M = 4.8
"""The paper's Control error on SPHERE (Table 1, about 4.8 m at every point)."""

_SHAPE_BINS = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))


def shape_table(records: pd.DataFrame) -> pd.DataFrame:
    """Per scenario, policy and quarter of the stream: the mean over runs of each run's
    mean Control, Reinforced (RSS only) error and share of plays in S1 in that quarter."""
    rows = []
    for (scenario, policy), sub in records.groupby(["scenario", "policy"], sort=True):
        for lo, hi in _SHAPE_BINS:
            part = sub[(sub["fraction"] > lo + 1e-9) & (sub["fraction"] <= hi + 1e-9)]
            if part.empty:
                continue
            per_run = part.groupby("run").agg(
                control=("err_control_m", "mean"), reinforced=("err_reinforced_rss_m", "mean"),
                s1=("oracles_on", "mean"))
            rows.append({"scenario": scenario, "policy": policy,
                         "quarter": f"{lo * 100:.0f}-{hi * 100:.0f} %",
                         "control_m": float(per_run["control"].mean()),
                         "reinforced_rss_m": float(per_run["reinforced"].mean()),
                         "dependence": float(per_run["s1"].mean())})
    return pd.DataFrame(rows)


def _shape_markdown(records: pd.DataFrame) -> str:
    table = shape_table(records)
    lines = ["| scenario | policy | quarter of the stream | Control (m) | Reinforced, RSS only "
             "(m) | dependence |", "|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        lines.append(f"| {r.scenario} | {r.policy} | {r.quarter} | {r.control_m:.2f} | "
                     f"{r.reinforced_rss_m:.2f} | {r.dependence:.2f} |")
    sentences = []
    for (scenario, policy), sub in table.groupby(["scenario", "policy"], sort=True):
        if len(sub) < 2:
            continue
        c, r, d = (sub[k].to_numpy() for k in ("control_m", "reinforced_rss_m", "dependence"))
        gap_first, gap_last = c[0] - r[0], c[-1] - r[-1]
        sentences.append(
            f"- {scenario}, {policy}: Control {c[0]:.2f} -> {c[-1]:.2f} m from the first to "
            f"the last quarter (it never changes: its variation is the data's); Control - "
            f"Reinforced (RSS only) {gap_first:+.2f} -> {gap_last:+.2f} m; dependence "
            f"{d[0]:.2f} -> {d[-1]:.2f}.")
    return "\n".join(lines) + "\n\n" + "\n".join(sentences) + "\n"


def validation_notes(records: pd.DataFrame, data: ValidationData,
                     configs: Sequence[ValidationConfig]) -> str:
    """The notes of the validation report: data against the paper's, the camera audit
    and remaps, the method's settings, and the shapes of the curves by quarter."""
    n_seq = len(data.sequences)
    k = configs[0].train_count if configs else 3
    control = float(records["err_control_m"].mean())
    parts = [
        "### Data and protocol against the paper\n",
        f"- The paper used 19 labelled SPHERE experiments (labels not public) and trained on "
        f"3 of them (about 15 %). The public release has 10 labelled sequences; this copy "
        f"holds {n_seq} ({', '.join(data.names)}). Scenario A keeps the protocol ({k} random "
        f"training sequences per run, the others in a random order as the test stream), so "
        f"{k} of {n_seq} sequences train ({k / n_seq:.0%}) and each run's stream is "
        f"{n_seq - k} sequences long instead of 16.",
        "- Scenario B is a changed environment: training on sequences with one set of APs, "
        "testing on sequences with another (Lounge AP gone, Study AP new); only the test "
        "order varies between its runs.",
        "- Scenario L leaves one recording out: run r tests the r-th recording in name "
        "order (modulo their number) and trains on all the others; its runs are a multiple "
        "of the recordings, so each is the test stream equally often, and runs of the same "
        "recording differ only in the controllers' exploration (and the timers' phase).",
        f"- Our Control error (mean over all plays: {control:.2f} m) is far below the "
        f"paper's ({PAPER_CONTROL_M} m): 1 s windows, per-room per-AP Gaussians fitted on the "
        "same house's labelled sequences with transitions, and room-level labels scored by "
        "centroid distance. The paper's Control was a weaker, unpublished model; the absolute "
        "numbers are not comparable, the shapes are (below).",
        "- Test sequences are cut into plays on their own (no play spans two sequences and "
        "the HMM never chains two recordings); `fraction` is the share of the stream's "
        "windows processed after a play. The test stream's labels are used for scoring "
        "only.",
        "",
        "### Camera audit\n",
        data.audit_markdown(),
        "### Method settings\n",
    ]
    for c in configs:
        parts.append(
            f"- scenario {c.scenario}: {c.runs} runs, plays of {c.play_seconds:g} s, "
            f"windows of {c.window_seconds:g} s, update method {c.method}"
            + (f" (label mode {c.label_mode}, oracle weight {c.oracle_weight:g}, emission "
               f"pseudo-counts {c.emission_pseudocounts:g}, min mass {c.min_mass:g})"
               if c.method == "paper" else "")
            + f", weak-sensor (PIR) model {c.fit.weak_model}"
            + (f" (hit probability {c.fit.weak_hit_prob:g})" if c.fit.weak_model == "symmetric"
               else "")
            + (", cameras trusted as recorded" if c.trust_cameras else "")
            + (f", training {','.join(c.train_sequences)}" if c.train_sequences else
               f", {c.train_count} random training sequences")
            + (f", test {','.join(c.test_sequences)}" if c.test_sequences else "") + ".")
    parts += ["", "### Shapes: Control flat, Reinforced along the stream, dependence\n",
              "Each cell: the mean over runs of the run's mean over its plays in that quarter "
              "of the stream.\n", _shape_markdown(records)]
    return "\n".join(parts)
