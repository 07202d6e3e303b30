"""Multi-drone tasks in one world: swap, formation and multi-goal reach, as pure functions.

One world of ``N`` drones (vmap for many worlds): ``reset(key, params, config) -> (obs,
state)`` and ``step(key, state, actions, config) -> SwarmStep``, with observations
``(N, obs)``, actions ``(N, a)``, rewards ``(N,)``. Each drone flies the plant
(:mod:`quadjax.plant`: action mode, onboard loops, actuators, sensors, wind) on its own;
the drones meet through the interactions of :mod:`quadjax.swarm` (contact, downwash),
whose forces are computed from the state at the start of each control period and held
over it, as the wind and pushes are. :func:`quadjax.swarm.step` couples them at every
RK4 stage instead, for physics studies.

Tasks (``config.task``):

- ``"swap"``: the drones start evenly on a horizontal circle of ``radius`` and fly to the
  opposite point: every path crosses the centre, the classic collision test.
- ``"formation"``: the drones start scattered in a box of ``2 radius`` and hold the
  points of a regular polygon of ``radius`` around the centre (per-drone targets).
- ``"multi_goal"``: the drones start on a line and each flies to its own random goal in a
  box of ``2 radius``.

Each episode counts collisions (two airframe spheres overlapping, :func:`~quadjax.swarm.
overlapping`) and near misses (the smallest separation). An episode ends on a collision
(with ``collision_ends``), a drone farther than ``max_pos_error`` from its target, a
non-finite state, or at ``episode_seconds``. Success: no collision, and every drone
within ``arrive_radius`` of its target and slower than 0.1 m/s at the end.

Observation of drone ``i``: position error to its target (3, world, m), rotation matrix
(9), world velocity (3), body rates (3), last action (a), then for each of its ``k``
nearest other drones the relative position and velocity (6, world) and a mask entry
(1, 0 when fewer than ``k`` others exist), nearest first; with ``fine_error_scale``,
last, ``tanh(error / fine_error_scale)`` (3).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.controllers.avoidance import AVOID, swarm_control
from quadjax.dynamics import QUAT, RATE, VEL
from quadjax.params import QuadParams
from quadjax.plant.actions import action_size, omega_to_command
from quadjax.plant.config import PlantConfig
from quadjax.plant.sensors import observed_state
from quadjax.plant.state import PlantState, action_hover, new_plant
from quadjax.plant.step import is_finite
from quadjax.plant.step import step as plant_step
from quadjax.rotations import quat_rotate, quat_to_rotmat
from quadjax.schema import Count, NonNegative, Positive, config_dataclass, section
from quadjax.swarm.interactions import (
    SwarmConfig,
    min_separation,
    overlapping,
    separations,
    surface_gaps,
)
from quadjax.swarm.world import forces
from quadjax.tasks.config import InitialConfig, RewardConfig
from quadjax.tasks.hover import random_pose
from quadjax.tasks.step import option_active

__all__ = [
    "SWARM_TASKS",
    "SwarmState",
    "SwarmStep",
    "SwarmTaskConfig",
    "baseline_actions",
    "observation",
    "observation_size",
    "reset",
    "rollout",
    "step",
    "targets",
]

SwarmTask = Literal["swap", "formation", "multi_goal"]
SWARM_TASKS = ("swap", "formation", "multi_goal")


@config_dataclass
class SwarmInitial(InitialConfig):
    """The spread of each drone's start: near its start point, nearly at rest."""

    pos_range: NonNegative = 0.05
    max_tilt_deg: NonNegative = 5.0
    vel_range: NonNegative = 0.05
    rate_range: NonNegative = 0.05


