"""The benchmark as a Gymnasium environment, for controllers learnt by reinforcement learning.

Importing ``refrig.gym`` registers :data:`~refrig.gym.registration.ENV_ID`
(``refrig/PID2018-v0``: the pid2018 scenario, no noise, the nominal plant) with Gymnasium; any
scenario, noise level or plant variant is a keyword of ``gymnasium.make`` or of
:class:`~refrig.gym.env.RefrigEnv`. Modules: :mod:`~refrig.gym.env` (the environment, its
reward and the score of an episode), :mod:`~refrig.gym.registration` (the registered id).

Gymnasium is an optional dependency (``pip install 'refrig[gym]'``): ``import refrig`` works
without it, ``import refrig.gym`` says what to install.
"""

from refrig._exports import lazy_exports
from refrig.gym.registration import register_envs

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "registration": ("ENV_ID", "ENTRY_POINT", "register_envs", "require_gymnasium"),
    "env": ("ACTION_NAMES", "OBSERVATION_BOUNDS", "RefrigEnv", "observation_names"),
})

register_envs()
