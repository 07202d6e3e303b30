"""Gymnasium adapters: a single ``gymnasium.Env`` and a natively batched ``VectorEnv``.

Registered ids (importing ``quadjax.envs`` registers them when gymnasium is installed):
``"quadjax/Hover-v0"`` and ``"quadjax/Track-v0"``::

    import gymnasium as gym
    import quadjax.envs  # noqa: F401  (registers the ids)

    env = gym.make("quadjax/Hover-v0")                          # one drone, NumPy I/O
    venv = gym.make_vec("quadjax/Hover-v0", num_envs=4096)      # one jitted call per step
    venv = gym.make_vec("quadjax/Track-v0", num_envs=64, autoreset_mode="SameStep")

Keyword arguments go to :class:`quadjax.envs.QuadEnv` (task options, ``params``,
``randomization``, ``motor_dynamics``). The vector env supports Gymnasium 1.x's
``NextStep`` (default) and ``SameStep`` autoreset modes, declared in
``metadata["autoreset_mode"]``; in ``SameStep`` mode ``info["final_obs"]`` /
``info["final_info"]`` (with their ``_`` masks) carry the ended episodes' last step.
Non-finite actions are replaced by 0 (hover) and actions clipped to [-1, 1]; a wrong
action shape raises ``ValueError``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from quadjax.envs.core import (
    QuadEnv,
    batch_functions,
    check_num_envs,
    checked_actions,
    where_rows,
)

__all__ = ["QuadjaxGymEnv", "QuadjaxVectorEnv", "env_spaces"]


def _seed_key(seed) -> jax.Array:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed: expected an int or None, got {type(seed).__name__} {seed!r}")
    if seed < 0:
        raise ValueError(f"seed: must be >= 0, got {seed}")
    return jax.random.PRNGKey(int(seed) % (2**32))


def env_spaces(env: QuadEnv):
    """Single-drone observation and action spaces (float32 boxes)."""
    obs = spaces.Box(-np.inf, np.inf, (env.observation_size,), np.float32)
    act = spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
    return obs, act


class QuadjaxGymEnv(gym.Env):
    """One drone as a ``gymnasium.Env`` (NumPy float32 in and out).

    Truncation after the task's episode length is built in (``truncated=True``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, task: str = "hover", render_mode: str | None = None, **kwargs: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.quad_env = QuadEnv(task, **kwargs)
        self.render_mode = render_mode
        self.observation_space, self.action_space = env_spaces(self.quad_env)
        self._reset = jax.jit(self.quad_env.reset)
        self._step = jax.jit(self.quad_env.step)
        self._key = None
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``seed`` makes it (and what follows) reproducible."""
        key = None if seed is None else _seed_key(seed)  # validates before gymnasium does
        super().reset(seed=seed)
        if key is not None:
            self._key = key
        elif self._key is None:
            self._key = _seed_key(int(self.np_random.integers(2**31)))
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k)
        return np.array(obs, dtype=np.float32), {}

    def step(self, action):
        """Advance one control step."""
        action = checked_actions(self._state, action, self.action_space.shape, "action")
        self._key, k = jax.random.split(self._key)
        obs, self._state, reward, term, trunc, metrics = self._step(k, self._state, action)
        obs, reward, term, trunc, metrics = jax.device_get((obs, reward, term, trunc, metrics))
        info = {k: float(v) for k, v in metrics.items()}
        return np.array(obs, np.float32), float(reward), bool(term), bool(trunc), info

    def render(self):
        """RGB image (H, W, 3) of the drone (and reference), or None without render_mode."""
        if self.render_mode is None or self._state is None:
            return None
        from quadjax.render import render_frame

        s = jax.device_get(self._state)
        return render_frame(s.x[None], s.params, reference_of(self.quad_env, s))


def reference_of(env: QuadEnv, s):
    """Reference points to draw for a state: the target, or the tracked trajectory."""
    if env.task_name == "track":
        from quadjax.envs.track import reference

        ts = jnp.linspace(0.0, env.config.episode_seconds, 200)
        return np.asarray(jax.vmap(lambda t: reference(s.ref, t)[0])(ts))
    return np.asarray(s.ref)[None]


class QuadjaxVectorEnv(VectorEnv):
    """``num_envs`` drones stepped by one jitted, vmapped call (no per-env objects)."""

    def __init__(
        self,
        task: str = "hover",
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        check_num_envs(num_envs)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError as err:
            raise ValueError(
                f"autoreset_mode: expected 'NextStep' or 'SameStep', got {autoreset_mode!r}"
            ) from err
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode: 'Disabled' is not supported; use NextStep/SameStep")
        self.quad_env = env = QuadEnv(task, **kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.single_observation_space, self.single_action_space = env_spaces(env)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, (num_envs, env.observation_size), np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, (num_envs, env.action_size), np.float32)
        n = num_envs

        def step_next(key, state, action, needs_reset):
            # NextStep: drones whose episode ended on the previous call are reset now
            # (their action is ignored, reward 0, not done); the others step.
            key, k_step, k_reset = jax.random.split(key, 3)
            obs, new, reward, term, trunc, metrics = jax.vmap(env.step)(
                jax.random.split(k_step, n), state, action
            )

            def with_resets(args):
                obs, new = args
                obs0, fresh = env.reset_batch(k_reset, n)
                return where_rows(needs_reset, obs0, obs), where_rows(needs_reset, fresh, new)

            obs, state = jax.lax.cond(needs_reset.any(), with_resets, lambda a: a, (obs, new))
            zero = jnp.zeros_like(term)
            reward = jnp.where(needs_reset, 0.0, reward)
            term, trunc = jnp.where(needs_reset, zero, term), jnp.where(needs_reset, zero, trunc)
            metrics = {k: jnp.where(needs_reset, 0.0, v) for k, v in metrics.items()}
            return key, obs, state, reward, term, trunc, metrics

        # Keys advance inside the compiled calls: one dispatch per step.
        self._reset_all, self._step_same = batch_functions(env, n)
        self._step_next = jax.jit(step_next)
        self._key = None
        self._state = None
        self._needs_reset = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every drone; ``seed`` (an int) seeds the whole batch."""
        if options:
            raise ValueError(f"options: not supported, got {sorted(options)}")
        if seed is not None:
            self._key = _seed_key(seed)
        elif self._key is None:
            self._key = _seed_key(int(np.random.default_rng().integers(2**31)))
        self._key, obs, self._state = self._reset_all(self._key)
        self._needs_reset = jnp.zeros(self.num_envs, dtype=bool)
        return np.array(obs, np.float32), {}

    def step(self, actions):
        """Step all drones with actions (num_envs, n)."""
        actions = checked_actions(self._state, actions, self.action_space.shape)
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            self._key, obs, self._state, rew, term, trunc, final_obs, metrics = self._step_same(
                self._key, self._state, actions
            )
            obs, rew, term, trunc, final_obs, metrics = jax.device_get(
                (obs, rew, term, trunc, final_obs, metrics)
            )
            info: dict[str, Any] = dict(metrics)
            done = term | trunc
            if done.any():
                info["final_obs"] = np.asarray(final_obs, np.float32)
                info["_final_obs"] = done
                info["final_info"] = {**metrics, **{f"_{k}": done for k in metrics}}
                info["_final_info"] = done
        else:
            self._key, obs, self._state, rew, term, trunc, metrics = self._step_next(
                self._key, self._state, actions, self._needs_reset
            )
            self._needs_reset = term | trunc
            obs, rew, term, trunc, metrics = jax.device_get((obs, rew, term, trunc, metrics))
            info = dict(metrics)
        return np.array(obs, np.float32), np.array(rew, np.float64), term, trunc, info