@config_dataclass
class SwarmReward(RewardConfig):
    """The shared reward, weighted so that staying in the episode always pays.

    A drone starts metres from its target (2 m across a swap): with hover's weights the
    reward there is negative at every step, and ending the episode early (a crash) would
    pay better than flying; here the position terms ``alive_bonus - w_pos d`` stay
    positive within ``max_pos_error``, and the precision bonus rewards the last
    decimetre.
    """

    w_pos: NonNegative = 0.5
    alive_bonus: NonNegative = 2.0
    w_pos_fine: NonNegative = 1.0
    pos_fine_scale: Positive = 0.1
    w_progress: NonNegative = 0.0
    """Reward per metre that a drone closes on its target in a step, 1/m: the
    potential-based shaping ``w_progress (d_before - d_after)`` (Ng, Harada and Russell,
    "Policy invariance under reward transformations", 1999), which pays for heading to
    the target from the first step, where the distance terms alone change little."""
    w_vel_fine: NonNegative = 0.0
    """Weight of a cost on a drone's speed at its target, s/m:
    ``w_vel_fine * speed * exp(-d / pos_fine_scale)``. It asks a drone that has arrived
    to come to rest (success needs every drone below 0.1 m/s at the end) and leaves the
    flight across the layout to ``w_vel``."""


@config_dataclass
class SwarmTaskConfig:
    """One multi-drone task: its layout, interactions, plant, reward and episode."""

    task: SwarmTask = "swap"
    """"swap", "formation" or "multi_goal"."""
    num_drones: Count = 8
    """Drones in the world."""
    radius: Positive = 1.0
    """Swap circle / formation polygon radius, or the half-size of the start and goal
    boxes, m."""
    height: float = 1.0
    """Height of the layout's centre, m."""
    neighbours: Count = 3
    """Nearest other drones in each observation."""
    fine_error_scale: Positive | None = None
    """Length scale (m) of a second view of the error to the target, ``tanh(e / scale)``
    (3 entries) appended to each drone's observation, or None. A swap starts 2 m off, so
    a running normaliser scales the error by about a metre and leaves the last
    centimetres a tiny input; this view resolves them."""
    episode_seconds: Positive = 6.0
    """Episode length, s."""
    max_pos_error: Positive = 3.0
    """A drone this far from its target (m) ends the episode."""
    arrive_radius: Positive = 0.1
    """Success: every drone this close to its target at the end, m."""
    collision_ends: bool = True
    """A collision ends the episode (the drones involved get ``-crash_penalty``)."""
    near_distance: Positive = 0.3
    """Separation (m, between airframe spheres' surfaces) below which the proximity cost
    starts."""
    w_near: NonNegative = 1.0
    """Weight of the proximity cost ``(1 - gap / near_distance)^2`` per drone (gap: to
    its nearest other drone's sphere)."""
    interactions: section(SwarmConfig, optional=False) = SwarmConfig(downwash=True)
    """Contact and downwash between the drones (:class:`~quadjax.swarm.SwarmConfig`)."""
    plant: section(PlantConfig, optional=False) = PlantConfig(action_mode="thrust_torque")
    """Each drone's plant (:class:`~quadjax.plant.config.PlantConfig`)."""
    initial: section(SwarmInitial, optional=False) = SwarmInitial()
    """Spread of each drone's start around its start point."""
    reward: section(SwarmReward, optional=False) = SwarmReward()
    """Per-drone reward weights (:class:`SwarmReward`)."""

    def __post_init__(self):
        if self.num_drones < 2:
            raise ValueError(f"num_drones: a swarm needs at least 2 drones, got {self.num_drones}")
        spacing = 2.0 * self.radius * math.sin(math.pi / self.num_drones)
        reach = 2.0 * self.interactions.horizontal_radius
        if self.task in ("swap", "formation") and spacing <= reach:
            raise ValueError(
                f"radius: {self.num_drones} drones on a circle of {self.radius} m are "
                f"{spacing:.3f} m apart, within two airframe radii ({reach} m): they "
                "would start in contact"
            )
        if self.episode_steps < 1:
            raise ValueError(
                f"episode_seconds: shorter than one control step, got {self.episode_seconds}"
            )

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_seconds / self.plant.control_dt))


class SwarmStats(NamedTuple):
    """Per-episode counters of one world."""

    collisions: jax.Array
    """Control steps (int32) on which any two airframes overlapped."""
    min_separation: jax.Array
    """Smallest distance between two drones' centres so far, m."""
    ret: jax.Array
    """Each drone's return so far (N,)."""


