"""The HMM localisation engine: Gaussian emissions over RSS, exact inference."""

from greenloc.hmm.model import GaussianHMM

__all__ = ["GaussianHMM"]
