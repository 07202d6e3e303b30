"""quadjax: a JAX-native, differentiable, batched multicopter simulator for learning.

The core (this namespace) needs only JAX, NumPy, optax, pydantic and ruamel.yaml; the
environments' framework adapters and the trainers import their frameworks lazily, each
from its extra (:mod:`quadjax.optional`). quadjax never changes ``jax.config``: it runs in
float32 by default and in float64 when you enable ``jax_enable_x64`` yourself.
"""

from quadjax.dynamics import (
    MOTOR,
    POS,
    QUAT,
    RATE,
    STATE_SIZE,
    VEL_BODY,
    allocation_matrix,
    dynamics,
    hover_omega,
    hover_state,
    specific_force,
    world_velocity,
    wrench_to_omega,
)
from quadjax.params import (
    FRAMES,
    QuadParams,
    list_presets,
    load_params,
    params_to_dict,
    save_params,
    stack_params,
)
from quadjax.rotations import euler_from_quat, quat_from_euler, quat_to_rotmat
from quadjax.sim import METHODS, linearize, rollout, rollout_sharded, step, step_guarded

__version__ = "0.2.0"

__all__ = [
    "FRAMES",
    "METHODS",
    "MOTOR",
    "POS",
    "QUAT",
    "RATE",
    "STATE_SIZE",
    "VEL_BODY",
    "QuadParams",
    "allocation_matrix",
    "dynamics",
    "euler_from_quat",
    "hover_omega",
    "hover_state",
    "linearize",
    "list_presets",
    "load_params",
    "params_to_dict",
    "quat_from_euler",
    "quat_to_rotmat",
    "register_task",
    "rollout",
    "rollout_sharded",
    "save_params",
    "stack_params",
    "step",
    "step_guarded",
    "specific_force",
    "world_velocity",
    "wrench_to_omega",
]

# Gymnasium ids (string entry points; the adapter loads at the first gym.make), so both
# gym.make("quadjax/Hover-v0") and gym.make("quadjax:quadjax/Hover-v0") work after this.
from quadjax.registry import register_gymnasium_if_installed as _register_gymnasium  # noqa: E402
from quadjax.registry import register_task  # noqa: E402

_register_gymnasium()
