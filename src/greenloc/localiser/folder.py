"""A model folder: what ``greenloc fit`` writes and every driver starts from.

A model folder holds ``localiser.npz`` (the localiser's state file,
:func:`~greenloc.localiser.state.save_state`), ``weak_table.npy`` (the weak
sensors' observation model, when there is one) and ``model.toml`` (the
locations and access points it was fitted for, the window and play lengths it was
fitted at, where from, the settings).
:func:`load_model_folder` reads it whole and checks it against the deployment
that is to use it: the same locations in the same order, the same access points,
the same coordinates, the same oracles and the same window and play lengths (when
``model.toml`` records them: folders written before it did are read without that
check, as nothing in them says what they were fitted at), a state file whose every field
is valid (:func:`~greenloc.localiser.state.load_state`), and a weak table present
when ``model.toml`` says there is one, of the right shape, of finite
log-probabilities whose columns sum to one. The variance floor ``min_std_db`` the
state file holds is the one the model was fitted at: ``[settings]`` must not say
another, and one without it gets it from the state file (what the drivers record as
what ran).
"""

from __future__ import annotations

import tomllib
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import ArrayLike, NDArray

from greenloc.atomic import write_text, write_with
from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.localiser.core import AdaptiveLocaliser
from greenloc.localiser.fitting import LocationEvidence
from greenloc.localiser.state import STATE_FILE, LocaliserState, load_state, save_state

FloatArray = NDArray[np.float64]

WEAK_TABLE_FILE = "weak_table.npy"
MODEL_INFO_FILE = "model.toml"
_COORD_TOL_M = 1e-9
_WEAK_SUM_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class ModelFolder:
    """A model folder's contents.

    Attributes
    ----------
    localiser : AdaptiveLocaliser
        The localiser to start from.
    weak_table : ndarray (N, N) or None
        The weak sensors' log-likelihood table (row = the reported location).
    info : dict
        ``model.toml``: ``[model]`` (``locations``, ``access_points``, what it was
        fitted on) and the settings it was fitted with.
    """

    localiser: AdaptiveLocaliser
    weak_table: FloatArray | None
    info: dict[str, Any] = field(default_factory=dict)


def save_model_folder(out_dir: str | Path, folder: ModelFolder) -> Path:
    """Write ``folder`` into ``out_dir`` (each file atomically); return the folder path."""
    out = Path(out_dir)
    save_state(out / STATE_FILE, LocaliserState(folder.localiser))
    weak = out / WEAK_TABLE_FILE
    if folder.weak_table is not None:
        table = folder.weak_table
        write_with(weak, lambda fh: np.save(fh, table, allow_pickle=False), binary=True)
    else:
        weak.unlink(missing_ok=True)
    info = dict(folder.info)
    info["model"] = {**dict(info.get("model", {})),
                     "weak_table": folder.weak_table is not None}
    write_text(out / MODEL_INFO_FILE, tomli_w.dumps(info))
    return out


OracleInfo = tuple[str, str, Sequence[str]]
"""An oracle as ``model.toml`` lists it: name, kind (``hard`` or ``weak``), covers."""


def oracles_info(oracles: Sequence[OracleInfo]) -> list[dict[str, Any]]:
    """The ``[[model.oracles]]`` entries of ``model.toml`` for ``oracles``."""
    return [{"name": n, "kind": k, "covers": list(c)} for n, k, c in oracles]


def evidence_info(locations: Sequence[str], evidence: Sequence[LocationEvidence]
                  ) -> list[dict[str, Any]]:
    """The ``[model] evidence`` entries of ``model.toml``: per location, where its
    statistics came from (``labels``, ``oracles``, ``labels+oracles`` or ``prior``),
    the windows holding RSS it got from each and, where the weak-sensor audit
    measured it, the reliability of its weak reports."""
    entries = []
    for name, e in zip(locations, evidence, strict=True):
        entry: dict[str, Any] = {"location": name, "source": e.source,
                                 "label_windows": e.label_windows,
                                 "oracle_windows": round(e.oracle_windows, 1)}
        if e.weak_reliability is not None:
            entry["weak_reliability"] = round(e.weak_reliability, 3)
        entries.append(entry)
    return entries


TIMING_KEYS = ("window_seconds", "play_seconds")
"""The ``[model]`` keys of the window and play lengths (s) a model was fitted at."""


