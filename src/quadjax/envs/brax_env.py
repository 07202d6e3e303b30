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
episodes, not a cached first state. That draws a start for every drone at every step;
:func:`wrap_for_training` (``ppo.train(wrap_env_fn=...)``, what quadjax's trainer
passes) gives the same episodes, drawing starts only for the drones whose episode ended
(:class:`AutoResetWrapper`). Time limits come from ``ppo.train(episode_length=...)``
(Brax's ``EpisodeWrapper`` sets ``info['truncation']``); ``done`` here means termination.

With ``privileged_obs=True`` the observation is a dict: ``"state"``, what the policy sees,
and ``"privileged_state"``, the same followed by the factors the episode's physics were
drawn with (:func:`~quadjax.plant.randomization.drawn_factors`), for an asymmetric
actor-critic (``make_ppo_networks(..., value_obs_key="privileged_state")``): the critic,
needed only in training, knows the vehicle; the policy still flies from the observation.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from quadjax.envs.core import QuadEnv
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
    "wrap_for_training",
]

RESET_KEY = "reset_key"
"""``info`` entry of the key each drone's next fresh start is drawn with (quadjax's
:class:`AutoResetWrapper`)."""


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
            info={"rng": k_next},
        )

    def step(self, state: State, action: jax.Array) -> State:
        """One control step; refreshes the auto-reset state Brax's wrapper will use."""
        info = dict(state.info)
        refresh = "first_obs" in info  # wrapped by brax's AutoResetWrapper
        deferred = RESET_KEY in info  # wrapped by quadjax's: it draws the start itself
        # Split keys only for what consumes randomness (splitting costs at 64k drones).
        k_step = k_reset = info["rng"]
        if refresh or deferred or self.quad_env.config.observation.obs_noise > 0:
            info["rng"], k_step, k_reset = jax.random.split(info["rng"], 3)
        out = self.quad_env.step(k_step, state.pipeline_state, action)
        obs, s = out.obs, out.state
        if refresh:
            info["first_obs"], info["first_pipeline_state"] = self.fresh_start(k_reset)
        if deferred:
            info[RESET_KEY] = k_reset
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
    """Brax's auto-reset over a batch of quadjax drones, drawing only the starts it uses.

    Gives the same episodes as ``brax.envs.wrappers.training.AutoResetWrapper`` (the
    next episode of a drone starts from the state drawn with the same key), but Brax's
    wrapper needs the env to draw a fresh start for every drone at every step, and that
    was most of an env step's cost (the start's random draws, and a second copy of the
    state carried along). Here the env hands over each drone's key and this wrapper
    draws starts for the drones whose episode ended, ``max_resets`` at a time in a
    loop: none on a step where no episode ends, one small batch on most others, and
    several on a step where many end (the synchronised time limits early in training).

    Args:
        env: an :class:`~brax.envs.wrappers.training.EpisodeWrapper` over a vmapped
            :class:`QuadjaxBraxEnv`.
        max_resets: starts drawn per batch (default: 1/16 of the drones, rounded up).
    """

    def __init__(self, env, max_resets: int | None = None):
        super().__init__(env)
        self.max_resets = None if max_resets is None else check("max_resets", max_resets, Count)

    def reset(self, rng: jax.Array) -> State:
        """Start every drone's episode; the info gains the reset keys' slot."""
        state = self.env.reset(rng)
        state.info[RESET_KEY] = state.info["rng"]  # overwritten at every step
        return state

    def step(self, state: State, action: jax.Array) -> State:
        """Step every drone; those whose episode ended start their next one."""
        if "steps" in state.info:  # as Brax's wrapper: the step count restarts
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
            state.info.update(steps=steps)
        state = state.replace(done=jnp.zeros_like(state.done))
        state = self.env.step(state, action)
        keys = state.info[RESET_KEY]
        fresh_start = jax.vmap(self.env.unwrapped.fresh_start)
        n = state.done.shape[0]
        k = min(self.max_resets or math.ceil(n / 16), n)

        def more(carry):
            return jnp.any(carry[0])

        def next_few(carry):  # the first k drones still waiting for a start
            waiting, pair = carry
            rows = jnp.nonzero(waiting, size=k, fill_value=n)[0]  # n: no row (dropped)
            new = fresh_start(keys[jnp.minimum(rows, n - 1)])
            pair = jax.tree.map(lambda x, y: x.at[rows].set(y, mode="drop"), pair, new)
            return waiting.at[rows].set(False, mode="drop"), pair

        _, (obs, pipeline_state) = jax.lax.while_loop(
            more, next_few, (state.done != 0, (state.obs, state.pipeline_state))
        )
        return state.replace(pipeline_state=pipeline_state, obs=obs)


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
