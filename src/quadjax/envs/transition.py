"""One control step of any task: the action flown (start), reward and truncation (end)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from quadjax.envs.actions import action_size, advance, command_to_omega
from quadjax.envs.episode import (
    SURROUNDINGS_KEY,
    EnvState,
    action_hover,
    estimate_hover_scale,
)
from quadjax.envs.mixer import sanitize_action
from quadjax.envs.surroundings import step_surroundings, surroundings_forcing
from quadjax.envs.task import StepResult
from quadjax.envs.task_config import TaskConfig

__all__ = ["apply_action", "finish_step", "option_active"]


def apply_action(state: EnvState, action, config: TaskConfig, key=None):
    """Check and map the action, then fly one control period.

    The episode's wind and push (if any) act over the period; ``key`` then advances them.

    Returns ``(a, new_state, finite)``: the sanitised action, the advanced state (step
    count + 1) and whether the new drone state is finite.
    """
    p = state.params
    n = action_size(config, p.num_rotors)
    if jnp.shape(action) != (n,):
        raise ValueError(f"action: expected shape ({n},), got {jnp.shape(action)}")
    a = sanitize_action(action, state.x.dtype)
    u = command_to_omega(a, p, config, action_hover(state))
    s = state.surroundings
    forcing = surroundings_forcing(s, config.wind, state.t * config.control_dt)
    x = advance(state.x, u, p, config.control_dt, config.substeps, **forcing)
    if s is not None:
        if key is None:
            raise ValueError("key: a task with wind or pushes needs the step's key")
        k = jax.random.fold_in(key, SURROUNDINGS_KEY)
        s = step_surroundings(k, s, config, p, state.t + 1)
    new = state._replace(x=x, last_action=a, t=state.t + 1, last_omega=u, surroundings=s)
    if config.hover_estimator_tau > 0:  # the reading after this period, for the next
        new = new._replace(hover_scale=estimate_hover_scale(new, config))
    return a, new, jnp.all(jnp.isfinite(x))


def option_active(value) -> bool:
    """Whether an optional term is computed: a nonzero number, or an array.

    Traced options (the gymnax adapter passes them) always compute; a 0 weight adds 0.
    """
    return not isinstance(value, int | float) or value != 0


def finish_step(new: EnvState, a, finite, terminated, position_error, vel_error, obs, config):
    """Truncation, reward and NaN-safe outputs shared by the tasks.

    ``position_error`` is the world position error vector (3,), m, ``distance`` its
    norm; ``vel_error`` the speed or velocity error norm, m/s.

    Returns a :class:`~quadjax.envs.task.StepResult` (``final_obs`` is ``obs``); on a
    non-finite state the observation is zeros and the reward ``-crash_penalty``.
    """
    terminated = terminated | ~finite
    truncated = (~terminated) & (new.t >= config.episode_steps)
    distance = jnp.linalg.norm(position_error)
    cost = (
        config.w_pos * distance
        + config.w_vel * vel_error
        + config.w_rate * jnp.linalg.norm(new.x[10:13])
        + config.w_action * jnp.sum(a * a)
    )
    if option_active(config.w_pos_z):
        cost = cost + config.w_pos_z * jnp.abs(position_error[2])
    if option_active(config.w_tilt):  # 1 - R_zz of a unit quaternion (w, x, y, z)
        cost = cost + config.w_tilt * 2.0 * (new.x[4] ** 2 + new.x[5] ** 2)
    bonus = config.alive_bonus
    if option_active(config.w_pos_fine):
        bonus = bonus + config.w_pos_fine * jnp.exp(-distance / config.pos_fine_scale)
    reward = jnp.where(terminated, -config.crash_penalty, bonus - cost)
    reward = jnp.where(jnp.isfinite(reward), reward, -config.crash_penalty)
    obs = jnp.where(finite, obs, 0.0)
    metrics = {"pos_error": jnp.where(finite, distance, config.max_pos_error)}
    return StepResult(obs, new, reward, terminated, truncated, obs, metrics)