class SwarmState(NamedTuple):
    """One world's episode (a pytree; vmap it for many worlds)."""

    x: jax.Array
    """Drone states (N, 13) (or (N, 13 + n) with motor dynamics)."""
    params: QuadParams
    """The vehicle every drone flies (shared)."""
    t: jax.Array
    """Control steps taken (int32)."""
    targets: jax.Array
    """Each drone's target (N, 3), world frame, m."""
    stats: SwarmStats
    """The episode's counters."""
    plant: PlantState
    """Each drone's plant (a batch of N)."""


class SwarmStep(NamedTuple):
    """What one step of a world returns (``obs`` and ``reward`` per drone)."""

    obs: jax.Array
    state: SwarmState
    reward: jax.Array
    terminated: jax.Array
    """The world's episode ended by a collision, a drone out of bounds or a non-finite
    state (one flag for the world)."""
    truncated: jax.Array
    metrics: dict


def _circle(n, radius, height, dtype, phase=0.0):
    a = 2 * jnp.pi * jnp.arange(n) / n + phase
    return jnp.stack([radius * jnp.cos(a), radius * jnp.sin(a), jnp.full(n, height)], -1).astype(
        dtype
    )


def targets(key, config: SwarmTaskConfig, dtype=jnp.float32):
    """``(starts (N, 3), targets (N, 3))`` of one episode."""
    n, r, h = config.num_drones, config.radius, config.height
    if config.task == "swap":
        start = _circle(n, r, h, dtype)
        return start, start * jnp.array([-1.0, -1.0, 1.0], dtype)  # the opposite point
    start = _line(n, 2 * r, h, dtype)
    if config.task == "formation":
        return start, _circle(n, r, h, dtype)
    # multi_goal: the points of a polygon of random size, phase and height, dealt out
    # at random (goals stay apart by at least half the formation's spacing)
    k_scale, k_phase, k_dz, k_perm = jax.random.split(key, 4)
    scale = jax.random.uniform(k_scale, (), dtype, 0.5, 1.0)
    phase = jax.random.uniform(k_phase, (), dtype, 0.0, 2 * jnp.pi)
    dz = jax.random.uniform(k_dz, (), dtype, -0.25 * r, 0.25 * r)
    goal = _circle(n, scale * r, h + dz, dtype, phase)
    return start, goal[jax.random.permutation(k_perm, n)]


def _line(n, length, height, dtype):
    x = jnp.linspace(-0.5 * length, 0.5 * length, n, dtype=dtype)
    return jnp.stack([x, jnp.full(n, -0.5 * length, dtype), jnp.full(n, height, dtype)], -1)


def observation_size(num_rotors: int, config: SwarmTaskConfig) -> int:
    """Length of one drone's observation."""
    fine = 0 if config.fine_error_scale is None else 3
    return 18 + action_size(config.plant, num_rotors) + 7 * config.neighbours + fine


def _nearest(x, config: SwarmTaskConfig):
    """Each drone's ``k`` nearest others: ``(relative pos, relative vel, mask, index)``."""
    pos = x[:, 0:3]
    vel = quat_rotate(x[:, QUAT], x[:, VEL])
    n = pos.shape[0]
    d = jnp.sum((pos[None] - pos[:, None]) ** 2, axis=-1)
    d = jnp.where(jnp.eye(n, dtype=bool), jnp.inf, d)
    k = min(config.neighbours, n - 1)
    _, idx = jax.lax.top_k(-d, k)  # (N, k), nearest first
    rel_p = pos[idx] - pos[:, None]
    rel_v = vel[idx] - vel[:, None]
    mask = jnp.ones((n, k), pos.dtype)
    pad = config.neighbours - k
    if pad:
        rel_p = jnp.pad(rel_p, ((0, 0), (0, pad), (0, 0)))
        rel_v = jnp.pad(rel_v, ((0, 0), (0, pad), (0, 0)))
        mask = jnp.pad(mask, ((0, 0), (0, pad)))
    return rel_p, rel_v, mask


