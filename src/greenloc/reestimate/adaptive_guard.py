"""What keeps or refuses the adaptive update's candidates: the guard, which retries a
play's update without the weak evidence and drops it if it still makes the camera rooms
less likely, and the gate's score, how much better the adapted model forecasts the
oracle evidence than the reference (:mod:`greenloc.reestimate.adaptive`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from greenloc.geometry import NO_LABEL
from greenloc.hmm import GaussianHMM
from greenloc.reestimate.adaptive_em import weak_windows
from greenloc.reestimate.adaptive_settings import AdaptiveSettings
from greenloc.reestimate.evidence import PlayEvidence

SCORE_FLOOR = 1e-4
"""The least predictive probability a window's evidence is scored with, so that one
window the model rules out costs at most ``log(1e4)`` nats."""


@dataclass(frozen=True)
class Guard:
    """The guard of one play: the weak weights to try, in order, and the camera score a
    candidate must keep (None: every candidate is kept)."""

    weak_weights: tuple[float, ...]
    baseline: float | None
    tolerance: float

    @classmethod
    def of_play(cls, settings: AdaptiveSettings, model: GaussianHMM,
                evidence: PlayEvidence) -> Guard:
        """The guard for the update of ``model`` with one play's evidence: without the
        guard one try, at ``weak_weight``; with it a second without the weak evidence
        (if the play has some), and the camera score of ``model`` as the baseline."""
        weights = [settings.weak_weight]
        if settings.guard and settings.weak_weight > 0 and weak_windows(evidence).any():
            weights.append(0.0)  # the fallback: the cameras alone
        hard = evidence.oracle_states != NO_LABEL
        baseline = camera_score(model, evidence) if settings.guard and hard.any() else None
        return cls(tuple(weights), baseline, settings.guard_tolerance)

    def keeps(self, candidate: GaussianHMM, evidence: PlayEvidence) -> bool:
        """Whether ``candidate`` keeps the play's camera score within the tolerance."""
        return self.baseline is None or \
            camera_score(candidate, evidence) >= self.baseline - self.tolerance


def gate_score(settings: AdaptiveSettings, score: float, adapted: GaussianHMM,
               reference: GaussianHMM, evidence: PlayEvidence) -> float:
    """The gate's score after one more play: the earlier plays' share scaled by
    ``gate_forget``, plus how much better ``adapted`` forecasts the play's oracle
    evidence than ``reference``."""
    return settings.gate_forget * score + (
        evidence_score(adapted, evidence) - evidence_score(reference, evidence))


def camera_score(model: GaussianHMM, evidence: PlayEvidence) -> float:
    """Mean log posterior (RSS alone) of the camera rooms over the play's camera windows."""
    labels = evidence.oracle_states
    ok = np.flatnonzero(labels != NO_LABEL)
    post = model.predict_proba(evidence.rss_dbm)
    return float(np.log(np.maximum(post[ok, labels[ok]], 1e-300)).mean())


def evidence_score(model: GaussianHMM, evidence: PlayEvidence) -> float:
    """How well ``model`` forecasts a play's oracle evidence from its RSS alone: the mean
    over the windows an oracle speaks about of the log predictive probability of what
    it said (a camera's room; a weak sensor's report, ``log sum_s p(s | rss) L(s)`` with
    its likelihood ``L`` scaled to a maximum of 1), each floored at
    :data:`SCORE_FLOOR`; 0 for a play without such a window."""
    labels = np.asarray(evidence.oracle_states)
    hard = labels != NO_LABEL
    weak_on = weak_windows(evidence) & ~hard
    if not (hard.any() or weak_on.any()):
        return 0.0
    post = model.predict_proba(evidence.rss_dbm)
    scores = [post[hard, labels[hard]]]
    if weak_on.any():
        weak = np.asarray(evidence.weak_loglik, dtype=np.float64)[weak_on]
        likelihood = np.exp(weak - weak.max(axis=1, keepdims=True))
        scores.append((post[weak_on] * likelihood).sum(axis=1))
    return float(np.log(np.maximum(np.concatenate(scores), SCORE_FLOOR)).mean())
