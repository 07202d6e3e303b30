"""Episode state shared by every task, and the estimates it carries between steps."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.dynamics import hover_omega, specific_force
from quadjax.envs.actions import action_size, inner_loop_scales
from quadjax.envs.actuators import battery_of, new_actuator_state
from quadjax.envs.sensors import new_sensor_state, observed_accel
from quadjax.envs.surroundings import new_surroundings
from quadjax.params import QuadParams

if TYPE_CHECKING:
    from quadjax.envs.task_config import TaskConfig

__all__ = [
    "EnvState",
    "EpisodeStats",
    "action_hover",
    "estimate_hover_scale",
    "extra_observation",
    "extra_observation_parts",
    "extra_observation_size",
    "layout",
    "integrate_error",
    "new_episode",
]


class EpisodeStats(NamedTuple):
    """What the episode's statistics and its success need, carried step by step."""

    ret: jax.Array
    """Sum of the episode's rewards so far."""
    hold: jax.Array
    """Control steps (int32), ending now, with position error and speed within the hold
    bounds (:data:`~quadjax.envs.task.HOVER_SUCCESS`); 0 after any step outside them."""
    sq_err: jax.Array
    """Sum of squared position errors (m^2) over the steps after the first second (the
    tracking RMSE's samples)."""


def new_stats(dtype) -> EpisodeStats:
    """The statistics of an episode at step 0."""
    zero = jnp.zeros((), dtype)
    return EpisodeStats(ret=zero, hold=jnp.zeros((), jnp.int32), sq_err=zero)


class EnvState(NamedTuple):
    """State of one episode of any quadjax task (a pytree; vmap it for a batch)."""

    x: jax.Array
    """Simulator state (13,), or (13 + n,) with motor dynamics."""
    params: QuadParams
    """The physics this drone flies in this episode (domain randomisation samples it)."""
    last_action: jax.Array
    """Previous action (n,), part of the observation."""
    t: jax.Array
    """Control steps taken in this episode (int32)."""
    ref: Any
    """Task reference: the target position (hover) or the trajectory's coefficients."""
    u_hover: jax.Array
    """Rotor speeds (n,) that action 0 commands: hover of the NOMINAL vehicle (rad/s).

    With domain randomisation the true physics in ``params`` differ; the action mapping,
    like a real flight controller's, only knows the nominal vehicle."""
    err_int: jax.Array
    """Time integral of the position error since the episode start (3, world, m s),
    clipped to +-``integral_limit``; observed when the task's ``integral_obs`` is on, so a
    memoryless policy can cancel steady offsets (integral action)."""
    hover_scale: jax.Array
    """Online estimate of the hover thrust over the nominal vehicle's (dimensionless, 1 at
    the start); with the task's ``hover_estimator_tau`` the action mapping is centred on
    it (:func:`action_hover`), else it stays 1."""
    last_omega: jax.Array
    """Rotor speed commands (n,) of the previous control period, rad/s (the hover
    command at the start): what the accelerometer reading is taken under."""
    surroundings: Any = None
    """Wind and push of the episode (:class:`~quadjax.envs.surroundings.Surroundings`),
    or None when the task has neither (then nothing is carried or computed)."""
    actuator: Any = None
    """Action queue, latency and battery of the episode
    (:class:`~quadjax.envs.actuators.ActuatorState`), or None when all are off."""
    controller: Any = None
    """The onboard PID loops' memory in the "ctbr" and "attitude" action modes
    (:class:`~quadjax.envs.actions.InnerLoop`), else None."""
    sensors: Any = None
    """IMU, motion capture and the estimate a policy observes through
    (:class:`~quadjax.envs.sensors.SensorState`), or None (the true state is observed)."""
    stats: Any = None
    """The episode's running statistics (:class:`EpisodeStats`): return, hold and
    tracking error, so its success is known at its last step."""


SURROUNDINGS_KEY = 0x5EED
"""Folded into a reset's or step's key for the wind and pushes (their draws leave the
task's own draws as they were without them)."""
ACTUATOR_KEY = 0xAC7
"""Folded into a reset's or step's key for the latency, battery and motor noise."""
SENSORS_KEY = 0x5E45
"""Folded into a reset's or step's key for the sensors' noise, biases and dropouts."""


