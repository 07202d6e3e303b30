"""Learning tasks built on the core simulator.

``hover`` and ``track`` hold the tasks as pure JAX functions; :class:`QuadEnv` binds a task
to a vehicle and optional domain randomisation. Framework wrappers (``brax_env``,
``gym_env``, ``sb3_env``) import their frameworks lazily, so this package needs only JAX.
"""

from quadjax.envs import hover, track
from quadjax.envs.common import EnvState, action_to_omega, omega_to_action
from quadjax.envs.core import TASKS, QuadEnv, make
from quadjax.envs.randomization import Randomization, load_randomization, sample_params

__all__ = [
    "TASKS",
    "EnvState",
    "QuadEnv",
    "Randomization",
    "action_to_omega",
    "hover",
    "load_randomization",
    "make",
    "omega_to_action",
    "sample_params",
    "track",
]
