"""The adaptive update on a real SPHERE recording (skipped without the data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from greenloc.experiments.config import ValidationConfig
from greenloc.experiments.validation import fit_train, load_validation_data
from greenloc.geometry import distance_matrix_m, mean_distance_m
from greenloc.hmm import GaussianHMM
from greenloc.home.stream import SequenceStream
from greenloc.reestimate import AdaptiveUpdate, PlayEvidence


def test_oracles_always_on_learn_a_recording(sphere_dir: Path) -> None:
    data = load_validation_data(sphere_dir)
    train = data.by_name(["00001", "00002", "00003"])  # no Study AP
    n = len(data.locations)
    config = ValidationConfig()
    start = fit_train(train, n, config)
    control = start.model
    stream = SequenceStream(data.by_name(["00007"]), 60, data.coords_m,
                            weak_table=start.weak_table)
    dist = distance_matrix_m(data.coords_m)
    plays = [stream.play(i) for i in range(stream.n_plays)]

    def error(model: GaussianHMM) -> float:
        return float(np.nanmean([mean_distance_m(dist, model.predict(p.rss_dbm), p.true_states)
                                 for p in plays]))

    def learned(method: AdaptiveUpdate) -> GaussianHMM:
        model = control
        for p in plays:
            model = method.update(model, PlayEvidence(p.rss_dbm, p.oracle_states, p.weak_loglik))
        return model

    study = control.n_aps - 1
    assert np.isnan(control.means_[:, study]).all()
    default = learned(AdaptiveUpdate())
    assert error(default) < error(control) - 0.5  # Control 1.71 m, adapted 0.80 m
    assert np.isfinite(default.means_[:, study]).all()  # three rooms heard it: learned
    gated = learned(AdaptiveUpdate(new_ap_readings=60.0))
    assert np.isnan(gated.means_[:, study]).all()  # too few readings of it: left out
    ungated = learned(AdaptiveUpdate(new_ap_rooms=1, new_ap_readings=0.0))
    assert np.isfinite(ungated.means_[:, study]).all()
