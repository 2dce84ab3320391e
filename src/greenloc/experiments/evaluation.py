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

def peer_columns(name: str) -> tuple[str, str]:
    """The error and accuracy columns of peer ``name``."""
    return f"err_{name}_m", f"acc_{name}"


def room_accuracies(predicted: Sequence[NDArray[np.int64]],
                    truth: Sequence[NDArray[np.int64]]) -> FloatArray:
    """Per play ``(predicted[i], truth[i])``, the share of its labelled steps
    (``truth != NO_LABEL``) whose location is right; NaN where none is labelled."""
    play, p, t = _steps(predicted, truth)
    labelled = t != NO_LABEL
    return _shares(play, (p == t) & labelled, labelled, len(truth))


def _steps(predicted: Sequence[NDArray[np.int64]], truth: Sequence[NDArray[np.int64]]
           ) -> tuple[NDArray[np.intp], NDArray[np.int64], NDArray[np.int64]]:
    """The plays' steps end to end: each step's play, prediction and truth."""
    lengths = [len(t) for t in truth]
    play = np.repeat(np.arange(len(truth)), lengths)
    if not truth:
        return play, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return play, np.concatenate(predicted), np.concatenate(truth)


def _shares(play: NDArray[np.intp], hits: NDArray[np.bool_], counted: NDArray[np.bool_],
            n_plays: int) -> FloatArray:
    """Per play, the ``hits`` among the ``counted`` steps as a share (NaN without one)."""
    right = np.bincount(play[hits], minlength=n_plays)
    n = np.bincount(play[counted], minlength=n_plays)
    out = np.full(n_plays, math.nan)
    np.divide(right, n, out=out, where=n > 0)
    return out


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


def accuracies_by_kind(predicted: Sequence[NDArray[np.int64]],
                       truth: Sequence[NDArray[np.int64]], kinds: NDArray[np.int64],
                       column: str) -> dict[str, FloatArray]:
    """Per play, ``column``'s room accuracy on the steps whose true room is of each kind
    (``<column>_<kind>``, one array each; NaN for a play without such a step)."""
    play, p, t = _steps(predicted, truth)
    kind_of_step = np.where(t != NO_LABEL, kinds[np.maximum(t, 0)], -1)
    return {f"{column}_{kind}": _shares(play, (p == t) & (kind_of_step == k),
                                        kind_of_step == k, len(truth))
            for k, kind in enumerate(ROOM_KINDS)}


def labelled_by_kinds(truth: Sequence[NDArray[np.int64]], kinds: NDArray[np.int64]
                      ) -> dict[str, NDArray[np.int64]]:
    """Per play, its labelled steps whose true room is of each kind (``n_labelled_<kind>``,
    one array each)."""
    play, _, t = _steps(truth, truth)
    labelled = t != NO_LABEL
    kind_of_step = kinds[t[labelled]]
    return {f"n_labelled_{kind}": np.bincount(play[labelled][kind_of_step == k],
                                              minlength=len(truth)).astype(np.int64)
            for k, kind in enumerate(ROOM_KINDS)}


def _peer_plays(name: str, located: Sequence[NDArray[np.int64]],
                truths: Sequence[NDArray[np.int64]]) -> list[NDArray[np.int64]]:
    """Peer ``name``'s locations of each play, checked against the plays' lengths."""
    plays = [np.asarray(p, dtype=np.int64) for p in located]
    if [len(p) for p in plays] != [len(t) for t in truths]:
        raise GreenlocError(f"peer {name!r}: {len(plays)} plays of locations do not match "
                            f"the {len(truths)} plays scored, window for window")
    return plays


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
                peers: Mapping[str, Sequence[NDArray[np.int64]]] | None = None,
                room_kinds: NDArray[np.int64] | None = None) -> ReferenceErrors:
        """Decode plays ``0 .. n_plays - 1`` of ``source`` with each reference model.

        ``models`` maps ``"control"`` and ``"underlying"`` to a model, to one model
        per play (a reference fitted on each play's own recording), or to None where
        it is not known. ``accuracy`` adds the room-accuracy columns; ``peers`` maps a
        peer's name to its location per window of each play (one array per play, as
        :meth:`greenloc.experiments.peer_labels.PeerLabels.of_stream` gives them),
        scored on the same plays (both its columns, :func:`peer_columns`).
        ``room_kinds`` (with ``accuracy``) adds the room accuracy by kind of room
        (:data:`~greenloc.records.ROOM_KIND_COLUMNS`).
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
                errors[ACCURACY_COLUMNS[name]] = room_accuracies(predicted, truths)
            if accuracy and room_kinds is not None and name == "control":
                errors.update({key: counts.astype(np.float64)  # as floats, as every column
                               for key, counts in labelled_by_kinds(truths, room_kinds).items()})
                errors.update(accuracies_by_kind(predicted, truths, room_kinds, "acc_control"))
        if peers:
            distances = distance_matrix_m(source.state_coords_m)
            for name, located in peers.items():
                err_col, acc_col = peer_columns(name)
                predicted = _peer_plays(name, located, truths)
                errors[err_col] = mean_distances_m(distances, predicted, truths)
                errors[acc_col] = room_accuracies(predicted, truths)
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
    scores = {column: mean_distances_m(distances_m, [info[key] for info in infos], truths)
              for column, key in (("err_reinforced_m", "predicted"),
                                  ("err_reinforced_rss_m", "predicted_rss"))}
    if references is not None and references.accuracy:
        for column in SYSTEM_ACCURACY:
            predicted = [np.asarray(info[_PREDICTION[column]]) for info in infos]
            scores[column] = room_accuracies(predicted, truths)
            if references.room_kinds is not None:
                scores.update(accuracies_by_kind(predicted, truths, references.room_kinds,
                                                 column))
    rows = []
    for k, info in enumerate(infos):
        row: dict[str, Any] = {c.name: info[c.name] for c in PLAY_COLUMNS if c.name in info}
        row.update({column: float(values[k]) for column, values in scores.items()})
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
