"""``greenloc run``: the adaptive localiser over a home's stream recordings.

``run`` starts from a model folder written by ``greenloc fit`` (or fits one, or
bootstraps one from the stream's first plays as the live service does), localises
the stream recordings in time order while the controller decides, play by play,
whether to switch the oracles on, and writes per-window estimates, per-play
decisions with energy, the errors where labels exist and a summary. A stream
recording's corrections (``corrections.csv``) are hard labels handed to each play's
one step apart from the cameras' labels: they win over the cameras in S1 plays and
are learned alone in S2 plays, as the live service learns its ``teach`` corrections
(:func:`greenloc.controller.sensing_step`). The plays are scored where labels exist
by the studies' scoring (:mod:`greenloc.experiments.evaluation`); nothing here is
specific to the SPHERE study.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import tomli_w
from tqdm.auto import tqdm

from greenloc.atomic import write_csv, write_text
from greenloc.controller import Settings
from greenloc.controller.settings import FIT_RANGES
from greenloc.energy import EnergyModel, deployment_energy_model, play_energy, saved_pct
from greenloc.envs import SensingEnv
from greenloc.errors import GreenlocError
from greenloc.experiments.adaptive import run_episode
from greenloc.experiments.evaluation import (
    ReferenceErrors,
    energy_of_run,
    score_episode,
    stream_columns,
)
from greenloc.home.deployment import Deployment, read_deployment
from greenloc.home.recording import Recording
from greenloc.home.stream import SequenceStream, StreamSequence, cut_plays
from greenloc.localiser import AdaptiveLocaliser, ModelFolder, posterior_of
from greenloc.localiser.bootstrap import BootstrapEvidence, BootstrapRule, covered_locations
from greenloc.observations import NO_LABEL
from greenloc.offline.fit import (
    deployment_settings,
    fit_model,
    load_model,
    read_recordings,
    settings_doc,
)
from greenloc.records import RUN, RUN_WINDOWS
from greenloc.reestimate import UPDATE_METHODS, make_update_method
from greenloc.seeding import Seed

# ------------------------------------------------------------------------ the run


def _ran_doc(settings: Settings, model: ModelFolder | None) -> dict[str, Any]:
    """The settings that ran: with a model folder and no method asked for, its own
    update method (name, the shared settings it takes, its other options that differ
    from their defaults) and the fit settings it was fitted with."""
    doc = settings_doc(settings)
    if model is None:
        return doc
    fitted = model.info.get("settings")
    if isinstance(fitted, Mapping):
        doc.update({k: fitted[k] for k in FIT_RANGES if k in fitted})
    if settings.method_given:
        return doc
    method = model.localiser.method
    options = method.options()
    doc["method"] = method.name
    taken = UPDATE_METHODS[method.name].config_keys
    doc.update({key: options[option] for key, option in taken.items() if option in options})
    defaults = make_update_method(method.name).options()
    own = {k: v for k, v in options.items()
           if k not in taken.values() and v is not None and v != defaults.get(k)}
    doc.pop("method_options", None)
    if own:
        doc["method_options"] = own
    return doc


@dataclass(frozen=True, eq=False)
class RunResult:
    """What ``run`` produces: per-window estimates, per-play records, a summary."""

    windows: pd.DataFrame
    plays: pd.DataFrame
    summary: dict[str, Any]


def run_stream(deployment: Deployment, model: ModelFolder,
               stream_recordings: Sequence[Recording], settings: Settings, *,
               seed: Seed | None = None, oracles_on_before: bool = False,
               on_play: Callable[[], None] | None = None) -> RunResult:
    """The adaptive localiser driven by the settings' controller over the stream
    recordings, in order; ``oracles_on_before``: the oracles were on before its first
    play (after a bootstrap: no switch-on booked then).

    The agent's exploration is seeded by ``child_rng(seed, AGENT_STREAM)``, ``seed``
    defaulting to ``settings.controller.seed``, as in the studies and the live service.
    """
    policy = settings.controller.policy
    stream = SequenceStream([StreamSequence.from_recording(r) for r in stream_recordings],
                            deployment.timing.play_windows, deployment.coords_m,
                            weak_table=model.weak_table)
    env = SensingEnv(stream, localiser=model.localiser)
    infos = run_episode(env, settings.controller.make_controller(seed), on_step=on_play)
    control = ReferenceErrors.compute(stream, {"control": model.localiser.model},
                                      stream.n_plays)
    energy_model = deployment_energy_model(deployment.oracles, len(deployment.ap_names))
    scored = score_episode(infos, stream, env.localiser.distances_m, control,
                           energy_of_run(energy_model, oracles_on_before=oracles_on_before))
    plays = RUN.frame({"policy": policy, **row, **stream_columns(stream, row["play"])}
                      for row in scored)
    windows = _window_table(deployment, stream, stream_recordings, infos)
    summary = {**_summary(windows, plays, energy_model),
               **_correction_counts(stream_recordings, infos)}
    return RunResult(windows, plays, summary)


def _correction_counts(recordings: Sequence[Recording], infos: Sequence[Mapping[str, Any]]
                       ) -> dict[str, int]:
    """Windows the user corrected in the stream, and those the model learned from, as
    the plays' steps counted them (in S1 and S2 plays alike)."""
    return {"corrected_windows": sum(int((r.corrections != NO_LABEL).sum())
                                     for r in recordings),
            "corrected_windows_learned": sum(int(i["n_corrected_learned"]) for i in infos)}


