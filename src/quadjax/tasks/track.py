"""Trajectory-tracking task as pure functions, for one drone; vmap them for a batch.

Same interface as :mod:`quadjax.tasks.hover`. The reference is a sum of sinusoids per axis,
``r(t) = c + sum_k A_k sin(w_k t + phi_k)``, which covers the figure-eight
(x = s sin(wt), y = s/2 sin(2wt)), the circle, and random smooth trajectories whose
amplitudes are scaled so that speed and acceleration stay within ``max_speed`` and
``max_acc`` per axis. Velocity and acceleration of the reference are analytic.

Episodes start near the reference's start point, moving with it. Terminate when the
position error norm exceeds ``max_pos_error`` or the state stops being finite; truncate
after ``episode_seconds``.

Observation (18 + n + 3 H): position error p - r(t) (3), rotation matrix (9), velocity
error v_world - r'(t) (3), body rates (3), last action (n), then for each look-ahead
step h in ``lookahead``: r(t + h dt) - p (3); then, with ``integral_obs``, the
position-error integral (3, m s), with ``accel_obs``, the accelerometer reading (3,
body frame, m/s^2), and last, with ``fine_error_scale``, ``tanh(e_p / scale)`` (3).
Reward: ``alive_bonus - w_pos |e_p| - w_vel |e_v| - w_rate |w| -
w_action |a|^2`` (plus the optional tilt cost ``- w_tilt (1 - cos tilt)``, altitude weight
``- w_pos_z |e_z|`` and precision bonus ``w_pos_fine exp(-|e_p| / pos_fine_scale)``);
``-crash_penalty`` on termination.
"""

from __future__ import annotations

from typing import Annotated, Literal, NamedTuple, get_args

import jax
import jax.numpy as jnp
from pydantic import BeforeValidator

from quadjax.dynamics import QUAT, RATE, VEL
from quadjax.params import QuadParams
from quadjax.plant.actions import action_size
from quadjax.plant.sensors import observed_state
from quadjax.rotations import quat_to_rotmat
from quadjax.schema import (
    Count,
    NonNegative,
    Point,
    Positive,
    as_tuple,
    config_dataclass,
    section,
)
from quadjax.tasks.config import Degrees180, InitialConfig, TaskConfig
from quadjax.tasks.episode import (
    EnvState,
    extra_observation,
    extra_observation_parts,
    new_episode,
)
from quadjax.tasks.hover import random_pose
from quadjax.tasks.step import option_active, task_step
from quadjax.tasks.task import StepResult, Task, rmse_success, rmse_success_at_end

__all__ = [
    "TASK",
    "TRAJECTORIES",
    "TrackConfig",
    "Reference",
    "figure_eight",
    "circle",
    "random_reference",
    "reference",
    "observation",
    "observation_size",
    "reset",
    "state_reference",
    "step",
]

Trajectory = Literal["figure8", "circle", "random", "mixed"]
TRAJECTORIES = get_args(Trajectory)
NUM_TERMS = 3


class Reference(NamedTuple):
    """Coefficients of r(t) = center + sum_k amp[:, k] sin(freq[:, k] t + phase[:, k])."""

    center: jax.Array
    """(3,) m, world frame."""
    amp: jax.Array
    """(3, K) m."""
    freq: jax.Array
    """(3, K) rad/s."""
    phase: jax.Array
    """(3, K) rad."""


@config_dataclass
class TrackInitial(InitialConfig):
    """The tracking task's initial spread: near the reference's start, moving with it."""

    pos_range: NonNegative = 0.05
    max_tilt_deg: Degrees180 = 10.0
    vel_range: NonNegative = 0.1
    rate_range: NonNegative = 0.1


