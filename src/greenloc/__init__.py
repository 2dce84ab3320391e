"""greenloc: energy-aware adaptive indoor localisation.

An HMM localises a person from wearable BLE RSS; a reinforcement-learning
controller decides when to switch on power-hungry oracle sensors whose labels
re-estimate the model online.
"""

from importlib.metadata import PackageNotFoundError, version

from greenloc.errors import GreenlocError
from greenloc.hmm import GaussianHMM

try:
    __version__ = version("greenloc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["GaussianHMM", "GreenlocError", "__version__"]
