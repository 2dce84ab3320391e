"""The peers' locations, fitted once per training set of a validation study.

A peer classifies each window on its own (:mod:`greenloc.experiments.peers`), so
what a run needs of it is its location for every window of the run's test stream:
that depends only on the run's training sequences and the study seed, not on the
run, its scenario, its update method or its policies. A study therefore fits each
distinct training set's peers once (one task each, :class:`PeerFit`, saved and
resumed like the runs) and hands every run the locations of its test sequences
(:class:`PeerLabels`), a few bytes a window, instead of each run (and each worker
process) fitting the random forest again.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.experiments.peers import fit_peers
from greenloc.experiments.runner import run_tasks
from greenloc.experiments.store import ResultStore
from greenloc.home.stream import SequenceStream, StreamSequence
from greenloc.records import PEER_NAMES

IntArray = NDArray[np.int64]

_SORT_BY = ["seed", "train", "sequence", "window"]
_TRAIN_SEP = ","


class Recordings(Protocol):
    """What the peers are fitted on and locate: a study's labelled sequences
    (:class:`greenloc.experiments.validation.ValidationData`)."""

    @property
    def sequences(self) -> tuple[StreamSequence, ...]: ...

    @property
    def locations(self) -> tuple[str, ...]: ...

    def by_name(self, names: Sequence[str]) -> list[StreamSequence]: ...


@dataclass(frozen=True)
class PeerFit:
    """One training set's peers: fitted on ``train``, they locate every window of the
    data's other sequences (those a run with this training set can stream)."""

    train: tuple[str, ...]
    seed: int

    @property
    def key(self) -> str:
        """Stable file name of the task's locations (``peers-s0-00001-00002-00003``)."""
        return f"peers-s{self.seed}-" + "-".join(self.train)

    def __call__(self, shared: Recordings) -> pd.DataFrame:
        """Each peer's location per window of the sequences outside the training set."""
        train = shared.by_name(self.train)
        peers = fit_peers([s.rss_dbm for s in train], [s.labels for s in train],
                          len(shared.locations), seed=self.seed)
        frames = []
        for s in shared.sequences:
            if s.name in self.train:
                continue
            frame = pd.DataFrame({"seed": self.seed, "train": _TRAIN_SEP.join(self.train),
                                  "sequence": s.name,
                                  "window": np.arange(s.n_windows, dtype=np.int32)})
            for name in peers.names:
                frame[name] = peers.predict(name, s.rss_dbm).astype(np.int16)
            frames.append(frame)
        return pd.concat(frames, ignore_index=True)


class PeerLabels:
    """Each peer's location per window of each sequence, by training set and seed.

    Build it with :func:`fit_study_peers` (a study's tasks) or :meth:`from_frame`;
    :meth:`of_stream` gives a run its plays' locations.
    """

    def __init__(self, located: Mapping[tuple[tuple[str, ...], int],
                                        Mapping[str, Mapping[str, IntArray]]]) -> None:
        self._located = {key: {seq: dict(by_peer) for seq, by_peer in by_sequence.items()}
                         for key, by_sequence in located.items()}

    @classmethod
    def from_frame(cls, frame: pd.DataFrame) -> PeerLabels:
        """The locations of :class:`PeerFit` tasks' frames, concatenated."""
        located: dict[tuple[tuple[str, ...], int], dict[str, dict[str, IntArray]]] = {}
        for (seed, train, sequence), rows in frame.groupby(["seed", "train", "sequence"],
                                                           sort=False):
            rows = rows.sort_values("window", kind="stable")
            by_sequence = located.setdefault((tuple(str(train).split(_TRAIN_SEP)), int(seed)),
                                             {})
            by_sequence[str(sequence)] = {name: rows[name].to_numpy(dtype=np.int64)
                                          for name in PEER_NAMES}
        return cls(located)

    @property
    def training_sets(self) -> list[tuple[tuple[str, ...], int]]:
        """The (training sequences, seed) pairs held."""
        return list(self._located)

    def of_stream(self, train: Sequence[str], seed: int,
                  stream: SequenceStream) -> dict[str, list[IntArray]]:
        """Each peer's locations of every play of ``stream`` (one array per play), the
        peers fitted on ``train`` with ``seed``."""
        by_sequence = self._located.get((tuple(train), int(seed)))
        if by_sequence is None:
            raise GreenlocError(f"no peers fitted on {', '.join(train)} (seed {seed}) in this "
                                "study's peer locations")
        out: dict[str, list[IntArray]] = {name: [] for name in PEER_NAMES}
        for info in stream.infos:
            located = by_sequence.get(info.sequence)
            if located is None:
                raise GreenlocError(f"no peer locations of sequence {info.sequence} for the "
                                    f"peers fitted on {', '.join(train)}")
            for name in PEER_NAMES:
                out[name].append(located[name][info.start:info.stop])
        return out


def study_fits(training_sets: Iterable[tuple[Sequence[str], int]]) -> list[PeerFit]:
    """One task per distinct (training sequences, seed), in a stable order."""
    distinct = sorted({(tuple(train), int(seed)) for train, seed in training_sets})
    return [PeerFit(train, seed) for train, seed in distinct]


def fit_study_peers(fits: Sequence[PeerFit], data: Recordings, out_dir: str | Path,
                    saved: dict[str, Any], *, workers: int | None = None,
                    dask_scheduler: str | None = None, progress: bool = True,
                    inputs: Mapping[str, str] | None = None) -> PeerLabels:
    """Run (or resume) the peers' fits into ``out_dir`` and return their locations.

    ``saved`` is the identity of the data they are fitted on (what windows the data and
    labels them): resuming on other data is refused.
    """
    store = ResultStore(out_dir, saved, inputs=inputs)
    keys = run_tasks(fits, store, shared=data, workers=workers, dask_scheduler=dask_scheduler,
                     progress=progress, description="peers")
    return PeerLabels.from_frame(store.gather(keys, _SORT_BY))
