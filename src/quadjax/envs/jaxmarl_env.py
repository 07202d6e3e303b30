"""JaxMARL adapter: a quadjax swarm task as a ``jaxmarl`` ``MultiAgentEnv``.

For JAX multi-agent RL written against JaxMARL 0.2 (IPPO, MAPPO loops)::

    from quadjax.envs.jaxmarl_env import QuadjaxSwarmEnv

    env = QuadjaxSwarmEnv(task="swap", num_drones=8)
    obs, state = env.reset(key)                      # {"drone_0": (obs,), ...}
    obs, state, rewards, dones, infos = env.step(key, state, actions)

Agents are ``drone_0 ... drone_{N-1}``; observations, actions and rewards are per agent
(:mod:`quadjax.tasks.swarm`), ``dones`` per agent and ``"__all__"`` (the world's episode
ends for all its drones together). Auto-reset is quadjax's
(:func:`~quadjax.envs.autoreset.auto_reset`): where the episode ended, ``obs`` and
``state`` start the next one (or ``reset_state``, when given).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp

from quadjax.envs.autoreset import auto_reset
from quadjax.envs.core import make_swarm
from quadjax.optional import require
from quadjax.plant.actions import action_size
from quadjax.tasks import swarm

multi_agent_env = require("jaxmarl.environments.multi_agent_env", "quadjax.envs.jaxmarl_env")
spaces = require("jaxmarl.environments.spaces", "quadjax.envs.jaxmarl_env")

__all__ = ["QuadjaxSwarmEnv"]


class QuadjaxSwarmEnv(multi_agent_env.MultiAgentEnv):
    """A multi-drone task of one world (vmap for many worlds).

    Args:
        config: a :class:`~quadjax.tasks.swarm.SwarmTaskConfig`, or ``**options``.
        params: the vehicle every drone flies.
    """

    def __init__(self, config: Any = None, params: Any = "crazyflie_x", **options: Any):
        self.config, self.params = make_swarm(config, params, **options)
        n = self.config.num_drones
        super().__init__(num_agents=n)
        self.agents = [f"drone_{i}" for i in range(n)]
        size = swarm.observation_size(self.params.num_rotors, self.config)
        n_act = action_size(self.config.plant, self.params.num_rotors)
        self.observation_spaces = {a: spaces.Box(-jnp.inf, jnp.inf, (size,)) for a in self.agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (n_act,)) for a in self.agents}

    def _split(self, rows) -> dict:
        return {a: rows[i] for i, a in enumerate(self.agents)}

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        """Start an episode: ``(obs by agent, state)``."""
        obs, state = swarm.reset(key, self.params, self.config)
        return self._split(obs), state

    def get_obs(self, state) -> dict:
        """Every agent's observation of ``state``."""
        return self._split(swarm.observation(state, self.config))

    def step_env(self, key, state, actions: dict):
        """One step without auto-reset: ``(obs, state, rewards, dones, infos)``."""
        stacked = jnp.stack([actions[a] for a in self.agents])
        out = swarm.step(key, state, stacked, self.config)
        done = out.terminated | out.truncated
        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        infos = {**out.metrics, "terminated": out.terminated, "truncated": out.truncated}
        return self._split(out.obs), out.state, self._split(out.reward), dones, infos

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key, state, actions: dict, reset_state=None):
        """Step, and start the next episode where this one ended (quadjax's auto-reset)."""
        key, key_reset = jax.random.split(key)
        obs, new, rewards, dones, infos = self.step_env(key, state, actions)
        if reset_state is None:
            obs, new = auto_reset(dones["__all__"], (obs, new), self.reset, key_reset)
        else:
            fresh = (self.get_obs(reset_state), reset_state)
            obs, new = auto_reset(dones["__all__"], (obs, new), fresh)
        return obs, new, rewards, dones, infos

    @property
    def name(self) -> str:
        """Environment name."""
        return f"quadjax_swarm_{self.config.task}"