def observation(state: SwarmState, config: SwarmTaskConfig):
    """Every drone's observation ``(N, obs)`` (module docstring)."""
    seen = jax.vmap(lambda p, x: observed_state(p, x, config.plant))(state.plant, state.x)
    R = quat_to_rotmat(seen[:, QUAT])
    own = [
        seen[:, 0:3] - state.targets,
        R.reshape(-1, 9),
        jnp.einsum("nij,nj->ni", R, seen[:, VEL]),
        seen[:, RATE],
        state.plant.last_action,
    ]
    rel_p, rel_v, mask = _nearest(state.x, config)
    n = state.x.shape[0]
    others = jnp.concatenate([rel_p, rel_v, mask[..., None]], axis=-1).reshape(n, -1)
    fine = []
    if config.fine_error_scale is not None:
        fine = [jnp.tanh(own[0] / config.fine_error_scale)]
    return jnp.concatenate(own + [others] + fine, axis=-1)


def reset(key, params: QuadParams, config: SwarmTaskConfig):
    """Start an episode of one world: ``(obs (N, obs), state)``."""
    k_layout, k_pose, k_plant = jax.random.split(key, 3)
    dtype = params.mass.dtype
    start, goal = targets(k_layout, config, dtype)
    n = config.num_drones
    x = jax.vmap(lambda k, c: random_pose(k, params, c, config.initial))(
        jax.random.split(k_pose, n), start
    )
    plant = jax.vmap(lambda k, s: new_plant(k, s, params, None, config.plant))(
        jax.random.split(k_plant, n), x
    )
    stats = SwarmStats(
        collisions=jnp.zeros((), jnp.int32),
        min_separation=min_separation(x[:, 0:3]),
        ret=jnp.zeros(n, dtype),
    )
    state = SwarmState(x, params, jnp.zeros((), jnp.int32), goal, stats, plant)
    return observation(state, config), state


def step(key, state: SwarmState, actions, config: SwarmTaskConfig):
    """One control step of every drone of one world (a :class:`SwarmStep`)."""
    n = config.num_drones
    n_act = action_size(config.plant, state.params.num_rotors)
    if jnp.shape(actions) != (n, n_act):
        raise ValueError(f"actions: expected shape ({n}, {n_act}), got {jnp.shape(actions)}")
    push = forces(state.x, config.interactions) if config.interactions.active else None
    keys = jax.random.split(key, n)

    def fly(k, plant, x, a, f):
        return plant_step(k, plant, x, a, state.params, config.plant, state.t, f)

    out = jax.vmap(fly, in_axes=(0, 0, 0, 0, None if push is None else 0))(
        keys, state.plant, state.x, actions, push
    )
    x, t = out.x, state.t + 1
    pos = x[:, 0:3]
    err = pos - state.targets
    dist = jnp.linalg.norm(err, axis=-1)
    speed = jnp.linalg.norm(x[:, VEL], axis=-1)
    sep = separations(pos)
    gaps = surface_gaps(pos, config.interactions, sep)
    hit = overlapping(pos, config.interactions, gaps)
    finite = out.finite & jax.vmap(is_finite)(out.plant)
    away = dist > config.max_pos_error
    crashed = away | ~finite | (hit if config.collision_ends else jnp.zeros_like(hit))
    terminated = jnp.any(crashed)
    truncated = ~terminated & (t >= config.episode_steps)
    # reward per drone: the hover reward about its own target, minus the proximity cost
    w = config.reward
    cost = (
        w.w_pos * dist
        + w.w_vel * speed
        + w.w_rate * jnp.linalg.norm(x[:, RATE], axis=-1)
        + w.w_action * jnp.sum(out.action**2, axis=-1)
    )
    at_target = jnp.exp(-dist / w.pos_fine_scale)
    bonus = w.alive_bonus + w.w_pos_fine * at_target
    if option_active(w.w_vel_fine):
        cost = cost + w.w_vel_fine * speed * at_target
    if option_active(w.w_progress):
        before = jnp.linalg.norm(state.x[:, 0:3] - state.targets, axis=-1)
        bonus = bonus + w.w_progress * (before - dist)
    gap = jnp.min(gaps, axis=1)
    near = jnp.clip(1.0 - gap / config.near_distance, 0.0, None) ** 2
    reward = bonus - cost - config.w_near * near
    reward = jnp.where(crashed, -w.crash_penalty, reward)
    reward = jnp.where(jnp.isfinite(reward), reward, -w.crash_penalty)
    st = state.stats
    stats = SwarmStats(
        collisions=st.collisions + jnp.any(hit).astype(jnp.int32),
        min_separation=jnp.minimum(st.min_separation, jnp.min(sep)),
        ret=st.ret + reward,
    )
    x = jnp.where(finite[:, None], x, state.x)  # a broken drone ends the episode in place
    new = SwarmState(x, state.params, t, state.targets, stats, out.plant)
    obs = observation(new, config)
    obs = jnp.where(jnp.isfinite(obs), obs, 0.0)
    done = terminated | truncated
    arrived = jnp.all((dist < config.arrive_radius) & (speed < 0.1))
    success = done & ~terminated & (stats.collisions == 0) & arrived
    metrics = {
        "collisions": stats.collisions,
        "min_separation": stats.min_separation,
        "mean_pos_error": jnp.mean(dist),
        "max_pos_error": jnp.max(dist),
        "is_success": success,
        "nonfinite": ~jnp.all(finite),
    }
    return SwarmStep(obs, new, reward, terminated, truncated, metrics)


