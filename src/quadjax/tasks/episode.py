"""Episode state shared by every task, and the estimates it carries between steps."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.params import QuadParams
from quadjax.plant.actions import action_size
from quadjax.plant.actuators import battery_of
from quadjax.plant.sensors import observed_accel
from quadjax.plant.state import PlantState, new_plant

if TYPE_CHECKING:
    from quadjax.tasks.config import TaskConfig

__all__ = [
    "EnvState",
    "EpisodeStats",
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
    bounds (:data:`~quadjax.tasks.task.HOVER_SUCCESS`); 0 after any step outside them."""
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
    t: jax.Array
    """Control steps taken in this episode (int32)."""
    ref: Any
    """Task reference: the target position (hover) or the trajectory's coefficients."""
    err_int: jax.Array
    """Time integral of the position error since the episode start (3, world, m s),
    clipped to +-``integral_limit``; observed when ``integral_obs`` is on, so a
    memoryless policy can cancel steady offsets (integral action)."""
    stats: EpisodeStats
    """The episode's running statistics: return, hold and tracking error, so its
    success is known at its last step."""
    plant: PlantState
    """Everything between the policy and the airframe (:class:`~quadjax.plant.state.PlantState`):
    last action, hover command, actuator, onboard loops, sensors, surroundings."""


def new_episode(
    x, params: QuadParams, ref, nominal: QuadParams | None, config: TaskConfig, key
) -> EnvState:
    """Episode state at step 0: the plant's start (:func:`~quadjax.plant.state.new_plant`)."""
    return EnvState(
        x=x,
        params=params,
        t=jnp.zeros((), jnp.int32),
        ref=ref,
        err_int=jnp.zeros(3, dtype=x.dtype),
        stats=new_stats(x.dtype),
        plant=new_plant(key, x, params, nominal, config.plant),
    )


def integrate_error(state: EnvState, err, config: TaskConfig) -> EnvState:
    """Add one control period of position error ``err`` (3,) to ``state.err_int``."""
    lim = config.observation.integral_limit
    err = jnp.nan_to_num(err, nan=0.0, posinf=lim, neginf=-lim)
    return state._replace(err_int=jnp.clip(state.err_int + err * config.control_dt, -lim, lim))


def _history_length(config) -> int:
    act = config.plant.actuator
    return 0 if act is None else act.action_history


def extra_observation_parts(config, num_rotors: int = 4) -> list[tuple[str, int]]:
    """``(name, length)`` of each entry of the optional observation tail, in order.

    ``err_int`` and ``accel`` (3 each, with ``integral_obs`` / ``accel_obs``), the
    ``action_history`` (H earlier actions, newest first), the battery's ``charge`` and
    ``fine_error`` (3, with ``fine_error_scale``).
    """
    obs = config.observation
    parts = [("err_int", 3)] if obs.integral_obs else []
    if obs.accel_obs:
        parts.append(("accel", 3))
    h = _history_length(config)
    if h:
        parts.append(("action_history", h * action_size(config.plant, num_rotors)))
    if battery_of(config.plant) is not None:
        parts.append(("charge", 1))
    if obs.fine_error_scale is not None:
        parts.append(("fine_error", 3))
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


def extra_observation(state: EnvState, config, error) -> list:
    """The optional tail of every task's observation.

    In order: error integral, accelerometer (the IMU's reading with sensors), the
    actions before the last one (newest first), the battery's state of charge, the
    squashed position error ``tanh(error / fine_error_scale)`` (``error``: the task's
    observed position error, m).
    """
    obs, plant = config.observation, state.plant
    parts = [state.err_int] if obs.integral_obs else []
    if obs.accel_obs:
        parts.append(observed_accel(plant, state.x, state.params, config.plant))
    h = _history_length(config)
    if h:
        parts.append(plant.actuator.queue[1 : h + 1].reshape(-1))
    if battery_of(config.plant) is not None:
        parts.append(plant.actuator.charge[None])
    if obs.fine_error_scale is not None:
        parts.append(jnp.tanh(error / obs.fine_error_scale))
    return parts
