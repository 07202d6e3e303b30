"""Learning tasks built on the core simulator.

``hover`` and ``track`` hold the tasks as pure JAX functions; :class:`QuadEnv` binds a task
to a vehicle and optional domain randomisation. Framework wrappers (``brax_env``,
``gym_env``, ``sb3_env``) import their frameworks lazily, so this package needs only JAX.
"""

import importlib.util

from quadjax.envs import hover, track
from quadjax.envs.common import (
    EnvState,
    action_to_omega,
    command_to_omega,
    omega_to_action,
    omega_to_command,
)
from quadjax.envs.core import TASKS, QuadEnv, make
from quadjax.envs.randomization import Randomization, load_randomization, sample_params

__all__ = [
    "TASKS",
    "EnvState",
    "QuadEnv",
    "Randomization",
    "action_to_omega",
    "command_to_omega",
    "hover",
    "load_randomization",
    "make",
    "omega_to_action",
    "omega_to_command",
    "sample_params",
    "track",
]

GYM_IDS = {"quadjax/Hover-v0": "hover", "quadjax/Track-v0": "track"}


def register_gymnasium() -> None:
    """Register the Gymnasium ids (string entry points: nothing heavy is imported)."""
    from gymnasium.envs.registration import register, registry

    for env_id, task in GYM_IDS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="quadjax.envs.gym_env:QuadjaxGymEnv",
                vector_entry_point="quadjax.envs.gym_env:QuadjaxVectorEnv",
                kwargs={"task": task},
            )


if importlib.util.find_spec("gymnasium") is not None:
    register_gymnasium()