def baseline_actions(state: SwarmState, config: SwarmTaskConfig, avoid=AVOID):
    """The decentralised baseline's actions ``(N, a)``: geometric control with avoidance.

    :func:`~quadjax.controllers.avoidance.swarm_control` on each drone's observed state
    (``avoid=None``: without avoidance), mapped to the plant's action mode.
    """
    seen = jax.vmap(lambda p, x: observed_state(p, x, config.plant))(state.plant, state.x)
    body = config.interactions
    gains = avoid if avoid is None else avoid._replace(radius=body.radius, radii=body.radii)
    omega = swarm_control(seen, state.targets, state.params, gains)
    return jax.vmap(lambda w, p: omega_to_command(w, state.params, config.plant, action_hover(p)))(
        omega, state.plant
    )


def rollout(key, params: QuadParams, config: SwarmTaskConfig, act):
    """Fly one episode of one world with ``act(obs, state) -> actions``; its summary.

    Returns a dict: ``success``, ``collided`` (any collision), ``collisions``,
    ``min_separation`` (m), ``final_pos_error`` (each drone's, m), ``terminated``,
    ``steps``. After the episode ends the world stays as it was (no auto-reset).
    """
    k_reset, k_run = jax.random.split(key)
    obs, state = reset(k_reset, params, config)

    def body(carry, k):
        obs, state, done, success = carry
        out = step(k, state, act(obs, state), config)
        keep = lambda a, b: jax.tree.map(lambda x, y: jnp.where(done, x, y), a, b)  # noqa: E731
        new_obs, new_state = keep((obs, state), (out.obs, out.state))
        ended = out.terminated | out.truncated
        success = jnp.where(done, success, out.metrics["is_success"])
        term = out.terminated & ~done
        return (new_obs, new_state, done | ended, success), term

    keys = jax.random.split(k_run, config.episode_steps)
    start = (obs, state, jnp.array(False), jnp.array(False))
    (_, last, _, success), term = jax.lax.scan(body, start, keys)
    dist = jnp.linalg.norm(last.x[:, 0:3] - last.targets, axis=-1)
    return {
        "success": success,
        "collided": last.stats.collisions > 0,
        "collisions": last.stats.collisions,
        "min_separation": last.stats.min_separation,
        "final_pos_error": dist,
        "terminated": jnp.any(term),
        "steps": last.t,
    }
