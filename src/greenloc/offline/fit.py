"""``greenloc fit``: the starting model of a home from its recordings.

A home is described by its ``deployment.toml`` and recordings in the documented
folder format (:mod:`greenloc.home.deployment`, :mod:`greenloc.home.folder`; see
``docs/format.md``). ``fit`` learns the initial model from recordings, from their
labels where they have them and from the oracles' evidence (cameras, motion sensors,
the user's corrections) where they do not, and writes a model folder
(:mod:`greenloc.localiser.folder`). The deployment's ``[controller]`` and ``[method]``
tables are read with the one parser the live service uses
(:func:`greenloc.controller.read_settings`); nothing here is specific to the SPHERE
study.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenloc.controller import Settings, read_settings, start_from
from greenloc.controller.settings import FIT_RANGES
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment, read_deployment
from greenloc.home.folder import read_recording
from greenloc.home.recording import Recording
from greenloc.localiser import (
    AdaptiveLocaliser,
    LocationEvidence,
    ModelFolder,
    fit_starting_model,
    load_model_folder,
    save_model_folder,
)
from greenloc.localiser.folder import (
    MODEL_INFO_FILE,
    evidence_info,
    fit_info,
    oracles_info,
    timing_info,
)

# ----------------------------------------------------------------------- settings


def deployment_settings(deployment: Deployment, deployment_file: str | Path,
                        overrides: Mapping[str, Any] | None = None) -> Settings:
    """The deployment's ``[controller]`` and ``[method]`` tables, then ``overrides``
    (command-line options), checked (:func:`greenloc.controller.read_settings`: an
    error names the file and its table, or the command line, whichever gave the
    value)."""
    return read_settings(deployment.controller, deployment.method,
                         f"{deployment_file}: [controller]", overrides)


# ---------------------------------------------------------------------- the model


def read_recordings(deployment: Deployment, folders: Sequence[str | Path], *,
                    labelled: bool = False, what: str) -> list[Recording]:
    """Read recording folders of ``deployment`` (distinct names; ``labelled``: each
    must have labels)."""
    if not folders:
        raise GreenlocError(f"give at least one {what}")
    recordings = [read_recording(f, deployment, require_labels=labelled) for f in folders]
    names = [r.name for r in recordings]
    if len(set(names)) != len(names):
        raise GreenlocError(f"{what}s must have distinct names, got {names}")
    return recordings


def fit_model(deployment: Deployment, train: Sequence[Recording], settings: Settings,
              info: Mapping[str, Any] | None = None) -> ModelFolder:
    """The starting model and the weak sensors' table fitted on the training recordings
    (:func:`greenloc.localiser.fit_starting_model`: from the labels where a recording
    has them, else from its oracles' evidence, the user's corrections pinning their
    windows like a camera; a location without evidence gets the path-loss prior where
    the deployment gives the APs' positions), with the settings' update method;
    ``model.toml`` records the evidence of each location."""
    start = fit_starting_model([r.rss_dbm for r in train], [r.labels for r in train],
                               [r.weak_states() for r in train], deployment.n_locations,
                               settings.fit, oracle_states=[r.hard_states() for r in train],
                               coords_m=deployment.coords_m,
                               ap_positions_m=deployment.ap_positions_m)
    localiser = AdaptiveLocaliser(start.model, deployment.coords_m,
                                  method=settings.method.build())
    doc = dict(info or {})
    doc["model"] = {**dict(doc.get("model", {})), "prior": start.prior,
                    "evidence": evidence_info(deployment.locations, start.evidence),
                    "fit": fit_info(start.model)}
    return ModelFolder(localiser, start.weak_table, doc)


def load_model(model_dir: str | Path, deployment: Deployment, settings: Settings,
               deployment_file: str | Path = "deployment.toml") -> ModelFolder:
    """A model folder for ``deployment``; its update method replaced by the settings'
    when they name one (``--method``, ``[controller] method``, ``[method]``).

    The fit settings (``min_std_db``, ``smoothing``, ``weak_model``,
    ``weak_hit_prob``) cannot apply to a model already fitted: one that the
    deployment's ``[controller]`` sets to another value than the model was fitted
    with is refused, as is a deployment whose ``[timing]`` differs from the window and
    play lengths the model was fitted at."""
    timing = deployment.timing
    folder = load_model_folder(model_dir, locations=deployment.locations,
                               ap_names=deployment.ap_names, coords_m=deployment.coords_m,
                               oracles=deployment.oracle_info,
                               timing=(timing.window_seconds, timing.play_seconds))
    _check_fitted_settings(folder.info["settings"], Path(model_dir) / MODEL_INFO_FILE)
    return start_from(folder, settings, deployment.controller,
                      f"{deployment_file}: [controller]", model_dir)


def _check_fitted_settings(fitted: Mapping[str, Any], where: Path) -> None:
    """The fit settings ``model.toml`` records, each in its range (``config.toml``
    copies them as what ran, and a deployment's key is compared with them)."""
    for key, rule in FIT_RANGES.items():
        if key in fitted:
            try:
                rule.check(key, fitted[key])
            except GreenlocError as exc:
                raise GreenlocError(f"{where}: [settings] {exc}; fit the model again") from None


def settings_doc(settings: Settings) -> dict[str, Any]:
    """The settings as ``config.toml`` and ``model.toml`` record them: their values and
    the update method's own options that are set."""
    doc: dict[str, Any] = dict(settings.values)
    own = {k: v for k, v in settings.method.options.items() if v is not None}
    if own:
        doc["method_options"] = own
    return doc


def fit_command(deployment_file: str | Path, train_dirs: Sequence[str | Path],
                out_dir: str | Path, overrides: Mapping[str, Any] | None = None) -> FitResult:
    """``greenloc fit``: fit on the recordings (labelled or not) and write the model
    folder."""
    deployment = read_deployment(deployment_file)
    settings = deployment_settings(deployment, deployment_file, overrides)
    train = read_recordings(deployment, train_dirs, what="training recording (--train)")
    info = {"model": {"deployment": deployment.name, "locations": list(deployment.locations),
                      "access_points": list(deployment.ap_names),
                      "oracles": oracles_info(deployment.oracle_info),
                      **timing_info(deployment.timing.window_seconds,
                                    deployment.timing.play_seconds),
                      "train": [str(p) for p in train_dirs]},
            "settings": settings_doc(settings)}
    model = fit_model(deployment, train, settings, info)
    folder = save_model_folder(out_dir, model)
    evidence = {e["location"]: LocationEvidence(e["label_windows"], e["oracle_windows"],
                                                e.get("weak_reliability"))
                for e in model.info["model"]["evidence"]}
    return FitResult(folder, evidence, all(r.is_labelled for r in train),
                     str(model.info["model"]["prior"]))


@dataclass(frozen=True)
class FitResult:
    """What ``fit`` wrote, the evidence it had per location, and whether every
    training recording had labels."""

    folder: Path
    evidence: dict[str, LocationEvidence]
    labelled: bool = True
    prior: str = "house-wide"
    """The prior of the locations without evidence (:data:`greenloc.localiser.PRIORS`)."""

    @property
    def windows_per_location(self) -> dict[str, int]:
        """Windows holding RSS per location, labelled and from the oracles (rounded)."""
        return {name: round(e.windows) for name, e in self.evidence.items()}

    @property
    def weak_left_out(self) -> dict[str, float]:
        """Locations whose weak reports the weak-sensor audit left out, with their
        reliability."""
        return {name: e.weak_reliability for name, e in self.evidence.items()
                if e.weak_reliability is not None and not e.weak_used}

    @property
    def unseen(self) -> list[str]:
        """Locations without evidence (no labelled window holding RSS, no oracle
        window): their emissions are the prior (:attr:`prior`), not learned."""
        return [name for name, e in self.evidence.items() if e.source == "prior"]