def _window_table(deployment: Deployment, stream: SequenceStream,
                  recordings: Sequence[Recording], infos: Sequence[Mapping[str, Any]]
                  ) -> pd.DataFrame:
    by_name = {r.name: r for r in recordings}
    names = np.asarray(deployment.locations, dtype=object)
    parts = []
    for info, step in zip(stream.infos, infos, strict=True):
        rec = by_name[info.sequence]
        truth = rec.labels[info.start:info.stop]
        parts.append(RUN_WINDOWS.columns_frame({
            "recording": info.sequence,
            "time_s": rec.window_start_s[info.start:info.stop],
            "play": int(step["play"]),
            "mode": step["mode"],
            "location": names[step["predicted"]],
            "probability": posterior_of(step["posterior"], step["predicted"]),
            "true_location": np.where(truth != NO_LABEL, names[np.maximum(truth, 0)], ""),
        }))
    return pd.concat(parts, ignore_index=True)


def _summary(windows: pd.DataFrame, plays: pd.DataFrame, energy: EnergyModel
             ) -> dict[str, Any]:
    labelled = windows[windows["true_location"] != ""]
    seconds = float(plays["play_seconds"].sum())
    joules = float(plays["energy_j"].sum())
    always_on = float(plays["energy_always_on_j"].sum())

    def mean_or_nan(column: str) -> float:
        values = plays[column].dropna()
        return float(values.mean()) if len(values) else math.nan

    return {
        "plays": len(plays), "windows": len(windows), "seconds": seconds,
        "labelled_windows": len(labelled),
        "accuracy": (float((labelled["location"] == labelled["true_location"]).mean())
                     if len(labelled) else math.nan),
        "error_m": mean_or_nan("err_reinforced_m"),
        "error_rss_m": mean_or_nan("err_reinforced_rss_m"),
        "control_error_m": mean_or_nan("err_control_m"),
        "oracle_seconds": float(plays["oracle_seconds"].sum()),
        "oracle_share": float(plays["oracle_seconds"].sum()) / seconds,
        "energy_j": joules, "mean_power_w": joules / seconds,
        "energy_always_on_j": always_on,
        "energy_rss_only_j": float(plays["energy_rss_only_j"].sum()),
        "saved_vs_always_on_pct": saved_pct(joules, always_on),
        "oracles": [s.name for s in energy.oracles],
    }


