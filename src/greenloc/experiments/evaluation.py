"""Scoring against ground truth, and the reference models beside the system.

The environment and the localiser never see ground truth. This module turns an
episode's per-play ``info`` dicts into play records: the system's errors against
the plays' ``true_states``, the errors of fixed reference models (Control, the
model the system starts from and never updates; Underlying, the best model of the
family) on the same plays, and the energy the deployment spent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenloc.energy import EnergyModel, play_energy
from greenloc.errors import GreenlocError
from greenloc.geometry import distance_matrix_m, mean_distances_m
from greenloc.hmm import GaussianHMM
from greenloc.home.stream import SequenceStream
from greenloc.localiser import AdaptiveLocaliser, Decoder
from greenloc.observations import NO_LABEL, Play, PlaySource
from greenloc.records import PLAY_COLUMNS, ROOM_KINDS

FloatArray = NDArray[np.float64]

REFERENCE_COLUMNS = {"control": "err_control_m", "underlying": "err_underlying_m"}
"""The record column of each reference model."""
ACCURACY_COLUMNS = {"control": "acc_control", "underlying": "acc_underlying"}
"""The room-accuracy column of each reference model (records that score accuracy)."""
SYSTEM_ACCURACY = ("acc_reinforced", "acc_reinforced_rss")
"""The room-accuracy columns of the system's output and of its model on RSS alone."""
_PREDICTION = {"acc_reinforced": "predicted", "acc_reinforced_rss": "predicted_rss"}
"""The step info each system accuracy column scores."""

Predictor = Callable[[FloatArray], NDArray[np.int64]]
"""A per-window peer: a play's RSS (T, M) -> a location per window (T,)."""


def peer_columns(name: str) -> tuple[str, str]:
    """The error and accuracy columns of peer ``name``."""
    return f"err_{name}_m", f"acc_{name}"


def room_accuracy(predicted: NDArray[np.int64], truth: NDArray[np.int64]) -> float:
    """Share of the labelled steps (``truth != NO_LABEL``) whose location is right; NaN
    when no step is labelled."""
    labelled = truth != NO_LABEL
    n = int(labelled.sum())
    return math.nan if n == 0 else float((predicted[labelled] == truth[labelled]).sum() / n)


def room_kinds(locations: Sequence[str], hard_rooms: Sequence[str],
               weak_rooms: Sequence[str]) -> NDArray[np.int64]:
    """What covers each location, as an index into :data:`~greenloc.records.ROOM_KINDS`:
    0 a camera (a hard oracle), 1 only weak sensors, 2 nothing."""
    hard, weak = set(hard_rooms), set(weak_rooms)
    unknown = sorted((hard | weak) - set(locations))
    if unknown:
        raise GreenlocError(f"oracles cover unknown location(s) {unknown}")
    return np.array([0 if loc in hard else 1 if loc in weak else 2 for loc in locations],
                    dtype=np.int64)


def accuracy_by_kind(predicted: NDArray[np.int64], truth: NDArray[np.int64],
                     kinds: NDArray[np.int64], column: str) -> dict[str, float]:
    """``column``'s room accuracy on the steps whose true room is of each kind
    (``<column>_<kind>``, NaN without such a step)."""
    kind_of_step = np.where(truth != NO_LABEL, kinds[np.maximum(truth, 0)], -1)
    return {f"{column}_{kind}": room_accuracy(predicted, np.where(kind_of_step == k, truth,
                                                                  NO_LABEL))
            for k, kind in enumerate(ROOM_KINDS)}


def labelled_by_kind(truth: NDArray[np.int64], kinds: NDArray[np.int64]) -> dict[str, int]:
    """Labelled steps whose true room is of each kind (``n_labelled_<kind>``)."""
    labelled = truth[truth != NO_LABEL]
    counts = np.bincount(kinds[labelled], minlength=len(ROOM_KINDS))
    return {f"n_labelled_{kind}": int(counts[k]) for k, kind in enumerate(ROOM_KINDS)}


EnergyOfRun = Callable[[Sequence[Mapping[str, Any]]], Mapping[str, FloatArray]]
"""Energy columns (one array per column, one value per play) of a run's infos."""


