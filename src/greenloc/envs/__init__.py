"""The sensing environment (Gymnasium): a thin MDP over a localiser and a play source.

Importing this package registers ``greenloc/Sensing-v0`` with Gymnasium: the
environment over a simulated deployment
(:func:`~greenloc.envs.registration.simulated_sensing_env`).
"""

from greenloc.envs.registration import ENV_ID, register_envs, simulated_sensing_env
from greenloc.envs.sensing import DEFAULT_PLAYS, SensingEnv

register_envs()

__all__ = ["DEFAULT_PLAYS", "ENV_ID", "SensingEnv", "register_envs", "simulated_sensing_env"]
