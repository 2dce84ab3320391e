"""greenloc: energy-aware adaptive indoor localisation.

An HMM localises a person from wearable BLE RSS; a reinforcement-learning
controller decides when to switch on power-hungry oracle sensors whose labels
re-estimate the model online.
"""

from importlib.metadata import PackageNotFoundError, version

from greenloc.envs import ENV_ID, SensingEnv, register_envs
from greenloc.errors import GreenlocError
from greenloc.experiments import run_adaptive
from greenloc.hmm import GaussianHMM

try:
    __version__ = version("greenloc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

register_envs()

__all__ = ["ENV_ID", "GaussianHMM", "GreenlocError", "SensingEnv", "__version__", "run_adaptive"]
