"""Brax view of a swarm task for parameter-shared training: every drone is a batch row.

``ppo.train(environment=SwarmRowsEnv(task="swap", num_drones=8), num_envs=W * N,
episode_length=env.episode_length, wrap_env_fn=wrap_swarm_for_training, ...)`` trains one
policy that every drone flies (parameter sharing): Brax sees ``W * N`` rows of one
drone's observation (its own state, its target, its ``k`` nearest neighbours' relative
states, masked; :mod:`quadjax.tasks.swarm`), action and reward, while the ``W`` worlds
step together underneath. A world's rows start, end and restart together: ``done`` is
the world's termination (a collision, a drone out of bounds); the time limit is Brax's
``EpisodeWrapper``'s, set to the task's episode; :class:`SwarmAutoReset` restarts the
worlds that ended, through quadjax's one auto-reset.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from quadjax.envs.autoreset import auto_reset
from quadjax.envs.brax_env import restart_counts
from quadjax.envs.core import make_swarm
from quadjax.optional import require
from quadjax.plant.actions import action_size
from quadjax.tasks import swarm

_base = require("brax.envs.base", "quadjax.envs.swarm_brax")
Env, State, Wrapper = _base.Env, _base.State, _base.Wrapper

__all__ = ["SwarmAutoReset", "SwarmRowsEnv", "wrap_swarm_for_training"]

RESET_KEY = "world_reset_key"
"""``info`` entry of each world's key for its next episode, should this one end."""
METRICS = ("collisions", "min_separation", "mean_pos_error", "is_success")
"""The world's metrics every row of it carries (Brax sums them over an episode)."""


class SwarmRowsEnv(Env):
    """A swarm task's worlds as batch rows, one per drone (already batched: no VmapWrapper).

    ``reset`` takes a batch of keys ``(W * N, 2)`` and starts ``W`` worlds (one key per
    world: every ``N``-th). Arguments as :func:`~quadjax.envs.core.make_swarm`.
    """

    def __init__(self, config: Any = None, params: Any = "crazyflie_x", **options: Any):
        self.config, self.params = make_swarm(config, params, **options)
        self.num_drones = self.config.num_drones

    @property
    def observation_size(self) -> int:
        """One drone's observation length."""
        return swarm.observation_size(self.params.num_rotors, self.config)

    @property
    def action_size(self) -> int:
        """One drone's action length."""
        return action_size(self.config.plant, self.params.num_rotors)

    @property
    def backend(self) -> str:
        """Physics backend name."""
        return "quadjax"

    @property
    def episode_length(self) -> int:
        """The task's episode in control steps (pass it to ``ppo.train``)."""
        return self.config.episode_steps

    def _worlds(self, rows):
        if rows % self.num_drones:
            raise ValueError(
                f"num_envs: {rows} rows are not whole worlds of {self.num_drones} drones"
            )
        return rows // self.num_drones

    def _rows(self, a):
        return a.reshape((-1,) + a.shape[2:])

    def start(self, key):
        """One world's fresh start ``(obs (N, obs), state)``."""
        return swarm.reset(key, self.params, self.config)

    def reset(self, rng: jax.Array) -> State:
        """Start ``W`` worlds from keys ``(W * N, 2)``."""
        w = self._worlds(rng.shape[0])
        keys = rng[:: self.num_drones]
        k_start, k_next = jax.vmap(jax.random.split, out_axes=1)(keys)
        obs, worlds = jax.vmap(self.start)(k_start)
        rows = w * self.num_drones
        zero = jnp.zeros(rows, obs.dtype)
        return State(
            pipeline_state=worlds,
            obs=self._rows(obs),
            reward=zero,
            done=zero,
            metrics={name: zero for name in METRICS},
            info={"world_rng": k_next, RESET_KEY: k_next},
        )

    def step(self, state: State, action: jax.Array) -> State:
        """Every world one control step; ``done``: the world's termination, per row."""
        n = self.num_drones
        w = action.shape[0] // n
        keys = jax.vmap(lambda k: jax.random.split(k, 3))(state.info["world_rng"])
        out = jax.vmap(lambda k, s, a: swarm.step(k, s, a, self.config))(
            keys[:, 1], state.pipeline_state, action.reshape(w, n, -1)
        )
        dtype = state.obs.dtype
        per_row = lambda v: jnp.repeat(jnp.asarray(v, dtype), n)  # noqa: E731
        metrics = {name: per_row(out.metrics[name]) for name in METRICS}
        return state.replace(
            pipeline_state=out.state,
            obs=self._rows(out.obs),
            reward=out.reward.reshape(-1).astype(dtype),
            done=per_row(out.terminated),
            metrics={**state.metrics, **metrics},
            info={**state.info, "world_rng": keys[:, 0], RESET_KEY: keys[:, 2]},
        )


class SwarmAutoReset(Wrapper):
    """Restart the worlds whose episode ended (terminated, or Brax's time limit)."""

    def step(self, state: State, action: jax.Array) -> State:
        """Step; the rows of an ended world hold its next episode's start."""
        state = self.env.step(restart_counts(state), action)
        env = self.env.unwrapped
        n = env.num_drones
        ended = state.done.reshape(-1, n)[:, 0] != 0
        obs = state.obs.reshape((-1, n) + state.obs.shape[1:])
        obs, worlds = auto_reset(
            ended, (obs, state.pipeline_state), env.start, state.info[RESET_KEY]
        )
        return state.replace(pipeline_state=worlds, obs=obs.reshape(state.obs.shape))


def wrap_swarm_for_training(
    env, episode_length: int = 1000, action_repeat: int = 1, randomization_fn=None
):
    """``ppo.train``'s ``wrap_env_fn`` for :class:`SwarmRowsEnv`: Episode, then auto-reset."""
    if randomization_fn is not None:
        raise ValueError("randomization_fn: not supported by the swarm rows (use the plant)")
    from brax.envs.wrappers import training as brax_training

    return SwarmAutoReset(brax_training.EpisodeWrapper(env, episode_length, action_repeat))
