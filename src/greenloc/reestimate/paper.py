"""The paper's update method.

:class:`PaperUpdate` is the paper's single weighted EM step
(:func:`~greenloc.reestimate.update.weighted_update`), from the hard oracle labels
alone (``label_mode="hard"``) or from the responsibilities of the oracle-fused
posterior with the weak sensors' evidence (``label_mode="soft"``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal

from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM
from greenloc.hmm.em import e_step
from greenloc.observations import hard_evidence
from greenloc.reestimate.evidence import PlayEvidence
from greenloc.reestimate.rules import Choice
from greenloc.reestimate.update import ReestimationConfig, weighted_update
from greenloc.settings import Composed, Key, flat_keys, settings

LabelMode = Literal["hard", "soft"]
LABEL_MODES: tuple[LabelMode, ...] = ("hard", "soft")


@settings
class PaperUpdate:
    """The paper's weighted single EM step, from hard labels or soft responsibilities.

    Its options are the fields' (each field's :class:`~greenloc.settings.Key` gives its
    range and what it is): ``config``, the :class:`ReestimationConfig` (oracle weight,
    variance floor, pseudo-counts), whose keys a ``[method]`` table gives beside
    ``label_mode``. "hard" learns from the hard oracle labels only (a play without one
    changes nothing); "soft" from the responsibilities of the oracle-fused posterior
    of the whole play, the weak sensors' evidence included (transitions from the hard
    labels). Stateless, so frozen.
    """

    config: Annotated[ReestimationConfig, Composed()] = ReestimationConfig()
    label_mode: Annotated[LabelMode, Key(str, Choice(LABEL_MODES, "'hard' or 'soft'"),
                                         "what the update learns from: hard, the hard "
                                         "oracles' labels; soft, the fused posterior with "
                                         "the weak sensors")] = "hard"
    name: ClassVar[str] = "paper"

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
        known = flat_keys(ReestimationConfig)
        unknown = [k for k in config if k not in known]
        if unknown:  # the words of a dataclass's own __init__
            raise GreenlocError(f"paper update: ReestimationConfig.__init__() got an "
                                f"unexpected keyword argument {unknown[0]!r}")
        return cls(ReestimationConfig(**config), label_mode)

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
