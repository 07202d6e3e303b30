"""Brax adapter: ``brax.envs.Env`` subclasses, registered as "quadjax_<task>".

Importing this module registers one name per task of :mod:`quadjax.registry`
("quadjax_hover", "quadjax_track", "quadjax_reach") with
``brax.envs.register_environment``::

    import quadjax.envs.brax_env  # noqa: F401  (registers the environments)
    from brax import envs
    from brax.training.agents.ppo import train as ppo

    env = envs.get_environment("quadjax_hover", randomization="default")
    make_policy, params, metrics = ppo.train(environment=env, num_timesteps=..., ...)

Train with :func:`wrap_for_training` (``ppo.train(wrap_env_fn=wrap_for_training)``, what
quadjax's trainer passes): its :class:`AutoResetWrapper` is quadjax's one auto-reset
(:func:`~quadjax.envs.autoreset.auto_reset`), and starts each drone's next episode from a
NEW random state with newly sampled physics, drawn with the key the env leaves in
``info['reset_key']`` at every step, only for the drones whose episode ended. The env
works with ``ppo.train``'s default wrapping too; Brax's ``AutoResetWrapper`` then
restarts every drone from its first start, as it does any Brax env. Time limits come
from ``ppo.train(episode_length=...)`` (Brax's ``EpisodeWrapper`` sets
``info['truncation']``); ``done`` here means termination.

With ``privileged_obs=True`` the observation is a dict: ``"state"``, what the policy sees,
and ``"privileged_state"``, the same followed by the factors the episode's physics were
drawn with (:func:`~quadjax.plant.randomization.drawn_factors`), for an asymmetric
actor-critic (``make_ppo_networks(..., value_obs_key="privileged_state")``): the critic,
needed only in training, knows the vehicle; the policy still flies from the observation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from quadjax.envs.autoreset import auto_reset
from quadjax.envs.core import QuadEnv, as_quad_env
from quadjax.optional import require
from quadjax.plant.randomization import drawn_factors
from quadjax.registry import brax_name, task_names
from quadjax.schema import Count, check

_base = require("brax.envs.base", "quadjax.envs.brax_env")
Env, State, Wrapper = _base.Env, _base.State, _base.Wrapper
register_environment = require("brax.envs").register_environment

__all__ = [
    "AutoResetWrapper",
    "QuadjaxBraxEnv",
    "HoverBraxEnv",
    "TrackBraxEnv",
    "restart_counts",
    "wrap_for_training",
]

RESET_KEY = "reset_key"
"""``info`` entry of the key a drone's next episode is drawn with, should this one end
(:class:`AutoResetWrapper` reads it)."""


class QuadjaxBraxEnv(Env):
    """A :class:`~quadjax.envs.QuadEnv` as a Brax environment.

    ``pipeline_state`` is the quadjax :class:`~quadjax.envs.EnvState` (drone state, its
    physics, task reference), so domain-randomised parameters live in the env state.
    ``task`` is a task name, with keyword arguments for :class:`~quadjax.envs.QuadEnv`,
    or a ready ``QuadEnv`` (:func:`~quadjax.envs.core.as_quad_env`); ``privileged_obs``
    adds the critic's observation (module docstring).
    """

    def __init__(self, task: str | QuadEnv = "hover", privileged_obs: bool = False, **kwargs):
        check("privileged_obs", privileged_obs, bool)
        self.quad_env = as_quad_env(task, **kwargs)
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
        metrics = {
            "pos_error": jnp.linalg.norm(s.x[0:3] - self.quad_env.reference(s, s.t)[0]),
            "is_success": zero,
            "nonfinite": zero,
        }
        return State(
            pipeline_state=s,
            obs=self._obs(obs, s),
            reward=zero,
            done=zero,
            metrics=metrics,
            info={"rng": k_next, RESET_KEY: k_next},
        )

    def step(self, state: State, action: jax.Array) -> State:
        """One control step; ``info['reset_key']`` is the key of the next episode's start."""
        info = dict(state.info)
        info["rng"], k_step, info[RESET_KEY] = jax.random.split(info["rng"], 3)
        out = self.quad_env.step(k_step, state.pipeline_state, action)
        obs, s = out.obs, out.state
        return state.replace(
            pipeline_state=s,
            obs=self._obs(obs, s),
            reward=out.reward.astype(obs.dtype),
            done=out.terminated.astype(obs.dtype),
            # Keep the keys wrappers added (e.g. reward). Brax sums metrics over an episode,
            # so is_success (1 at a successful episode's last step) sums to its success and
            # nonfinite to the episodes a non-finite signal ended; Brax keeps the
            # episode's return and length itself.
            metrics={
                **state.metrics,
                "pos_error": out.metrics["pos_error"],
                "is_success": out.metrics["is_success"].astype(obs.dtype),
                "nonfinite": out.metrics["nonfinite"].astype(obs.dtype),
            },
            info=info,
        )

    def fresh_start(self, key):
        """``(obs, pipeline_state)`` of a new episode drawn with ``key`` (an auto-reset)."""
        obs, s = self.quad_env.reset(key)
        return self._obs(obs, s), s