@dataclass(frozen=True, eq=False)
class ReferenceErrors:
    """The errors of the reference models on each play of one source, computed once.

    Reference models never learn, so their error on a play depends only on the
    play's RSS: one :class:`ReferenceErrors` serves every controller run over the
    same plays (other policies; other oracle coverages of a simulated deployment,
    whose plays differ only in their oracle labels). Build it with
    :meth:`compute`.

    Attributes
    ----------
    errors_m : dict of str to ndarray (n_plays,)
        Record column (``err_control_m``, ``err_underlying_m``; with accuracy also
        ``acc_control``, ``acc_underlying``; and each peer's two columns) -> value per
        play (metres, or a share of windows; NaN where the model is unknown or the
        play has no label).
    accuracy : bool
        Whether the records score room accuracy too: then :func:`score_episode`
        adds the system's accuracy columns (:data:`SYSTEM_ACCURACY`).
    room_kinds : ndarray (N,) or None
        What covers each location (:func:`room_kinds`): with it, the records score
        room accuracy by kind too (Control here, the system in :func:`score_episode`).
    """

    errors_m: dict[str, FloatArray]
    accuracy: bool = False
    room_kinds: NDArray[np.int64] | None = None

    @classmethod
    def compute(cls, source: PlaySource,
                models: Mapping[str, GaussianHMM | Sequence[GaussianHMM] | None],
                n_plays: int, *, decoder: Decoder = "map", accuracy: bool = False,
                peers: Mapping[str, Predictor] | None = None,
                room_kinds: NDArray[np.int64] | None = None) -> ReferenceErrors:
        """Decode plays ``0 .. n_plays - 1`` of ``source`` with each reference model.

        ``models`` maps ``"control"`` and ``"underlying"`` to a model, to one model
        per play (a reference fitted on each play's own recording), or to None where
        it is not known. ``accuracy`` adds the room-accuracy columns; ``peers`` maps a
        peer's name to its per-window predictor, scored on the same plays (both its
        columns, :func:`peer_columns`). ``room_kinds`` (with ``accuracy``) adds the
        room accuracy by kind of room (:data:`~greenloc.records.ROOM_KIND_COLUMNS`).
        """
        unknown = sorted(set(models) - set(REFERENCE_COLUMNS))
        if unknown:
            raise GreenlocError(f"unknown reference model(s) {unknown}; known: "
                                f"{', '.join(REFERENCE_COLUMNS)}")
        plays = [source.play(i) for i in range(n_plays)]
        truths = [p.true_states for p in plays]
        errors: dict[str, FloatArray] = {}
        for name, column in REFERENCE_COLUMNS.items():
            given = models.get(name)
            if given is None:
                errors[column] = np.full(n_plays, math.nan)
                if accuracy:
                    errors[ACCURACY_COLUMNS[name]] = np.full(n_plays, math.nan)
                continue
            per_play = [given] * n_plays if isinstance(given, GaussianHMM) else list(given)
            if len(per_play) != n_plays:
                raise GreenlocError(f"{name}: {len(per_play)} models for {n_plays} plays")
            unique = {id(m): m for m in per_play}
            refs = {key: AdaptiveLocaliser(m, source.state_coords_m, decoder=decoder)
                    for key, m in unique.items()}
            predicted = [refs[id(m)].localise(p.rss_dbm)[0]
                         for m, p in zip(per_play, plays, strict=True)]
            distances = next(iter(refs.values())).distances_m
            errors[column] = mean_distances_m(distances, predicted, truths)
            if accuracy:
                errors[ACCURACY_COLUMNS[name]] = np.array([
                    room_accuracy(pred, p.true_states)
                    for pred, p in zip(predicted, plays, strict=True)])
            if accuracy and room_kinds is not None and name == "control":
                by_kind = [{**labelled_by_kind(p.true_states, room_kinds),
                            **accuracy_by_kind(pred, p.true_states, room_kinds, "acc_control")}
                           for pred, p in zip(predicted, plays, strict=True)]
                errors.update({key: np.array([row[key] for row in by_kind])
                               for key in by_kind[0]})
        if peers:
            distances = distance_matrix_m(source.state_coords_m)
            # a peer classifies each window on its own: all the plays' windows in one call
            ends = np.cumsum([p.n_steps for p in plays])[:-1]
            windows = np.concatenate([p.rss_dbm for p in plays])
            for name, predict in peers.items():
                err_col, acc_col = peer_columns(name)
                predicted = np.split(np.asarray(predict(windows), dtype=np.int64), ends)
                errors[err_col] = mean_distances_m(distances, predicted, truths)
                errors[acc_col] = np.array([room_accuracy(pred, p.true_states)
                                            for pred, p in zip(predicted, plays, strict=True)])
        return cls(errors, accuracy, room_kinds if accuracy else None)

    @property
    def n_plays(self) -> int:
        """Number of plays covered."""
        return len(next(iter(self.errors_m.values())))

    @cached_property
    def _rows(self) -> list[dict[str, float]]:
        columns = list(self.errors_m)
        return [dict(zip(columns, map(float, values), strict=True))
                for values in zip(*self.errors_m.values(), strict=True)]

    def of_play(self, index: int) -> dict[str, float]:
        """The reference errors of play ``index``."""
        if not 0 <= index < self.n_plays:
            raise GreenlocError(f"no reference errors for play {index} "
                                f"(computed for plays 0..{self.n_plays - 1})")
        return self._rows[index]