def new_episode(
    x, params: QuadParams, ref, nominal: QuadParams | None = None, config=None, key=None
) -> EnvState:
    """Episode state at step 0: no previous action, action mapping on ``nominal``.

    ``key`` draws the episode's wind and pushes when ``config`` has them.
    """
    u_hover = hover_omega(params if nominal is None else nominal)
    n_act = params.num_rotors if config is None else action_size(config, params.num_rotors)
    surroundings = actuator = controller = sensors = None
    if config is not None and key is not None:
        k = jax.random.fold_in(key, SURROUNDINGS_KEY)
        surroundings = new_surroundings(k, config, params, x.dtype)
        k = jax.random.fold_in(key, ACTUATOR_KEY)
        actuator = new_actuator_state(k, config, n_act, x.dtype)
        if config.sensors is not None:
            k = jax.random.fold_in(key, SENSORS_KEY)
            sensors = new_sensor_state(k, x, u_hover, params, config)
    if config is not None:
        controller = inner_loop_scales(x, params if nominal is None else nominal, config)
    return EnvState(
        x=x,
        params=params,
        last_action=jnp.zeros(n_act, dtype=x.dtype),
        t=jnp.zeros((), jnp.int32),
        ref=ref,
        u_hover=u_hover,
        err_int=jnp.zeros(3, dtype=x.dtype),
        hover_scale=jnp.ones((), dtype=x.dtype),
        last_omega=u_hover,
        surroundings=surroundings,
        actuator=actuator,
        controller=controller,
        sensors=sensors,
        stats=new_stats(x.dtype),
    )


def action_hover(state: EnvState):
    """Rotor speeds (n,) that action 0 commands now: nominal hover x sqrt(hover estimate)."""
    return state.u_hover * jnp.sqrt(state.hover_scale)


_HOVER_SCALE_LIMITS = (0.5, 2.0)
"""Clip of the hover-thrust estimate, in nominal hover thrusts."""


def estimate_hover_scale(state: EnvState, config) -> jax.Array:
    """One update of the hover-thrust estimate from the accelerometer (cf. PX4's).

    The body-z specific force under the last rotor command, over what the nominal vehicle
    would give under it (``g * mean((omega / u_hover)^2)``, as ``u_hover`` hovers the
    nominal vehicle), is the true thrust per unit mass relative to nominal, rho, whatever
    the attitude; hover then needs ``1 / rho`` times the nominal thrust. A first-order
    filter with time constant ``config.hover_estimator_tau`` follows it; readings under
    less than a third of the nominal hover thrust (rotors near idle) are skipped.
    """
    p = state.params
    omega = state.last_omega
    f_z = specific_force(state.x, omega, p)[2]
    predicted = p.gravity * jnp.mean((omega / state.u_hover) ** 2)
    valid = (predicted > p.gravity / 3.0) & (f_z > 0.0)
    # A non-finite state fails `valid` (NaN > 0 is false): the estimate is kept as it was.
    target = jnp.clip(predicted / jnp.where(valid, f_z, 1.0), *_HOVER_SCALE_LIMITS)
    gain = config.control_dt / config.hover_estimator_tau
    new = state.hover_scale + jnp.where(valid, gain * (target - state.hover_scale), 0.0)
    return new.astype(state.hover_scale.dtype)


def integrate_error(state: EnvState, err, config: TaskConfig) -> EnvState:
    """Add one control period of position error ``err`` (3,) to ``state.err_int``."""
    lim = config.integral_limit
    err = jnp.nan_to_num(err, nan=0.0, posinf=lim, neginf=-lim)
    return state._replace(err_int=jnp.clip(state.err_int + err * config.control_dt, -lim, lim))


def _history_length(config) -> int:
    act = config.actuator
    return 0 if act is None else act.action_history


def extra_observation_parts(config, num_rotors: int = 4) -> list[tuple[str, int]]:
    """``(name, length)`` of each entry of the optional observation tail, in order.

    ``err_int`` and ``accel`` (3 each, with ``integral_obs`` / ``accel_obs``), the
    ``action_history`` (H earlier actions, newest first) and the battery's ``charge``.
    """
    parts = [("err_int", 3)] if config.integral_obs else []
    if config.accel_obs:
        parts.append(("accel", 3))
    h = _history_length(config)
    if h:
        parts.append(("action_history", h * action_size(config, num_rotors)))
    if battery_of(config) is not None:
        parts.append(("charge", 1))
    return parts


def extra_observation_size(config, num_rotors: int = 4) -> int:
    """Length of the optional observation tail (:func:`extra_observation_parts`)."""
    return sum(n for _, n in extra_observation_parts(config, num_rotors))


def layout(parts: list[tuple[str, int]]) -> dict[str, slice]:
    """Named slices of a vector made of ``parts`` (``(name, length)``, in order)."""
    out, start = {}, 0
    for name, n in parts:
        out[name] = slice(start, start + n)
        start += n
    return out


def extra_observation(state: EnvState, config) -> list:
    """The optional tail of every task's observation.

    In order: error integral, accelerometer (the IMU's reading with sensors), the
    actions before the last one (newest first), the battery's state of charge.
    """
    parts = [state.err_int] if config.integral_obs else []
    if config.accel_obs:
        parts.append(observed_accel(state, config))
    h = _history_length(config)
    if h:
        parts.append(state.actuator.queue[1 : h + 1].reshape(-1))
    if battery_of(config) is not None:
        parts.append(state.actuator.charge[None])
    return parts
