"""Hover task as pure functions (gymnax style), for one drone; vmap them for a batch.

``reset(key, params, config) -> (obs, state)`` and
``step(key, state, action, config) -> StepResult``; ``TASK`` bundles them for the adapters.

Task: fly to and hold ``config.target``. Default initial distribution (after "Learning to
fly in seconds", Eschmann et al. 2024): with probability ``p_at_target`` at the target at
rest; otherwise position offset uniform in [-0.2, 0.2]^3 m, attitude tilted by an angle
uniform in [0, 90] degrees about a random horizontal axis (with a uniform random yaw),
linear velocity uniform in [-1, 1] m/s and body rates uniform in [-1, 1] rad/s per axis.
An episode terminates when any position-error component exceeds 0.6 m or the state stops
being finite, and is truncated after 5 s at 100 Hz control.

Observation (18 + n): position error p - target (3, world, m), rotation matrix R(q)
row-major (9), world-frame velocity (3, m/s), body rates (3, rad/s), last action (n, or
4 with thrust + torque actions);
with ``integral_obs`` also the position-error integral (3, m s), with ``accel_obs``
the accelerometer reading (3, body frame, m/s^2), in that order (then the actuators'
history and charge), and last, with ``fine_error_scale``, ``tanh(e / scale)`` (3).

Action in [-1, 1]^n per rotor around hover thrust (:func:`action_to_omega`), or with
``action_mode="thrust_torque"`` (collective, roll, pitch, yaw) in [-1, 1]^4 through an
attitude-first mixer (:func:`~quadjax.plant.mixer.thrust_torque_to_omega`). Non-finite
action entries are replaced by 0 (hover) and the rest clipped to [-1, 1], so no NaN enters
the physics.
"""

from __future__ import annotations

from typing import Annotated

import jax
import jax.numpy as jnp
from pydantic import AfterValidator, BeforeValidator

from quadjax.dynamics import QUAT, RATE, VEL, hover_omega, hover_state
from quadjax.params import QuadParams
from quadjax.plant.actions import action_size, action_to_omega, omega_to_action
from quadjax.plant.sensors import observed_state
from quadjax.rotations import quat_from_axis_angle, quat_mul, quat_to_rotmat
from quadjax.schema import Finite, Point, Probability, as_tuple, config_dataclass
from quadjax.tasks.config import TaskConfig
from quadjax.tasks.episode import (
    EnvState,
    extra_observation,
    extra_observation_parts,
    new_episode,
)
from quadjax.tasks.step import option_active, task_step
from quadjax.tasks.task import StepResult, Task, hold_success, hold_success_at_end

__all__ = [
    "HoverConfig",
    "EnvState",
    "TASK",
    "action_to_omega",
    "omega_to_action",
    "observation",
    "observation_size",
    "random_pose",
    "start_around",
    "reset",
    "step",
    "target_reference",
]


def _check_start(start):
    if not any(start[3:7]):
        raise ValueError("the quaternion (entries 4-7) is zero; give a rotation, e.g. 1,0,0,0")
    return start


StartState = Annotated[
    tuple[(Finite,) * 13], BeforeValidator(as_tuple), AfterValidator(_check_start)
]
"""A seed-model state: position relative to the target (m), quaternion (w, x, y, z; any
non-zero length, normalised), body-frame velocity (m/s), body rates (rad/s)."""


@config_dataclass
class HoverConfig(TaskConfig):
    """Static configuration of the hover task (shared options: :class:`TaskConfig`)."""

    target: Point = (0.0, 0.0, 0.0)
    """Target position in the world frame, m."""
    p_at_target: Probability = 0.1
    """Probability that an episode starts at the target, at rest."""
    start_state: StartState | None = None
    """Episodes start around this one state (a recovery from one observed state) instead
    of the default distribution: position offset uniform in ``[-pos_range, pos_range]^3``
    around it, attitude rotated by an angle uniform in ``[0, max_tilt_deg]`` about a
    uniformly random axis, body velocity and rates offset uniformly by ``vel_range`` and
    ``rate_range`` per axis. None: the default distribution."""

    def __post_init__(self):
        super().__post_init__()
        s = self.start_state
        if s is not None and max(map(abs, s[:3])) >= self.max_pos_error:
            raise ValueError(
                f"start_state: the position {list(s[:3])} m is at or beyond the "
                f"termination distance max_pos_error={self.max_pos_error} m from the target"
            )


def observation_parts(num_rotors: int, config: HoverConfig | None = None):
    """``(name, length)`` of each entry of the observation, in order.

    ``pos_error`` (world, m, from the target), ``rotation`` (body-to-world matrix, row
    major), ``vel`` (world frame, m/s), ``rate`` (body, rad/s), ``last_action``, then the
    optional tail (:func:`~quadjax.tasks.episode.extra_observation_parts`).
    """
    config = HoverConfig() if config is None else config
    n_act = action_size(config.plant, num_rotors)
    head = [("pos_error", 3), ("rotation", 9), ("vel", 3), ("rate", 3), ("last_action", n_act)]
    return head + extra_observation_parts(config, num_rotors)


def observation_size(num_rotors: int, config: HoverConfig | None = None) -> int:
    """Length of the hover observation vector."""
    return sum(n for _, n in observation_parts(num_rotors, config))


