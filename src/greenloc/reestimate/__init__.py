"""Online re-estimation of the HMM from oracle evidence (update methods)."""

from greenloc.hmm.stats import one_hot, transition_counts
from greenloc.reestimate.adaptive import AdaptiveUpdate
from greenloc.reestimate.evidence import PlayEvidence, UpdateMethod
from greenloc.reestimate.paper import LABEL_MODES, LabelMode, PaperUpdate
from greenloc.reestimate.registry import (
    UPDATE_METHODS,
    MethodEntry,
    make_update_method,
    method_options,
    register_update_method,
)
from greenloc.reestimate.update import ReestimationConfig, weighted_update

__all__ = ["LABEL_MODES", "UPDATE_METHODS", "AdaptiveUpdate", "LabelMode", "MethodEntry",
           "PaperUpdate", "PlayEvidence", "ReestimationConfig", "UpdateMethod",
           "make_update_method", "method_options", "one_hot", "register_update_method",
           "transition_counts", "weighted_update"]
