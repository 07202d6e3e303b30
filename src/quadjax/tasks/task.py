"""The task interface every adapter and the evaluation rely on, and the named step result.

A task is a module with pure functions for ONE drone (gymnax style) and a ``TASK``
object that bundles them with the facts adapters need: its config class, observation
size, reference at a time, success criterion and headline error. Adapters (Brax,
Gymnasium, SB3, gymnax), :class:`~quadjax.envs.QuadEnv` and
:mod:`quadjax.training.evaluation` read these, never the task's name, so a new task is
its module plus one line in :mod:`quadjax.registry`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "HOVER_SUCCESS",
    "StepResult",
    "Task",
    "drawable_path",
    "hold_success",
    "hold_success_at_end",
    "hold_window",
    "rmse_skip",
    "rmse_success_at_end",
    "reference_path",
    "rmse_success",
    "TRACK_SUCCESS_RMSE_M",
]


class StepResult(NamedTuple):
    """What one control step returns, in every adapter's core (fields by name).

    Without auto-reset ``final_obs`` is ``obs``. With auto-reset, where an episode ended,
    ``obs`` and ``state`` already belong to the new episode and ``final_obs`` is the
    ended episode's last observation.
    """

    obs: jax.Array
    """Observation after the step (the new episode's first where one ended)."""
    state: Any
    """The :class:`~quadjax.envs.EnvState` after the step."""
    reward: jax.Array
    """Reward of the step (``-crash_penalty`` on termination)."""
    terminated: jax.Array
    """The episode ended by failure (position error limit or non-finite state)."""
    truncated: jax.Array
    """The episode reached its time limit (and did not terminate)."""
    final_obs: jax.Array
    """The observation the step produced, before any auto-reset replaced it."""
    metrics: dict
    """Per-step diagnostics, e.g. ``pos_error`` (m)."""


HOVER_SUCCESS = {"pos_error_m": 0.05, "speed_m_s": 0.1, "window_s": 1.0}
"""Hold criterion: over the last ``window_s`` of the episode, position error and speed
below these bounds at every control step."""
TRACK_SUCCESS_RMSE_M = 0.1
"""Tracking criterion: position RMSE after the first second below this, m."""


def hold_window(config) -> int:
    """Control steps of :data:`HOVER_SUCCESS`'s closing window (its ``window_s``)."""
    return int(round(HOVER_SUCCESS["window_s"] / config.control_dt))


def hold_success(alive, pos_error, speed, rmse, config):
    """Success of a hold task: no crash, and within :data:`HOVER_SUCCESS` at the end."""
    del rmse
    window = hold_window(config)
    ok = jnp.all(pos_error[-window:] < HOVER_SUCCESS["pos_error_m"])
    return alive & ok & jnp.all(speed[-window:] < HOVER_SUCCESS["speed_m_s"])


def rmse_skip(config) -> int:
    """Control steps left out of the tracking RMSE at the start: the first second."""
    return min(int(round(1.0 / config.control_dt)), config.episode_steps - 1)


def hold_success_at_end(stats, t, config):
    """:func:`hold_success` from the running statistics, at an episode's last step."""
    del t
    return stats.hold >= hold_window(config)


def rmse_success_at_end(stats, t, config):
    """:func:`rmse_success` from the running statistics, at an episode's last step."""
    n = jnp.maximum(t - rmse_skip(config), 1)
    return jnp.sqrt(stats.sq_err / n) < TRACK_SUCCESS_RMSE_M


def rmse_success(alive, pos_error, speed, rmse, config):
    """Success of a tracking task: no crash and RMSE below :data:`TRACK_SUCCESS_RMSE_M`."""
    del pos_error, speed, config
    return alive & (rmse < TRACK_SUCCESS_RMSE_M)


@dataclasses.dataclass(frozen=True)
class Task:
    """One learning task: its pure functions and the facts adapters and evaluation need.

    All functions act on one drone; ``jax.vmap`` them for a batch.
    """

    name: str
    """Registry name, e.g. ``"hover"``."""
    config_cls: type
    """Its frozen config dataclass (a :class:`~quadjax.tasks.config.TaskConfig`)."""
    reset: Callable
    """``reset(key, params, config, nominal=None) -> (obs, EnvState)``."""
    step: Callable
    """``step(key, state, action, config) -> StepResult``: the shared skeleton
    (:func:`~quadjax.tasks.step.task_step`) over this task's functions."""
    errors: Callable
    """``errors(state, config) -> (err, vel_error)``: the position error vector (3,) from
    the reference at the state's step (world frame, m) and the velocity error (m/s)."""
    terminated: Callable
    """``terminated(err, config) -> bool``: the task's own end of an episode (a non-finite
    state ends one in every task)."""
    observation: Callable
    """``observation(state, config, key=None) -> obs``: what the policy sees of a state
    (noise added when ``key`` is given)."""
    observation_size: Callable
    """``observation_size(num_rotors, config) -> int``."""
    observation_parts: Callable
    """``observation_parts(num_rotors, config) -> [(name, length), ...]``: the
    observation's entries in order (:attr:`QuadEnv.obs_layout` names their slices)."""
    reference: Callable
    """``reference(state, t_steps, config) -> (pos, vel, acc)``, world frame, at control
    step ``t_steps`` of the state's episode."""
    success: Callable
    """``success(alive, pos_error, speed, rmse, config) -> bool`` of one evaluated episode
    (``pos_error`` and ``speed`` per control step)."""
    success_at_end: Callable
    """``success_at_end(stats, t, config) -> bool``: the same rule from the running
    :class:`~quadjax.tasks.episode.EpisodeStats` at step ``t``, the episode's last (what
    adapters report as ``is_success``)."""
    error_metric: str
    """The report's headline error: ``"final_pos_error_m"`` or ``"rmse_m"``."""

    def __reduce__(self):
        # Pickle by registry name: the same object comes back, functions and all.
        from quadjax.registry import get_task

        return (get_task, (self.name,))


def reference_path(task: Task, state, config) -> np.ndarray:
    """Reference positions (M, 3) over one episode of ``state`` (one drone), for drawing.

    A constant reference (a target) comes back as one point.
    """
    steps = jnp.arange(config.episode_steps + 1)
    return drawable_path(jax.vmap(lambda t: task.reference(state, t, config)[0])(steps))


def drawable_path(path) -> np.ndarray:
    """Reference positions (M, 3) to draw: one point if they never move (a target)."""
    path = np.asarray(path)
    return path[:1] if np.allclose(path, path[0]) else path
