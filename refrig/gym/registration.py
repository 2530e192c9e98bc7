"""The Gymnasium id of the benchmark and its registration.

``import refrig.gym`` registers :data:`ENV_ID`; Gymnasium's module prefix does the import too:
``gymnasium.make("refrig.gym:refrig/PID2018-v0")``.
"""

from __future__ import annotations

__all__ = ["ENTRY_POINT", "ENV_ID", "register_envs", "require_gymnasium"]

#: The registered id: the pid2018 scenario, no noise, the nominal plant (the keywords of
#: :class:`refrig.gym.env.RefrigEnv` change them, through ``gymnasium.make``).
ENV_ID = "refrig/PID2018-v0"
#: What Gymnasium imports to make the environment.
ENTRY_POINT = "refrig.gym.env:RefrigEnv"


def require_gymnasium():
    """The ``gymnasium`` module, or an ImportError that names the extra to install.

    Raises
    ------
    refrig.extras.MissingExtraError
        An ImportError, if Gymnasium is not installed: ``pip install 'refrig[gym]'``.
    """
    from refrig.extras import require

    return require("gym", "gymnasium", "refrig.gym")


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once; a second call does nothing).

    Raises
    ------
    ImportError
        If Gymnasium is not installed (:func:`require_gymnasium`).
    """
    gymnasium = require_gymnasium()
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, kwargs={"scenario": "pid2018"})
