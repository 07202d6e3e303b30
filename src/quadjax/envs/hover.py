"""Hover task as pure functions (gymnax style), for one drone; vmap them for a batch.

``reset(key, params, config)`` and ``step(key, state, action, config)``.

Framework wrappers (Brax, Gymnasium, stable-baselines3) are built on these functions.

Task: fly to and hold ``config.target``. Default initial distribution (after "Learning to
fly in seconds", Eschmann et al. 2024): with probability ``p_at_target`` at the target at
rest; otherwise position offset uniform in [-0.2, 0.2]^3 m, attitude tilted by an angle
uniform in [0, 90] degrees about a random horizontal axis (with a uniform random yaw),
linear velocity uniform in [-1, 1] m/s and body rates uniform in [-1, 1] rad/s per axis.
An episode terminates when any position-error component exceeds 0.6 m or the state stops
being finite, and is truncated after 5 s at 100 Hz control.

Observation (18 + n): position error p - target (3, world, m), rotation matrix R(q)
row-major (9), world-frame velocity (3, m/s), body rates (3, rad/s), last action (n).

Action in [-1, 1]^n, per rotor, around hover thrust: rotor i produces thrust
``(1 + thrust_range * a_i) * m g / n``, i.e. ``omega_i = omega_hover * sqrt(1 +
thrust_range * a_i)``, clipped to the motor limits. a = 0 hovers. Non-finite action entries
are replaced by 0 (hover) and the rest clipped to [-1, 1], so no NaN enters the physics.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.dynamics import QUAT, RATE, VEL, hover_omega, hover_state
from quadjax.params import QuadParams
from quadjax.rotations import quat_from_axis_angle, quat_mul, quat_to_rotmat
from quadjax.sim import step as sim_step

__all__ = [
    "HoverConfig",
    "HoverState",
    "action_to_omega",
    "omega_to_action",
    "observation",
    "reset",
    "step",
    "step_autoreset",
]


@dataclasses.dataclass(frozen=True)
class HoverConfig:
    """Static configuration of the hover task (hashable: safe as a jit static argument)."""

    control_dt: float = 0.01
    """Control period, s (100 Hz)."""
    substeps: int = 2
    """RK4 physics sub-steps per control step."""
    episode_seconds: float = 5.0
    """Episode length before truncation, s."""
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Target position in the world frame, m."""
    p_at_target: float = 0.1
    """Probability that an episode starts at the target, at rest."""
    pos_range: float = 0.2
    """Initial position offset: uniform in [-pos_range, pos_range]^3, m."""
    max_tilt_deg: float = 90.0
    """Initial tilt: uniform in [0, max_tilt_deg] degrees."""
    vel_range: float = 1.0
    """Initial world velocity: uniform in [-vel_range, vel_range]^3, m/s."""
    rate_range: float = 1.0
    """Initial body rates: uniform in [-rate_range, rate_range]^3, rad/s."""
    max_pos_error: float = 0.6
    """Terminate when any |position error| component exceeds this, m."""
    thrust_range: float = 1.0
    """a_i = +-1 maps to (1 +- thrust_range) x hover thrust per rotor (0 < . <= 1)."""
    obs_noise: float = 0.0
    """Standard deviation of Gaussian noise added to every observation entry."""
    w_pos: float = 2.0
    """Reward weight of the position error norm, 1/m."""
    w_vel: float = 0.2
    """Reward weight of the speed, s/m."""
    w_rate: float = 0.05
    """Reward weight of the body-rate norm, s/rad."""
    w_action: float = 0.05
    """Reward weight of the squared action."""
    alive_bonus: float = 1.0
    """Reward per step for staying in the episode."""
    crash_penalty: float = 10.0
    """Reward on the step that terminates."""

    def __post_init__(self):
        positive = ("control_dt", "episode_seconds", "max_pos_error")
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not v > 0:
                raise ValueError(f"{name}: must be a number > 0, got {v!r}")
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool):
            raise ValueError(f"substeps: must be an integer >= 1, got {self.substeps!r}")
        if self.substeps < 1:
            raise ValueError(f"substeps: must be an integer >= 1, got {self.substeps!r}")
        if not 0.0 <= self.p_at_target <= 1.0:
            raise ValueError(f"p_at_target: must be in [0, 1], got {self.p_at_target!r}")
        if not 0.0 < self.thrust_range <= 1.0:
            raise ValueError(f"thrust_range: must be in (0, 1], got {self.thrust_range!r}")
        if not 0.0 <= self.max_tilt_deg <= 180.0:
            raise ValueError(f"max_tilt_deg: must be in [0, 180], got {self.max_tilt_deg!r}")
        nonneg = ("pos_range", "vel_range", "rate_range", "obs_noise", "w_pos", "w_vel")
        nonneg += ("w_rate", "w_action", "alive_bonus", "crash_penalty")
        for name in nonneg:
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or v < 0:
                raise ValueError(f"{name}: must be a number >= 0, got {v!r}")
        if len(self.target) != 3:
            raise ValueError(f"target: expected 3 coordinates, got {self.target!r}")
        object.__setattr__(self, "target", tuple(float(t) for t in self.target))

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_seconds / self.control_dt))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HoverConfig:
        """Build from a mapping (e.g. YAML); unknown keys raise ``ValueError``."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"hover config: unknown options {sorted(unknown)}")
        return cls(**data)


class HoverState(NamedTuple):
    """State of one hover episode."""

    x: jax.Array
    """Simulator state (13,) or (13 + n,) with motor dynamics."""
    params: QuadParams
    """The physics this drone flies in this episode."""
    last_action: jax.Array
    """Previous action (n,), part of the observation."""
    t: jax.Array
    """Control steps taken in this episode (int32)."""


def action_to_omega(action, params: QuadParams, thrust_range: float = 1.0):
    """Map actions in [-1, 1]^n to rotor speeds around hover (see module docstring)."""
    a = jnp.clip(jnp.nan_to_num(action, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)
    w = hover_omega(params) * jnp.sqrt(1.0 + thrust_range * a)
    return jnp.clip(w, params.omega_min[..., None], params.omega_max[..., None])


def omega_to_action(omega, params: QuadParams, thrust_range: float = 1.0):
    """Inverse of :func:`action_to_omega` (for driving the env with a classical controller)."""
    ratio = (omega / hover_omega(params)) ** 2
    return jnp.clip((ratio - 1.0) / thrust_range, -1.0, 1.0)


def _initial_state(key, params: QuadParams, config: HoverConfig):
    k_at, k_pos, k_axis, k_tilt, k_yaw, k_vel, k_rate = jax.random.split(key, 7)
    dtype = params.mass.dtype
    target = jnp.asarray(config.target, dtype=dtype)
    r = config.pos_range
    pos = target + jax.random.uniform(k_pos, (3,), dtype, -r, r)
    phi = jax.random.uniform(k_axis, (), dtype, 0.0, 2 * jnp.pi)
    axis = jnp.stack([jnp.cos(phi), jnp.sin(phi), jnp.zeros_like(phi)])
    tilt = jax.random.uniform(k_tilt, (), dtype, 0.0, jnp.deg2rad(config.max_tilt_deg))
    yaw = jax.random.uniform(k_yaw, (), dtype, -jnp.pi, jnp.pi)
    q_yaw = quat_from_axis_angle(jnp.array([0.0, 0.0, 1.0], dtype), yaw)
    quat = quat_mul(quat_from_axis_angle(axis, tilt), q_yaw)
    v_world = jax.random.uniform(k_vel, (3,), dtype, -config.vel_range, config.vel_range)
    v_body = quat_to_rotmat(quat).T @ v_world
    rates = jax.random.uniform(k_rate, (3,), dtype, -config.rate_range, config.rate_range)
    x = jnp.concatenate([pos, quat, v_body, rates])
    if params.motor_dynamics:
        x = jnp.concatenate([x, hover_omega(params)])
    at_target = jax.random.uniform(k_at, ()) < config.p_at_target
    return jnp.where(at_target, hover_state(params, target), x)


def observation(state: HoverState, config: HoverConfig, key=None):
    """Observation vector (18 + n) of a hover state; noise added when ``key`` is given."""
    x = state.x
    R = quat_to_rotmat(x[QUAT])
    err = x[0:3] - jnp.asarray(config.target, dtype=x.dtype)
    obs = jnp.concatenate([err, R.reshape(9), R @ x[VEL], x[RATE], state.last_action])
    if key is not None and config.obs_noise > 0:
        obs = obs + config.obs_noise * jax.random.normal(key, obs.shape, obs.dtype)
    return obs


def reset(key, params: QuadParams, config: HoverConfig = HoverConfig()):
    """Start an episode: returns ``(obs, state)``."""
    k_init, k_obs = jax.random.split(key)
    x = _initial_state(k_init, params, config)
    zero = jnp.zeros(params.num_rotors, dtype=x.dtype)
    state = HoverState(x=x, params=params, last_action=zero, t=jnp.zeros((), jnp.int32))
    return observation(state, config, k_obs), state


def step(key, state: HoverState, action, config: HoverConfig = HoverConfig()):
    """One control step: returns ``(obs, state, reward, terminated, truncated)``.

    On a non-finite state the episode terminates; the returned observation and reward are
    made finite (zeros and ``-crash_penalty``) so nothing downstream sees a NaN.
    """
    p = state.params
    n = p.num_rotors
    if jnp.shape(action) != (n,):
        raise ValueError(f"action: expected shape ({n},), got {jnp.shape(action)}")
    a = jnp.clip(jnp.nan_to_num(jnp.asarray(action, state.x.dtype), nan=0.0), -1.0, 1.0)
    u = action_to_omega(a, p, config.thrust_range)
    dt = config.control_dt / config.substeps
    x = state.x
    for _ in range(config.substeps):
        x = sim_step(x, u, p, dt)
    t = state.t + 1
    new = HoverState(x=x, params=p, last_action=a, t=t)
    finite = jnp.all(jnp.isfinite(x))
    err = x[0:3] - jnp.asarray(config.target, dtype=x.dtype)
    terminated = (~finite) | jnp.any(jnp.abs(err) > config.max_pos_error)
    truncated = (~terminated) & (t >= config.episode_steps)
    speed = jnp.linalg.norm(x[VEL])
    cost = (
        config.w_pos * jnp.linalg.norm(err)
        + config.w_vel * speed
        + config.w_rate * jnp.linalg.norm(x[RATE])
        + config.w_action * jnp.sum(a * a)
    )
    reward = jnp.where(terminated, -config.crash_penalty, config.alive_bonus - cost)
    reward = jnp.where(jnp.isfinite(reward), reward, -config.crash_penalty)
    obs = observation(new, config, key)
    obs = jnp.where(finite, obs, 0.0)
    return obs, new, reward, terminated, truncated


def step_autoreset(key, state: HoverState, action, reset_params: QuadParams, config=None):
    """:func:`step`, then a fresh episode (new initial state) where one ended.

    Returns ``(obs, state, reward, terminated, truncated, final_obs)``: ``obs`` and ``state``
    belong to the new episode where it was reset; ``final_obs`` is the last observation
    of the episode that ended (equal to ``obs`` otherwise). ``reset_params`` is the physics
    for a new episode (domain randomisation passes freshly sampled parameters here).
    """
    config = HoverConfig() if config is None else config
    k_step, k_reset = jax.random.split(key)
    obs, new, reward, terminated, truncated = step(k_step, state, action, config)
    obs0, fresh = reset(k_reset, reset_params, config)
    done = terminated | truncated
    state = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, new)
    return jnp.where(done, obs0, obs), state, reward, terminated, truncated, obs
