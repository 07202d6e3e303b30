"""PettingZoo adapter: a quadjax swarm task as a ``pettingzoo.ParallelEnv`` (NumPy I/O).

    from quadjax.envs.pettingzoo_env import QuadjaxSwarmParallelEnv

    env = QuadjaxSwarmParallelEnv(task="swap", num_drones=8)
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

One jitted call per step for the whole world. The world's episode ends for every drone
together (a collision, a drone out of bounds, or the time limit), after which ``agents``
is empty, as the Parallel API asks; ``infos[agent]`` carries the task's metrics
(collisions, smallest separation, ``is_success``).
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import numpy as np

from quadjax.envs.core import make_swarm
from quadjax.optional import require
from quadjax.plant.actions import action_size
from quadjax.tasks import swarm

pettingzoo = require("pettingzoo", "quadjax.envs.pettingzoo_env")
spaces = require("gymnasium.spaces", "quadjax.envs.pettingzoo_env")

__all__ = ["QuadjaxSwarmParallelEnv"]


class QuadjaxSwarmParallelEnv(pettingzoo.ParallelEnv):
    """A multi-drone task of one world through PettingZoo's Parallel API.

    Args:
        config: a :class:`~quadjax.tasks.swarm.SwarmTaskConfig`, or ``**options``.
        params: the vehicle every drone flies.
        seed: the first episode's seed when ``reset`` gets none.
    """

    metadata = {"name": "quadjax_swarm_v0", "render_modes": []}

    def __init__(self, config: Any = None, params: Any = "crazyflie_x", seed: int = 0, **options):
        self.config, self.params = make_swarm(config, params, **options)
        self.possible_agents = [f"drone_{i}" for i in range(self.config.num_drones)]
        self.agents = []
        self.render_mode = None
        self._size = swarm.observation_size(self.params.num_rotors, self.config)
        self._n_act = action_size(self.config.plant, self.params.num_rotors)
        self._key = jax.random.PRNGKey(seed)
        self._state = None
        self._reset = jax.jit(lambda k: swarm.reset(k, self.params, self.config))
        self._step = jax.jit(lambda k, s, a: swarm.step(k, s, a, self.config))

    @functools.cache  # noqa: B019 (one space per agent, as PettingZoo asks)
    def observation_space(self, agent):
        """Unbounded float32 observation of one drone."""
        return spaces.Box(-np.inf, np.inf, (self._size,), np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent):
        """Actions in [-1, 1] per entry (float32)."""
        return spaces.Box(-1.0, 1.0, (self._n_act,), np.float32)

    def _obs(self, rows) -> dict:
        rows = np.asarray(rows, dtype=np.float32)
        return {a: rows[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``(observations, infos)`` by agent."""
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k)
        self.agents = list(self.possible_agents)
        return self._obs(obs), {a: {} for a in self.agents}

    def step(self, actions: dict):
        """One step of every drone: ``(obs, rewards, terminations, truncations, infos)``."""
        if self._state is None:
            raise RuntimeError("step() called before reset()")
        missing = set(self.agents) - set(actions)
        if missing:
            raise ValueError(f"actions: no action for {sorted(missing)}")
        stacked = np.zeros((len(self.possible_agents), self._n_act), np.float32)
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act = np.asarray(actions[a], np.float32)
                if act.shape != (self._n_act,):
                    raise ValueError(
                        f"actions[{a!r}]: expected shape ({self._n_act},), got {act.shape}"
                    )
                stacked[i] = act
        self._key, k = jax.random.split(self._key)
        out = self._step(k, self._state, stacked)
        self._state = out.state
        term, trunc = bool(out.terminated), bool(out.truncated)
        rewards = np.asarray(out.reward, np.float64)
        info = {k: np.asarray(v).item() for k, v in out.metrics.items()}
        obs = self._obs(out.obs)
        agents = self.agents
        result = (
            {a: obs[a] for a in agents},
            {a: float(rewards[i]) for i, a in enumerate(self.possible_agents) if a in agents},
            {a: term for a in agents},
            {a: trunc for a in agents},
            {a: dict(info) for a in agents},
        )
        if term or trunc:
            self.agents = []
        return result

    def state(self):
        """The world's state as one vector: every drone's state, concatenated."""
        return np.asarray(self._state.x, np.float32).reshape(-1)
