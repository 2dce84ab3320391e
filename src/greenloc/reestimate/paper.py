"""The paper's update method.

:class:`PaperUpdate` is the paper's single weighted EM step
(:func:`~greenloc.reestimate.update.weighted_update`), from the hard oracle labels
alone (``label_mode="hard"``) or from the responsibilities of the oracle-fused
posterior with the weak sensors' evidence (``label_mode="soft"``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import e_step
from greenloc.observations import hard_evidence
from greenloc.reestimate.evidence import PlayEvidence
from greenloc.reestimate.update import ReestimationConfig, weighted_update

LabelMode = Literal["hard", "soft"]
LABEL_MODES: tuple[LabelMode, ...] = ("hard", "soft")


@dataclass
class PaperUpdate:
    """The paper's weighted single EM step, from hard labels or soft responsibilities.

    Parameters
    ----------
    config : ReestimationConfig
        Oracle weight, variance floor, pseudo-counts.
    label_mode : {"hard", "soft"}
        "hard": the hard oracle labels only (a play without one changes nothing);
        "soft": the responsibilities of the oracle-fused posterior of the whole
        play, the weak sensors' evidence included (transitions from the hard labels).
    """

    config: ReestimationConfig = field(default_factory=ReestimationConfig)
    label_mode: LabelMode = "hard"
    name: ClassVar[str] = "paper"

    def __post_init__(self) -> None:
        if self.label_mode not in LABEL_MODES:
            raise GreenlocError(
                f"label_mode must be 'hard' or 'soft', got {self.label_mode!r}")

    def update(self, model: GaussianHMM, evidence: PlayEvidence) -> GaussianHMM:
        """One weighted update of ``model`` from the play's evidence."""
        if self.label_mode == "hard":
            if not evidence.has_labels:
                return model
            return weighted_update(model, evidence.rss_dbm, labels=evidence.oracle_states,
                                   config=self.config)
        fused = hard_evidence(evidence.oracle_states, model.n_states)
        if evidence.weak_loglik is not None:
            fused = fused + evidence.weak_loglik
        resp = e_step(model, evidence.rss_dbm, fused)
        return weighted_update(model, evidence.rss_dbm, responsibilities=resp,
                               transition_labels=evidence.oracle_states, config=self.config)

    @classmethod
    def from_options(cls, label_mode: LabelMode = "hard", **config: Any) -> PaperUpdate:
        """Build from flat options: ``label_mode`` and the fields of ReestimationConfig."""
        try:
            return cls(ReestimationConfig(**config), label_mode)
        except TypeError as exc:
            raise GreenlocError(f"paper update: {exc}") from None

    def options(self) -> dict[str, Any]:
        """``label_mode`` and the fields of the ReestimationConfig, flat."""
        return {"label_mode": self.label_mode, **dataclasses.asdict(self.config)}

    def get_state(self) -> dict[str, NDArray[Any]]:
        """Stateless: an empty dict."""
        return {}

    def set_state(self, state: Mapping[str, NDArray[Any]]) -> None:
        """Stateless: accepts only an empty state."""
        if state:
            raise GreenlocError(f"the paper update keeps no state, got {sorted(state)}")
