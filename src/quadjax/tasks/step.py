"""One control step of any task: the plant flown (start), reward and truncation (end)."""

from __future__ import annotations

import jax.numpy as jnp

from quadjax.plant.step import is_finite
from quadjax.plant.step import step as plant_step
from quadjax.tasks.episode import EnvState, EpisodeStats, integrate_error
from quadjax.tasks.task import HOVER_SUCCESS, StepResult, rmse_skip

__all__ = ["apply_action", "finish_step", "option_active", "task_step"]


def task_step(task, key, state: EnvState, action, config):
    """One control step of a task: the skeleton every task's ``step`` is.

    The task (a :class:`~quadjax.tasks.task.Task`) supplies only what is its own:
    ``errors(state, config) -> (position error vector (3,) m, velocity error m/s)``
    against its reference, ``terminated(err, config)``, ``observation(state, config,
    key)`` and ``success_at_end``; the plant (:func:`apply_action`) and the shared end
    (:func:`finish_step`) are the same for all.
    """
    a, new, finite = apply_action(state, action, config, key)
    err, vel_error = task.errors(new, config)
    new = integrate_error(new, err, config)
    obs = task.observation(new, config, key)
    # Anything non-finite (state, observation, or the plant's estimate, sensors, battery,
    # actuator queue) ends the episode: it never reaches a policy.
    finite = finite & jnp.all(jnp.isfinite(obs)) & is_finite(new.plant)
    out = finish_step(new, a, finite, task.terminated(err, config), err, vel_error, obs, config)
    done = out.terminated | out.truncated
    success = done & ~out.terminated & task.success_at_end(out.state.stats, out.state.t, config)
    return out._replace(metrics={**out.metrics, "is_success": success})


def apply_action(state: EnvState, action, config, key=None):
    """One plant step (:func:`quadjax.plant.step.step`) from the episode's state.

    Returns ``(a, new_state, finite)``: the sanitised action, the advanced state (step
    count + 1) and whether the new drone state is finite.
    """
    out = plant_step(key, state.plant, state.x, action, state.params, config.plant, state.t)
    return out.action, state._replace(x=out.x, t=state.t + 1, plant=out.plant), out.finite


def option_active(value) -> bool:
    """Whether an optional term is computed: a nonzero number, or an array.

    Traced options (the gymnax adapter passes them) always compute; a 0 weight adds 0.
    """
    return not isinstance(value, int | float) or value != 0


def finish_step(new: EnvState, a, finite, terminated, position_error, vel_error, obs, config):
    """Truncation, reward and NaN-safe outputs shared by the tasks.

    ``finite`` is false where the step produced anything non-finite: the episode then
    terminates, ``metrics["nonfinite"]`` is set, and observation and reward are made
    finite.

    ``position_error`` is the world position error vector (3,), m, ``distance`` its
    norm; ``vel_error`` the speed or velocity error norm, m/s.

    Returns a :class:`~quadjax.tasks.task.StepResult` (``final_obs`` is ``obs``); on a
    non-finite state the observation is zeros and the reward ``-reward.crash_penalty``.
    """
    terminated = terminated | ~finite
    truncated = (~terminated) & (new.t >= config.episode_steps)
    distance = jnp.linalg.norm(position_error)
    w = config.reward
    cost = (
        w.w_pos * distance
        + w.w_vel * vel_error
        + w.w_rate * jnp.linalg.norm(new.x[10:13])
        + w.w_action * jnp.sum(a * a)
    )
    if option_active(w.w_pos_z):
        cost = cost + w.w_pos_z * jnp.abs(position_error[2])
    if option_active(w.w_tilt):  # 1 - R_zz of a unit quaternion (w, x, y, z)
        cost = cost + w.w_tilt * 2.0 * (new.x[4] ** 2 + new.x[5] ** 2)
    bonus = w.alive_bonus
    if option_active(w.w_pos_fine):
        bonus = bonus + w.w_pos_fine * jnp.exp(-distance / w.pos_fine_scale)
    reward = jnp.where(terminated, -w.crash_penalty, bonus - cost)
    reward = jnp.where(jnp.isfinite(reward), reward, -w.crash_penalty)
    obs = jnp.where(finite, obs, 0.0)
    new = new._replace(stats=_update_stats(new, reward, distance, vel_error, finite, config))
    metrics = {
        "pos_error": jnp.where(finite, distance, config.max_pos_error),
        "nonfinite": ~finite,
        "episode_return": new.stats.ret,
        "episode_length": new.t,
    }
    return StepResult(obs, new, reward, terminated, truncated, obs, metrics)


def _update_stats(new: EnvState, reward, distance, vel_error, finite, config) -> EpisodeStats:
    """The running statistics after this step (``vel_error`` is the speed in hold tasks)."""
    st = new.stats
    within = (distance < HOVER_SUCCESS["pos_error_m"]) & (vel_error < HOVER_SUCCESS["speed_m_s"])
    sampled = (new.t > rmse_skip(config)) & finite
    return EpisodeStats(
        ret=st.ret + reward.astype(st.ret.dtype),
        hold=jnp.where(within & finite, st.hold + 1, 0).astype(jnp.int32),
        sq_err=st.sq_err + jnp.where(sampled, distance**2, 0.0).astype(st.sq_err.dtype),
    )
