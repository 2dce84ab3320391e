"""Online re-estimation of the HMM from oracle labels (one weighted EM step)."""

from greenloc.reestimate.update import (
    ReestimationConfig,
    one_hot,
    transition_counts,
    weighted_update,
)

__all__ = ["ReestimationConfig", "one_hot", "transition_counts", "weighted_update"]
