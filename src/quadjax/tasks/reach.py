"""Reach task: fly to a random goal and hold it, as pure functions for one drone.

Each episode starts near ``config.start`` (the shared initial-state spread, gentler
than hover's by default) with a goal drawn uniformly in ``start + [-goal_range,
goal_range]^3``. The observation is the hover task's (position error to the goal,
rotation matrix, world velocity, body rates, last action, optional extras), so a hover
policy is a valid starting point. Terminate when the distance to the goal exceeds
``max_pos_error`` or the state stops being finite; truncate after ``episode_seconds``.
Success: no crash, and at the goal (hover's hold criterion) over the last second.

This module and one line in :mod:`quadjax.registry` are all the task needs: every
adapter and the evaluation read :data:`TASK`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

import quadjax.tasks.hover as hover
from quadjax.params import QuadParams
from quadjax.schema import NonNegative, Point, Positive, config_dataclass, section
from quadjax.tasks.config import Degrees180, InitialConfig, TaskConfig
from quadjax.tasks.episode import EnvState, new_episode
from quadjax.tasks.hover import observation, random_pose
from quadjax.tasks.step import task_step
from quadjax.tasks.task import StepResult

__all__ = ["TASK", "ReachConfig", "reset", "step"]


@config_dataclass
class ReachInitial(InitialConfig):
    """The reach task's initial spread: calmer than hover's."""

    pos_range: NonNegative = 0.1
    max_tilt_deg: Degrees180 = 30.0
    vel_range: NonNegative = 0.3
    rate_range: NonNegative = 0.3


@config_dataclass
class ReachConfig(TaskConfig):
    """Static configuration of the reach task (shared options: :class:`TaskConfig`)."""

    start: Point = (0.0, 0.0, 0.0)
    """Centre of the initial positions, world frame, m."""
    goal_range: NonNegative = 1.0
    """Goal offset from ``start``: uniform in [-goal_range, goal_range]^3, m."""
    # Different defaults from hover: a calmer start, a far goal, room to fly to it.
    max_pos_error: Positive = 2.5
    initial: section(ReachInitial, optional=False) = ReachInitial()
    """Spread of the initial state around ``start`` (:class:`ReachInitial`)."""

    def __post_init__(self):
        super().__post_init__()
        reach = 3**0.5 * (self.goal_range + self.initial.pos_range)
        if self.max_pos_error <= reach:
            raise ValueError(
                f"max_pos_error: must exceed the farthest start-to-goal distance sqrt(3) "
                f"(goal_range + initial.pos_range) = {reach:.3f} m, got {self.max_pos_error!r}"
            )


def reset(key, params: QuadParams, config: ReachConfig = ReachConfig(), nominal=None):
    """Start an episode near ``start`` with a random goal: ``(obs, state)``."""
    k_goal, k_pose, k_obs = jax.random.split(key, 3)
    dtype = params.mass.dtype
    start = jnp.asarray(config.start, dtype)
    r = config.goal_range
    goal = start + jax.random.uniform(k_goal, (3,), dtype, -r, r)
    x = random_pose(k_pose, params, start, config.initial)
    state = new_episode(x, params, goal, nominal, config, key)
    return observation(state, config, k_obs), state


def terminated(err, config: ReachConfig):
    """Farther than ``max_pos_error`` from the goal."""
    return jnp.linalg.norm(err) > config.max_pos_error


def step(key, state: EnvState, action, config: ReachConfig = ReachConfig()) -> StepResult:
    """One control step (a :class:`~quadjax.tasks.task.StepResult`)."""
    return task_step(TASK, key, state, action, config)


TASK = dataclasses.replace(
    hover.TASK,
    name="reach",
    config_cls=ReachConfig,
    reset=reset,
    step=step,
    terminated=terminated,
)
"""Hover's observation, reference, success criterion and headline error; its own reset,
step and config."""
