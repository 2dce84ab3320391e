"""The HMM localisation engine: Gaussian emissions over RSS, exact inference, and the
online estimates of a live service (filtered, or smoothed with a fixed lag)."""

from greenloc.hmm.filter import FixedLagSmoother, ForwardFilter
from greenloc.hmm.model import GaussianHMM

__all__ = ["FixedLagSmoother", "ForwardFilter", "GaussianHMM"]