@config_dataclass
class TrackConfig(TaskConfig):
    """Static configuration of the tracking task (shared options: :class:`TaskConfig`)."""

    trajectory: Trajectory = "figure8"
    """"figure8", "circle", "random", or "mixed" (one of the three per episode)."""
    scale: Positive = 1.0
    """Figure-eight x amplitude / circle radius, m."""
    period: Positive = 6.0
    """Period of the figure-eight and circle, s."""
    center: Point = (0.0, 0.0, 0.0)
    """Centre of the reference, m."""
    max_speed: Positive = 1.5
    """Random trajectories: speed bound per axis, m/s."""
    max_acc: Positive = 3.0
    """Random trajectories: acceleration bound per axis, m/s^2."""
    lookahead: Annotated[tuple[Count, ...], BeforeValidator(as_tuple)] = (10, 20, 30)
    """Future reference points in the observation, in control steps ahead."""
    # Different defaults from the hover task: start on the reference, moving with it.
    episode_seconds: Positive = 6.0
    max_pos_error: Positive = 1.0
    initial: section(TrackInitial, optional=False) = TrackInitial()
    """Spread of the initial state around the reference's start (:class:`TrackInitial`)."""


def _ref(center, rows, dtype):
    amp, freq, phase = (jnp.asarray(r, dtype) for r in zip(*rows, strict=True))
    return Reference(jnp.asarray(center, dtype), amp, freq, phase)


def figure_eight(scale=1.0, period=6.0, center=(0.0, 0.0, 0.0), dtype=jnp.float32):
    """Figure-eight: x = s sin(wt), y = s/2 sin(2wt), z constant; w = 2 pi / period."""
    w = 2 * jnp.pi / period
    zero = [0.0] * NUM_TERMS
    amp = [[scale, 0, 0], [scale / 2, 0, 0], zero]
    freq = [[w, 0, 0], [2 * w, 0, 0], zero]
    return _ref(center, [(amp[i], freq[i], zero) for i in range(3)], dtype)


def circle(scale=1.0, period=6.0, center=(0.0, 0.0, 0.0), dtype=jnp.float32):
    """Circle: x = s cos(wt), y = s sin(wt) (as sines); starts at center + (s, 0, 0)."""
    w = 2 * jnp.pi / period
    zero = [0.0] * NUM_TERMS
    rows = [
        ([scale, 0, 0], [w, 0, 0], [jnp.pi / 2, 0, 0]),
        ([scale, 0, 0], [w, 0, 0], zero),
        (zero, zero, zero),
    ]
    return _ref(center, rows, dtype)


def random_reference(key, max_speed=1.5, max_acc=3.0, center=(0.0, 0.0, 0.0), dtype=jnp.float32):
    """Random sum of sinusoids with per-axis speed <= max_speed and acc <= max_acc."""
    k_a, k_f, k_p = jax.random.split(key, 3)
    amp = jax.random.uniform(k_a, (3, NUM_TERMS), dtype, 0.1, 1.0)
    amp = amp * jnp.array([[1.0], [1.0], [0.3]], dtype)  # gentler in altitude
    freq = jax.random.uniform(k_f, (3, NUM_TERMS), dtype, 0.3, 2.0)
    phase = jax.random.uniform(k_p, (3, NUM_TERMS), dtype, 0.0, 2 * jnp.pi)
    speed = jnp.sum(amp * freq, axis=1, keepdims=True)
    acc = jnp.sum(amp * freq**2, axis=1, keepdims=True)
    shrink = jnp.minimum(1.0, jnp.minimum(max_speed / speed, max_acc / acc))
    return Reference(jnp.asarray(center, dtype), amp * shrink, freq, phase)


def reference(ref: Reference, t):
    """Reference position, velocity and acceleration (3,) each at time t (s)."""
    arg = ref.freq * t + ref.phase
    s, c = jnp.sin(arg), jnp.cos(arg)
    pos = ref.center + jnp.sum(ref.amp * s, axis=-1)
    vel = jnp.sum(ref.amp * ref.freq * c, axis=-1)
    acc = -jnp.sum(ref.amp * ref.freq**2 * s, axis=-1)
    return pos, vel, acc


def observation_parts(num_rotors: int, config: TrackConfig | None = None):
    """``(name, length)`` of each entry of the observation, in order.

    ``pos_error`` (world, m, from the reference now), ``rotation`` (body-to-world
    matrix, row major), ``vel_error`` (world frame, m/s), ``rate`` (body, rad/s),
    ``last_action``, ``ahead_<i>`` (the reference ``lookahead[i]`` steps ahead, relative
    to the drone, world, m), then the optional tail
    (:func:`~quadjax.tasks.episode.extra_observation_parts`).
    """
    config = TrackConfig() if config is None else config
    n_act = action_size(config.plant, num_rotors)
    head = [("pos_error", 3), ("rotation", 9), ("vel_error", 3), ("rate", 3)]
    head += [("last_action", n_act)] + [(f"ahead_{i}", 3) for i in range(len(config.lookahead))]
    return head + extra_observation_parts(config, num_rotors)


