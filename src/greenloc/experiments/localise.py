"""Run the adaptive localiser on one's own recordings.

Recordings are folders in the SPHERE Challenge layout (``acceleration.csv`` with
one RSS column per AP, ``location_0.csv`` room intervals for the training
recordings, optional ``video_*.csv`` camera detections and ``pir.csv``; see
``docs/sphere.md``). The training recordings fit the static model; the other
recordings, in the order given, are localised window by window while the
controller decides, play by play, whether to switch the cameras on and retrain.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from greenloc.datasets import CameraAuditWarning, Recording, load_sphere_sequence
from greenloc.datasets.stream import SequenceStream, StreamSequence
from greenloc.envs import SensingEnv
from greenloc.errors import GreenlocError
from greenloc.experiments.adaptive import controller_for, run_episode
from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.validation import fit_control, pir_table, reestimation_config
from greenloc.observations import NO_LABEL
from greenloc.seeding import AGENT_STREAM, child_rng


def load_recordings(paths: Sequence[str | Path], config: ValidationConfig, *,
                    labelled: bool) -> list[Recording]:
    """Load recording folders; training ones must carry room labels."""
    if not paths:
        raise GreenlocError("give at least one " + ("training recording (--train)" if labelled
                                                   else "recording to localise (--recording)"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CameraAuditWarning)
        return [load_sphere_sequence(p, window_s=config.window_seconds,
                                     annotator=config.annotator,
                                     audit_cameras=not config.trust_cameras,
                                     require_labels=labelled) for p in paths]


def localise(train: Sequence[Recording], recordings: Sequence[Recording],
             config: ValidationConfig, policy: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Localise ``recordings`` with a model trained on ``train``.

    Returns
    -------
    locations : DataFrame
        One row per window: ``recording, window_start_s, play, mode, location``
        (the system's output: camera-fused in S1, RSS alone in S2) and
        ``true_location`` where the recording is labelled.
    records : DataFrame
        One row per play, the environment's record (``mode``, ``oracle_seconds``,
        errors where labels exist, ...).
    """
    names = [r.name for r in recordings]
    if len(set(names)) != len(names):
        raise GreenlocError(f"recordings to localise must have distinct names, got {names}")
    house = train[0].house
    n = house.n_locations
    train_seqs = [StreamSequence.from_recording(r) for r in train]
    control = fit_control(train_seqs, n, config)
    stream = SequenceStream([StreamSequence.from_recording(r) for r in recordings],
                            config.play_windows, control, house.centroids_m,
                            weak_table=pir_table(train_seqs, n, config))
    env = SensingEnv(stream, label_mode=config.label_mode,  # type: ignore[arg-type]
                     reestimation=reestimation_config(config), keep_predictions=True)
    agent, fixed = controller_for(policy, env, agent=config.agent, alpha=config.alpha,
                                  gamma=config.gamma, epsilon=config.epsilon, tau=config.tau,
                                  seed=child_rng(config.seed, AGENT_STREAM))
    records = pd.DataFrame.from_records(run_episode(env, agent, fixed_action=fixed))
    by_name = {r.name: r for r in recordings}
    rows = []
    for info, record, predicted in zip(stream.infos, records.itertuples(), env.predictions,
                                       strict=True):
        rec = by_name[info.sequence]
        truth = rec.labels[info.start:info.stop]
        for k, state in enumerate(predicted):
            label = int(truth[k])
            rows.append((info.sequence, float(rec.window_start_s[info.start + k]),
                         int(record.play), record.mode, house.locations[int(state)],
                         house.locations[label] if label != NO_LABEL else ""))
    locations = pd.DataFrame(rows, columns=["recording", "window_start_s", "play", "mode",
                                            "location", "true_location"])
    records.insert(0, "recording", [i.sequence for i in stream.infos])
    records.insert(0, "policy", policy)
    return locations, records