def start_around(key, params: QuadParams, target, config):
    """A state scattered around ``config.start_state`` (:attr:`HoverConfig.start_state`)."""
    k_pos, k_axis, k_angle, k_vel, k_rate = jax.random.split(key, 5)
    dtype = params.mass.dtype
    s = jnp.asarray(config.start_state, dtype)
    spread = config.initial
    r = spread.pos_range
    pos = target + s[0:3] + jax.random.uniform(k_pos, (3,), dtype, -r, r)
    axis = jax.random.normal(k_axis, (3,), dtype)
    angle = jax.random.uniform(k_angle, (), dtype, 0.0, jnp.deg2rad(spread.max_tilt_deg))
    q0 = s[3:7] / jnp.linalg.norm(s[3:7])
    quat = quat_mul(quat_from_axis_angle(axis, angle), q0)
    v, w = spread.vel_range, spread.rate_range
    vel = s[7:10] + jax.random.uniform(k_vel, (3,), dtype, -v, v)
    rates = s[10:13] + jax.random.uniform(k_rate, (3,), dtype, -w, w)
    return _pose(pos, quat, vel, rates, params)


def _pose(pos, quat, v_body, rates, params: QuadParams):
    """The state vector of a pose (rotors at hover speed with motor dynamics)."""
    x = jnp.concatenate([pos, quat, v_body, rates])
    if params.motor_dynamics:
        x = jnp.concatenate([x, hover_omega(params)])
    return x


def random_pose(key, params: QuadParams, center, spread):
    """State scattered around ``center`` by ``spread``'s position/tilt/velocity/rate ranges.

    ``spread``: an :class:`~quadjax.tasks.config.InitialConfig` (a config's ``initial``).
    """
    k_pos, k_axis, k_tilt, k_yaw, k_vel, k_rate = jax.random.split(key, 6)
    dtype = params.mass.dtype
    r = spread.pos_range
    pos = center + jax.random.uniform(k_pos, (3,), dtype, -r, r)
    phi = jax.random.uniform(k_axis, (), dtype, 0.0, 2 * jnp.pi)
    axis = jnp.stack([jnp.cos(phi), jnp.sin(phi), jnp.zeros_like(phi)])
    tilt = jax.random.uniform(k_tilt, (), dtype, 0.0, jnp.deg2rad(spread.max_tilt_deg))
    yaw = jax.random.uniform(k_yaw, (), dtype, -jnp.pi, jnp.pi)
    q_yaw = quat_from_axis_angle(jnp.array([0.0, 0.0, 1.0], dtype), yaw)
    quat = quat_mul(quat_from_axis_angle(axis, tilt), q_yaw)
    v_world = jax.random.uniform(k_vel, (3,), dtype, -spread.vel_range, spread.vel_range)
    v_body = quat_to_rotmat(quat).T @ v_world
    rates = jax.random.uniform(k_rate, (3,), dtype, -spread.rate_range, spread.rate_range)
    return _pose(pos, quat, v_body, rates, params)


def observation(state: EnvState, config: HoverConfig, key=None):
    """Observation vector (18 + n + extras); Gaussian noise added when ``key`` is given."""
    x = observed_state(state.plant, state.x, config.plant)
    R = quat_to_rotmat(x[QUAT])
    err = x[0:3] - state.ref
    parts = [err, R.reshape(9), R @ x[VEL], x[RATE], state.plant.last_action]
    obs = jnp.concatenate(parts + extra_observation(state, config, err))
    noise = config.observation.obs_noise
    if key is not None and option_active(noise):
        obs = obs + noise * jax.random.normal(key, obs.shape, obs.dtype)
    return obs


def reset(key, params: QuadParams, config: HoverConfig = HoverConfig(), nominal=None):
    """Start an episode: returns ``(obs, state)``.

    ``params`` is the physics flown; ``nominal`` (default: ``params``) the vehicle the
    action mapping is centred on.
    """
    k_at, k_pose, k_obs = jax.random.split(key, 3)
    target = jnp.asarray(config.target, dtype=params.mass.dtype)
    if config.start_state is None:
        x = random_pose(k_pose, params, target, config.initial)
    else:
        x = start_around(k_pose, params, target, config)
    at_target = jax.random.uniform(k_at, ()) < config.p_at_target
    x = jnp.where(at_target, hover_state(params, target), x)
    state = new_episode(x, params, target, nominal, config, key)
    return observation(state, config, k_obs), state


def errors(state: EnvState, config: HoverConfig):
    """Position error from the target (world frame, m) and speed (m/s)."""
    return state.x[0:3] - state.ref, jnp.linalg.norm(state.x[VEL])


def terminated(err, config: HoverConfig):
    """Out of the box: any position-error component beyond ``max_pos_error``."""
    return jnp.any(jnp.abs(err) > config.max_pos_error)


def step(key, state: EnvState, action, config: HoverConfig = HoverConfig()) -> StepResult:
    """One control step (a :class:`~quadjax.tasks.task.StepResult`).

    On a non-finite state the episode terminates; the observation and reward are made
    finite (zeros and ``-crash_penalty``) so nothing downstream sees a NaN.
    """
    return task_step(TASK, key, state, action, config)


def target_reference(state: EnvState, t_steps, config):
    """Reference of a fixed target at any time: ``(target, 0, 0)``."""
    del t_steps, config
    z = jnp.zeros(3, state.x.dtype)
    return state.ref, z, z


TASK = Task(
    name="hover",
    config_cls=HoverConfig,
    reset=reset,
    step=step,
    errors=errors,
    terminated=terminated,
    observation=observation,
    observation_size=observation_size,
    observation_parts=observation_parts,
    reference=target_reference,
    success=hold_success,
    success_at_end=hold_success_at_end,
    error_metric="final_pos_error_m",
)
