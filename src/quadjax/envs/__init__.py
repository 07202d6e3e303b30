"""Learning tasks built on the core simulator.

``hover``, ``track`` and ``reach`` hold the tasks as pure JAX functions, each with a
``TASK`` (:class:`Task`) that adapters read; :class:`QuadEnv` binds a task to a vehicle
and optional domain randomisation. Framework wrappers (``brax_env``,
``gym_env``, ``sb3_env``) import their frameworks lazily, so this package needs only JAX.
"""

from quadjax.envs.core import TASKS, QuadEnv, make
from quadjax.plant.actions import (
    action_to_omega,
    command_to_omega,
    omega_to_action,
    omega_to_command,
)
from quadjax.plant.randomization import Randomization, load_randomization, sample_params
from quadjax.registry import gym_id, register_gymnasium, task_names
from quadjax.tasks import hover, reach, track
from quadjax.tasks.episode import EnvState
from quadjax.tasks.task import StepResult, Task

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
    "reach",
    "register_gymnasium",
    "sample_params",
    "StepResult",
    "Task",
    "track",
]

GYM_IDS = {gym_id(name): name for name in task_names()}
"""Gymnasium id -> task name (registered by ``import quadjax``)."""
