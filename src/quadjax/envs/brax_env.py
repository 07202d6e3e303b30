"""Brax adapter: ``brax.envs.Env`` subclasses, registered as "quadjax_<task>".

Importing this module registers one name per task of :mod:`quadjax.registry`
("quadjax_hover", "quadjax_track", "quadjax_reach") with
``brax.envs.register_environment``::

    import quadjax.envs.brax_env  # noqa: F401  (registers the environments)
    from brax import envs
    from brax.training.agents.ppo import train as ppo

    env = envs.get_environment("quadjax_hover", randomization="default")
    make_policy, params, metrics = ppo.train(environment=env, num_timesteps=..., ...)

The env works unchanged with ``ppo.train``'s default wrapping (Vmap, Episode, AutoReset):
Brax's ``AutoResetWrapper`` restores ``info['first_pipeline_state']`` / ``info['first_obs']``
when an episode ends, so every ``step`` here refreshes those two entries with a NEW
random initial state and newly sampled physics. Auto-resets therefore draw fresh
episodes, not a cached first state. Time limits come from ``ppo.train(episode_length=...)``
(Brax's ``EpisodeWrapper`` sets ``info['truncation']``); ``done`` here means termination.

With ``privileged_obs=True`` the observation is a dict: ``"state"``, what the policy sees,
and ``"privileged_state"``, the same followed by the factors the episode's physics were
drawn with (:func:`~quadjax.envs.randomization.drawn_factors`), for an asymmetric
actor-critic (``make_ppo_networks(..., value_obs_key="privileged_state")``): the critic,
needed only in training, knows the vehicle; the policy still flies from the observation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs import register_environment
from brax.envs.base import Env, State

from quadjax.envs.core import QuadEnv
from quadjax.envs.randomization import drawn_factors
from quadjax.registry import brax_name, task_names
from quadjax.schema import check

__all__ = ["QuadjaxBraxEnv", "HoverBraxEnv", "TrackBraxEnv"]


class QuadjaxBraxEnv(Env):
    """A :class:`~quadjax.envs.QuadEnv` as a Brax environment.

    ``pipeline_state`` is the quadjax :class:`~quadjax.envs.EnvState` (drone state, its
    physics, task reference), so domain-randomised parameters live in the env state.
    Keyword arguments go to :class:`~quadjax.envs.QuadEnv`; ``privileged_obs`` adds the
    critic's observation (module docstring).
    """

    def __init__(self, task: str = "hover", privileged_obs: bool = False, **kwargs):
        check("privileged_obs", privileged_obs, bool)
        self.quad_env = QuadEnv(task, **kwargs)
        self.privileged_obs = privileged_obs

    @property
    def observation_size(self):
        """Length of the observation vector; with ``privileged_obs``, the shape per key."""
        n = self.quad_env.observation_size
        if not self.privileged_obs:
            return n
        return {"state": (n,), "privileged_state": (n + self.num_factors,)}

    @property
    def num_factors(self) -> int:
        """Length of the physics factors in the privileged observation."""
        return drawn_factors(self.quad_env.params, self.quad_env.params).shape[0]

    def _obs(self, obs, s):
        if not self.privileged_obs:
            return obs
        factors = drawn_factors(s.params, self.quad_env.params).astype(obs.dtype)
        return {"state": obs, "privileged_state": jnp.concatenate([obs, factors - 1.0])}

    @property
    def action_size(self) -> int:
        """Length of the action vector (rotor count)."""
        return self.quad_env.action_size

    @property
    def backend(self) -> str:
        """Physics backend name (quadjax's own model)."""
        return "quadjax"

    @property
    def episode_length(self) -> int:
        """The task's episode length in control steps (pass it to ``ppo.train``)."""
        return self.quad_env.episode_steps

    def reset(self, rng: jax.Array) -> State:
        """Start an episode (fresh state and physics)."""
        k_reset, k_next = jax.random.split(rng)
        obs, s = self.quad_env.reset(k_reset)
        zero = jnp.zeros((), dtype=obs.dtype)
        metrics = {"pos_error": jnp.linalg.norm(s.x[0:3] - self.quad_env.reference(s, s.t)[0])}
        return State(
            pipeline_state=s,
            obs=self._obs(obs, s),
            reward=zero,
            done=zero,
            metrics=metrics,
            info={"rng": k_next},
        )

    def step(self, state: State, action: jax.Array) -> State:
        """One control step; refreshes the auto-reset state Brax's wrapper will use."""
        info = dict(state.info)
        refresh = "first_obs" in info  # wrapped by brax's AutoResetWrapper
        # Split keys only for what consumes randomness (splitting costs at 64k drones).
        k_step = k_reset = info["rng"]
        if refresh or self.quad_env.config.obs_noise > 0:
            info["rng"], k_step, k_reset = jax.random.split(info["rng"], 3)
        out = self.quad_env.step(k_step, state.pipeline_state, action)
        obs, s = out.obs, out.state
        if refresh:
            obs0, fresh = self.quad_env.reset(k_reset)
            info["first_obs"] = self._obs(obs0, fresh)
            info["first_pipeline_state"] = fresh
        return state.replace(
            pipeline_state=s,
            obs=self._obs(obs, s),
            reward=out.reward.astype(obs.dtype),
            done=out.terminated.astype(obs.dtype),
            metrics={**state.metrics, **out.metrics},  # keep keys wrappers added (e.g. reward)
            info=info,
        )


class HoverBraxEnv(QuadjaxBraxEnv):
    """The hover task ("quadjax_hover")."""

    def __init__(self, **kwargs):
        super().__init__("hover", **kwargs)


class TrackBraxEnv(QuadjaxBraxEnv):
    """The trajectory-tracking task ("quadjax_track")."""

    def __init__(self, **kwargs):
        super().__init__("track", **kwargs)


def _make(task: str):
    def make(**kwargs):
        return QuadjaxBraxEnv(task, **kwargs)

    make.__name__ = f"make_{task}"
    return make


for _task in task_names():
    register_environment(brax_name(_task), _make(_task))