def timing_info(window_seconds: float, play_seconds: float) -> dict[str, float]:
    """The ``[model]`` entries of ``model.toml`` for a fit at ``window_seconds`` windows
    and ``play_seconds`` plays (the deployment's ``[timing]``)."""
    return {"window_seconds": float(window_seconds), "play_seconds": float(play_seconds)}


def fit_info(model: GaussianHMM) -> dict[str, float]:
    """The ``[model.fit]`` table of ``model.toml``: the transition smoothing, hearing
    prior and variance prior ``model`` was fitted with (the fit from labels and the
    fit from the oracles use different ones, ``docs/format.md``)."""
    settings = model.settings()
    return {k: settings[k] for k in ("smoothing", "hear_prior", "std_prior")}


def load_model_folder(model_dir: str | Path, *, locations: Sequence[str],
                      ap_names: Sequence[str], coords_m: ArrayLike | None = None,
                      oracles: Sequence[OracleInfo] | None = None,
                      timing: tuple[float, float] | None = None) -> ModelFolder:
    """Read a model folder for a deployment of ``locations`` and ``ap_names`` (and
    ``coords_m``, ``oracles`` and ``timing``, its ``(window_seconds, play_seconds)``,
    when given), refusing one fitted for anything else."""
    base = Path(model_dir)
    if not base.is_dir():
        raise GreenlocError(f"{base}: model folder not found (write one with greenloc fit)")
    info = _read_info(base / MODEL_INFO_FILE)
    _check_names(base, info, "locations", locations)
    _check_names(base, info, "access_points", ap_names)
    if oracles is not None:
        _check_oracles(base, info, oracles)
    if timing is not None:
        _check_timing(base, info, timing)
    state = base / STATE_FILE
    if state.is_file() and not zipfile.is_zipfile(state):
        raise GreenlocError(f"{state}: not a localiser state file (an .npz archive, which "
                            "greenloc fit writes); fit the model again")
    localiser = load_state(state).localiser
    if localiser.n_states != len(locations) or localiser.model.n_aps != len(ap_names):
        raise GreenlocError(
            f"{base / STATE_FILE}: the model has {localiser.n_states} locations and "
            f"{localiser.model.n_aps} APs, the deployment {len(locations)} and "
            f"{len(ap_names)}: fit it for this deployment")
    if coords_m is not None:
        coords = np.asarray(coords_m, dtype=np.float64)
        if coords.shape != localiser.coords_m.shape or \
                not np.allclose(coords, localiser.coords_m, rtol=0, atol=_COORD_TOL_M):
            raise GreenlocError(f"{base / STATE_FILE}: the model's location coordinates "
                                "differ from the deployment's; fit it for this deployment")
    weak = _read_weak_table(base, info, len(locations))
    return ModelFolder(localiser, weak, _with_fitted_floor(base, info, localiser))


def _read_info(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise GreenlocError(f"{path}: missing; a model folder holds the {MODEL_INFO_FILE} "
                            "that greenloc fit writes (fit the model again)")
    try:
        info = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise GreenlocError(f"{path}: not a readable model description ({exc})") from None
    if not isinstance(info.get("model"), Mapping):
        raise GreenlocError(f"{path}: no [model] table; fit the model again")
    return info


def _check_names(base: Path, info: Mapping[str, Any], key: str,
                 expected: Sequence[str]) -> None:
    got = info["model"].get(key)
    if got is None:
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: [model] lacks {key}; fit the model "
                            "again")
    if not isinstance(got, list) or not all(isinstance(n, str) for n in got):
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: [model] {key} must be a list of "
                            f"names, got {got!r}; fit the model again")
    if list(got) != list(expected):
        what = key.replace("_", " ")
        if sorted(map(str, got)) == sorted(expected):
            detail = f"the same {what} in another order ({', '.join(map(str, got))})"
        else:
            detail = f"{what} {', '.join(map(str, got))}"
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: the model was fitted for {detail}; "
                            f"the deployment has {', '.join(expected)}: fit it for this "
                            "deployment")