class AutoResetWrapper(Wrapper):
    """quadjax's auto-reset (:func:`~quadjax.envs.autoreset.auto_reset`) as a Brax wrapper.

    Where a drone's episode ended, its next starts from a fresh state and physics drawn
    with the key the env left in ``info['reset_key']``. Starts are drawn only for those
    drones, ``max_resets`` at a time in a loop: none on a step where no episode ends,
    one small batch on most others, and several on a step where many end (the
    synchronised time limits early in training).

    Args:
        env: an :class:`~brax.envs.wrappers.training.EpisodeWrapper` over a vmapped
            :class:`QuadjaxBraxEnv`.
        max_resets: starts drawn per batch (default: 1/16 of the drones, rounded up).
    """

    def __init__(self, env, max_resets: int | None = None):
        super().__init__(env)
        self.max_resets = None if max_resets is None else check("max_resets", max_resets, Count)

    def step(self, state: State, action: jax.Array) -> State:
        """Step every drone; those whose episode ended start their next one."""
        state = self.env.step(restart_counts(state), action)
        obs, pipeline_state = auto_reset(
            state.done != 0,
            (state.obs, state.pipeline_state),
            self.env.unwrapped.fresh_start,
            state.info[RESET_KEY],
            self.max_resets,
        )
        return state.replace(pipeline_state=pipeline_state, obs=obs)


def restart_counts(state: State) -> State:
    """Before an auto-reset step, as Brax's wrapper: ended rows restart their step count."""
    if "steps" in state.info:
        steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
        state.info.update(steps=steps)
    return state.replace(done=jnp.zeros_like(state.done))


def wrap_for_training(
    env, episode_length: int = 1000, action_repeat: int = 1, randomization_fn=None
):
    """Brax's ``envs.training.wrap`` (Vmap, Episode, AutoReset) with :class:`AutoResetWrapper`.

    The signature of ``ppo.train``'s ``wrap_env_fn``. Other envs, and Brax's
    ``randomization_fn``, get Brax's own wrapping.
    """
    from brax.envs.wrappers import training as brax_training

    if randomization_fn is not None or not isinstance(env.unwrapped, QuadjaxBraxEnv):
        return brax_training.wrap(env, episode_length, action_repeat, randomization_fn)
    env = brax_training.EpisodeWrapper(
        brax_training.VmapWrapper(env), episode_length, action_repeat
    )
    return AutoResetWrapper(env)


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


def register_brax(task: str) -> None:
    """Register ``task`` as Brax environment ``quadjax_<task>`` (done for every task)."""
    register_environment(brax_name(task), _make(task))


for _task in task_names():
    register_brax(_task)