def observation_size(num_rotors: int, config: TrackConfig | None = None) -> int:
    """Length of the tracking observation vector."""
    return sum(n for _, n in observation_parts(num_rotors, config))


def observation(state: EnvState, config: TrackConfig, key=None):
    """Observation vector (18 + n + 3 H + extras); noise added when ``key`` is given."""
    x = observed_state(state.plant, state.x, config.plant)
    t = state.t * config.control_dt
    pos_r, vel_r, _ = reference(state.ref, t)
    R = quat_to_rotmat(x[QUAT])
    ahead = [reference(state.ref, t + h * config.control_dt)[0] - x[0:3] for h in config.lookahead]
    err = x[0:3] - pos_r
    parts = [err, R.reshape(9), R @ x[VEL] - vel_r, x[RATE], state.plant.last_action]
    parts += ahead + extra_observation(state, config, err)
    obs = jnp.concatenate(parts)
    noise = config.observation.obs_noise
    if key is not None and option_active(noise):
        obs = obs + noise * jax.random.normal(key, obs.shape, obs.dtype)
    return obs


def _sample_reference(key, config: TrackConfig, dtype):
    k_kind, k_rand = jax.random.split(key)
    fig = figure_eight(config.scale, config.period, config.center, dtype)
    if config.trajectory == "figure8":
        return fig
    circ = circle(config.scale, config.period, config.center, dtype)
    if config.trajectory == "circle":
        return circ
    rnd = random_reference(k_rand, config.max_speed, config.max_acc, config.center, dtype)
    if config.trajectory == "random":
        return rnd
    kind = jax.random.randint(k_kind, (), 0, 3)
    return jax.tree_util.tree_map(
        lambda a, b, c: jnp.select([kind == 0, kind == 1], [a, b], c), fig, circ, rnd
    )


def reset(key, params: QuadParams, config: TrackConfig = TrackConfig(), nominal=None):
    """Start an episode near the start of a (possibly random) reference.

    ``nominal`` as in :func:`quadjax.tasks.hover.reset`.
    """
    k_ref, k_pose, k_obs = jax.random.split(key, 3)
    dtype = params.mass.dtype
    ref = _sample_reference(k_ref, config, dtype)
    pos0, vel0, _ = reference(ref, 0.0)
    x = random_pose(k_pose, params, pos0, config.initial)
    R = quat_to_rotmat(x[QUAT])
    x = x.at[VEL].add(R.T @ vel0)
    state = new_episode(x, params, ref, nominal, config, key)
    return observation(state, config, k_obs), state


def errors(state: EnvState, config: TrackConfig):
    """Position error from the reference now (world frame, m) and velocity error (m/s)."""
    x = state.x
    pos_r, vel_r, _ = reference(state.ref, state.t * config.control_dt)
    return x[0:3] - pos_r, jnp.linalg.norm(quat_to_rotmat(x[QUAT]) @ x[VEL] - vel_r)


def terminated(err, config: TrackConfig):
    """Farther than ``max_pos_error`` from the reference."""
    return jnp.linalg.norm(err) > config.max_pos_error


def step(key, state: EnvState, action, config: TrackConfig = TrackConfig()) -> StepResult:
    """One control step (a :class:`~quadjax.tasks.task.StepResult`)."""
    return task_step(TASK, key, state, action, config)


def state_reference(state: EnvState, t_steps, config: TrackConfig):
    """Reference position, velocity, acceleration of a state's episode at step ``t_steps``."""
    return reference(state.ref, t_steps * config.control_dt)


TASK = Task(
    name="track",
    config_cls=TrackConfig,
    reset=reset,
    step=step,
    errors=errors,
    terminated=terminated,
    observation=observation,
    observation_size=observation_size,
    observation_parts=observation_parts,
    reference=state_reference,
    success=rmse_success,
    success_at_end=rmse_success_at_end,
    error_metric="rmse_m",
)