def _json_ready(summary: Mapping[str, Any]) -> dict[str, Any]:
    """NaN (no label, no number) and any other non-finite number as JSON null, so that
    ``summary.json`` is strict JSON."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v
            for k, v in summary.items()}


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """The summary of a run as a short Markdown page."""
    def num(key: str, fmt: str) -> str:
        value = summary[key]
        return "n/a" if isinstance(value, float) and math.isnan(value) else format(value, fmt)

    return "\n".join([
        "# greenloc run", "",
        f"- {summary['plays']} plays, {summary['windows']} windows "
        f"({summary['seconds']:.0f} s), {summary['labelled_windows']} labelled",
        f"- accuracy (labelled windows in the right location): {num('accuracy', '.1%')}",
        f"- mean distance error: system {num('error_m', '.2f')} m, re-estimated model on RSS "
        f"alone {num('error_rss_m', '.2f')} m, static Control {num('control_error_m', '.2f')} m",
        f"- oracles on {summary['oracle_seconds']:.0f} s ({summary['oracle_share']:.0%} of the "
        "time)",
        *([f"- bootstrap (before these plays): {summary['bootstrap']['plays']} plays with the "
           f"oracles on ({summary['bootstrap']['oracle_seconds']:.0f} s, "
           f"{summary['bootstrap']['energy_j']:.0f} J); evidence windows "
           f"{summary['bootstrap']['windows']}"] if "bootstrap" in summary else []),
        f"- the user's corrections: {summary['corrected_windows']} windows, "
        f"{summary['corrected_windows_learned']} learned from",
        f"- energy {summary['energy_j']:.0f} J ({summary['mean_power_w']:.2f} W on average); "
        f"always on {summary['energy_always_on_j']:.0f} J, never on "
        f"{summary['energy_rss_only_j']:.0f} J: {summary['saved_vs_always_on_pct']:.1f} % saved "
        "against always on", ""])


def _from_window(rec: Recording, start: int) -> Recording:
    """The recording from window ``start`` on."""
    def cut(d: Mapping[str, Any]) -> dict[str, Any]:
        return {k: v[start:] for k, v in d.items()}

    return replace(rec, window_start_s=rec.window_start_s[start:], rss_dbm=rec.rss_dbm[start:],
                   labels=rec.labels[start:], oracle_labels=cut(rec.oracle_labels),
                   weak_labels=cut(rec.weak_labels), oracle_frames=cut(rec.oracle_frames),
                   weak_active_s=cut(rec.weak_active_s), corrections=rec.corrections[start:])


def bootstrap_plays(evidence: BootstrapEvidence, streams: Sequence[Recording],
                    deployment: Deployment) -> Iterator[tuple[int, int]]:
    """Feed the stream to ``evidence`` one play at a time, the oracles on (the
    bootstrap's plays): after each, (index of its recording in ``streams``, the window
    the play ends at)."""
    play_s = deployment.timing.play_seconds
    for i, rec in enumerate(streams):
        hard, weak = rec.hard_states(), rec.weak_states()
        for start, stop in cut_plays(rec.n_windows, deployment.timing.play_windows):
            evidence.add(rec.name, rec.rss_dbm[start:stop], hard[start:stop],
                         weak[start:stop])
            evidence.play_done(play_s)
            yield i, stop


def bootstrap_stream(deployment: Deployment, streams: Sequence[Recording],
                     settings: Settings, rule: BootstrapRule
                     ) -> tuple[ModelFolder, list[Recording], dict[str, Any]]:
    """The live service's bootstrap over the stream (``greenloc serve`` without a model):
    its plays with the oracles on, until ``rule`` says every oracle-covered location has
    its evidence; the first model fitted from them (no labels), the stream after them,
    and what the bootstrap took."""
    evidence = BootstrapEvidence(deployment.n_locations, settings.fit)
    covered = covered_locations(deployment.oracle_info, deployment.locations, settings.fit)
    play_s = deployment.timing.play_seconds
    for i, stop in bootstrap_plays(evidence, streams, deployment):
        if not rule.done(evidence.counts, covered, evidence.seconds):
            continue
        fitted = evidence.fit(deployment.coords_m, deployment.ap_positions_m)
        localiser = AdaptiveLocaliser(fitted.model, deployment.coords_m,
                                      method=settings.method.build())
        energy = deployment_energy_model(deployment.oracles, len(deployment.ap_names))
        seconds = [play_s] * evidence.plays
        rec = streams[i]
        rest = ([_from_window(rec, stop)] if stop < rec.n_windows else []) + \
            list(streams[i + 1:])
        if not rest:
            break
        info = {"plays": evidence.plays, "oracle_seconds": evidence.seconds,
                "energy_j": float(play_energy(energy, seconds, seconds).total_j.sum()),
                "windows": evidence.windows(deployment.locations, covered)}
        return ModelFolder(localiser, fitted.weak_table, {}), rest, info
    raise GreenlocError(f"the bootstrap ({rule.min_windows} windows per oracle-covered "
                        f"location, at most {rule.max_seconds:g} s) did not end before the "
                        "stream's last play: nothing left to run")


def run_command(deployment_file: str | Path, stream_dirs: Sequence[str | Path],
                out_dir: str | Path, *, train_dirs: Sequence[str | Path] = (),
                model_dir: str | Path | None = None, policy: str | None = None,
                overrides: Mapping[str, Any] | None = None, progress: bool = True,
                bootstrap: BootstrapRule | None = None,
                always_on: Sequence[str] = ()) -> RunResult:
    """``greenloc run``: fit (``train_dirs``), load (``model_dir``) or bootstrap
    (``bootstrap``: :func:`bootstrap_stream`) the model, run the stream (after the
    bootstrap's plays), write ``windows.csv``, ``plays.csv``, ``summary.json``,
    ``summary.md`` and the ``config.toml`` used into ``out_dir``. The oracles
    ``always_on`` are never switched (the live service's ``[live] exclude``): their
    energy is booked always on."""
    if (bool(train_dirs) + (model_dir is not None) + (bootstrap is not None)) != 1:
        raise GreenlocError("give one of --train recordings, --model (a folder written by "
                            "greenloc fit) or --bootstrap, not both")
    deployment = read_deployment(deployment_file).never_switching(always_on)
    settings = deployment_settings(deployment, deployment_file,
                                   {**dict(overrides or {}), "policy": policy})
    streams = read_recordings(deployment, stream_dirs, labelled=False,
                              what="stream recording (--stream)")
    booted: dict[str, Any] | None = None
    if model_dir is not None:
        model = load_model(model_dir, deployment, settings, deployment_file)
    elif bootstrap is not None:
        model, streams, booted = bootstrap_stream(deployment, streams, settings, bootstrap)
    else:
        train = read_recordings(deployment, train_dirs, what="training recording (--train)")
        model = fit_model(deployment, train, settings)
    play_windows = deployment.timing.play_windows
    total = sum(len(cut_plays(r.n_windows, play_windows)) for r in streams)
    with tqdm(total=total, desc="run", unit="play", disable=not progress,
              dynamic_ncols=True) as bar:
        result = run_stream(deployment, model, streams, settings,
                            oracles_on_before=booted is not None,
                            on_play=lambda: bar.update(1))
    if booted is not None:
        result.summary["bootstrap"] = booted
    out = Path(out_dir)
    saved = {"run": {**_ran_doc(settings, model if model_dir is not None else None),
                     "deployment": str(deployment_file),
                     "train": [str(p) for p in train_dirs],
                     "model": None if model_dir is None else str(model_dir),
                     "stream": [str(p) for p in stream_dirs]}}
    saved["run"] = {k: v for k, v in saved["run"].items() if v is not None}
    write_text(out / "config.toml", tomli_w.dumps(saved))
    write_csv(out / "windows.csv", result.windows)
    write_csv(out / "plays.csv", result.plays)
    write_text(out / "summary.json", json.dumps(_json_ready(result.summary), indent=2,
                                                sort_keys=True, allow_nan=False) + "\n")
    write_text(out / "summary.md", summary_markdown(result.summary))
    return result