def n_labelled(play: Play) -> int:
    """Steps of ``play`` with a ground-truth label."""
    return int((play.true_states != NO_LABEL).sum())


def stream_columns(stream: SequenceStream, index: int) -> dict[str, Any]:
    """Where play ``index`` of a recorded stream comes from (the stream columns of a
    record, :data:`greenloc.records.STREAM_COLUMNS`)."""
    info = stream.infos[index]
    return {"fraction": info.fraction, "sequence": info.sequence, "position": info.position,
            "n_windows": info.stop - info.start, "n_labelled": n_labelled(stream.play(index))}


def score_episode(infos: Sequence[Mapping[str, Any]], source: PlaySource,
                  distances_m: FloatArray, references: ReferenceErrors | None = None,
                  energy: EnergyOfRun | None = None) -> list[dict[str, Any]]:
    """Play records (the columns of :data:`greenloc.records.PLAY_COLUMNS`) of an episode.

    ``infos`` are the environment's step infos in play order; the plays' ground
    truth comes from ``source``. Without ``references`` the reference errors are
    NaN; without ``energy`` the energy columns are NaN (no power model given).
    """
    energy_columns = dict(energy(infos)) if energy is not None else {}
    truths = [source.play(int(info["play"])).true_states for info in infos]
    errors = {column: mean_distances_m(distances_m, [info[key] for info in infos], truths)
              for column, key in (("err_reinforced_m", "predicted"),
                                  ("err_reinforced_rss_m", "predicted_rss"))}
    rows = []
    for k, (info, truth) in enumerate(zip(infos, truths, strict=True)):
        row: dict[str, Any] = {c.name: info[c.name] for c in PLAY_COLUMNS if c.name in info}
        row["err_reinforced_m"] = float(errors["err_reinforced_m"][k])
        row["err_reinforced_rss_m"] = float(errors["err_reinforced_rss_m"][k])
        if references is not None and references.accuracy:
            for column in SYSTEM_ACCURACY:
                predicted = np.asarray(info[_PREDICTION[column]])
                row[column] = room_accuracy(predicted, truth)
                if references.room_kinds is not None:
                    row.update(accuracy_by_kind(predicted, truth, references.room_kinds,
                                                column))
        if references is not None:
            row.update(references.of_play(int(info["play"])))
        else:
            row.update({column: math.nan for column in REFERENCE_COLUMNS.values()})
        for column in ("energy_j", "energy_always_on_j", "energy_rss_only_j"):
            values = energy_columns.get(column)
            row[column] = math.nan if values is None else float(values[k])
        rows.append(row)
    return rows


def energy_of_run(model: EnergyModel, *, oracles_on_before: bool = False) -> EnergyOfRun:
    """The energy columns of a run's plays under ``model``: the system's energy, and
    the same plays with the oracles always on and never on (the two baselines);
    ``oracles_on_before``: the oracles were on before the first play (no switch-on
    then, :func:`~greenloc.energy.play_energy`)."""
    def columns(infos: Sequence[Mapping[str, Any]]) -> dict[str, FloatArray]:
        play_s = np.array([float(i["play_seconds"]) for i in infos])
        oracle_s = np.array([float(i["oracle_seconds"]) for i in infos])
        before = oracles_on_before
        return {"energy_j": play_energy(model, play_s, oracle_s,
                                        oracles_on_before=before).total_j,
                "energy_always_on_j": play_energy(model, play_s, play_s,
                                                  oracles_on_before=before).total_j,
                "energy_rss_only_j": play_energy(model, play_s, np.zeros_like(play_s)).total_j}

    return columns