def _check_oracles(base: Path, info: Mapping[str, Any], oracles: Sequence[OracleInfo]
                   ) -> None:
    got = info["model"].get("oracles")
    if got is None:
        return  # a folder written before model.toml listed the oracles
    expected = oracles_info(oracles)

    def text(entries: Any) -> str:
        try:
            return ", ".join(f"{e['name']} ({e['kind']}: {', '.join(e['covers'])})"
                             for e in entries) or "none"
        except (TypeError, KeyError):
            return repr(entries)

    if not isinstance(got, list) or [dict(e) if isinstance(e, Mapping) else e
                                     for e in got] != expected:
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: the model was fitted for the oracles "
                            f"{text(got)}; the deployment has {text(expected)}: fit it for "
                            "this deployment")


def _check_timing(base: Path, info: Mapping[str, Any], timing: tuple[float, float]) -> None:
    """The deployment's ``[timing]`` against the lengths the model was fitted at (a
    model fitted at 1 s windows decodes 0.5 s windows with the wrong transitions)."""
    for key, expected in zip(TIMING_KEYS, timing, strict=True):
        got = info["model"].get(key)
        if got is None:
            continue  # a folder written before model.toml recorded the timing
        if isinstance(got, bool) or not isinstance(got, int | float):
            raise GreenlocError(f"{base / MODEL_INFO_FILE}: [model] {key} must be a number "
                                f"of seconds, got {got!r}; fit the model again")
        if float(got) != float(expected):
            raise GreenlocError(f"{base / MODEL_INFO_FILE}: the model was fitted at [model] "
                                f"{key} = {float(got)!r}, the deployment's [timing] has "
                                f"{key} = {float(expected)!r}: fit it for this deployment's "
                                "timing")


def _with_fitted_floor(base: Path, info: dict[str, Any], localiser: AdaptiveLocaliser
                       ) -> dict[str, Any]:
    """``info`` whose ``[settings] min_std_db`` is the variance floor the state file
    holds (added where ``[settings]`` lacks it); one that says another is refused."""
    floor = localiser.model.min_std_db
    settings = info.get("settings", {})
    if not isinstance(settings, Mapping):
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: [settings] must be a table, got "
                            f"{settings!r}; fit the model again")
    said = settings.get("min_std_db", floor)
    if isinstance(said, bool) or not isinstance(said, int | float) or float(said) != floor:
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: [settings] min_std_db = {said!r}, but "
                            f"{base / STATE_FILE} was fitted at min_std_db = {floor!r}: the "
                            "folder was edited or mixed from two fits; fit the model again")
    return {**info, "settings": {**settings, "min_std_db": floor}}


def _read_weak_table(base: Path, info: Mapping[str, Any], n_states: int) -> FloatArray | None:
    path = base / WEAK_TABLE_FILE
    expected = info["model"].get("weak_table", False)
    if not isinstance(expected, bool):
        raise GreenlocError(f"{base / MODEL_INFO_FILE}: [model] weak_table must be true or "
                            f"false, got {expected!r}; fit the model again")
    if not path.exists():
        if expected:
            raise GreenlocError(f"{path}: missing, although {MODEL_INFO_FILE} says the model "
                                "has a weak sensors' table; fit the model again")
        return None
    if not path.is_file():
        raise GreenlocError(f"{path}: not a file (the weak sensors' table)")
    try:
        table = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise GreenlocError(f"{path}: not a readable table ({exc})") from None
    if not isinstance(table, np.ndarray):
        table.close()
        raise GreenlocError(f"{path}: an .npz archive, not one table (the weak sensors' "
                            "table is one .npy array); fit the model again")
    if table.shape != (n_states, n_states) or table.dtype.kind != "f":
        raise GreenlocError(f"{path}: the weak sensors' table must be ({n_states}, {n_states}) "
                            f"log-probabilities, got shape {table.shape} of {table.dtype}")
    table = np.asarray(table, dtype=np.float64)
    if not np.isfinite(table).all() or (table > 0).any():
        raise GreenlocError(f"{path}: the weak sensors' table must hold finite "
                            "log-probabilities (<= 0)")
    sums = np.exp(table).sum(axis=0)
    if (np.abs(sums - 1.0) > _WEAK_SUM_TOL).any():
        col = int(np.argmax(np.abs(sums - 1.0)))
        raise GreenlocError(f"{path}: the weak sensors' table's column {col} sums to "
                            f"{sums[col]:.6g} in probability, not 1 (each column is "
                            "P(report | location))")
    return table
