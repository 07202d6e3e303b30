"""Gymnasium adapters: a single ``gymnasium.Env`` and a natively batched ``VectorEnv``.

Registered ids (``import quadjax`` registers them when gymnasium is installed):
``"quadjax/Hover-v0"``, ``"quadjax/Track-v0"``, ``"quadjax/Reach-v0"`` (one per task in
:mod:`quadjax.registry`)::

    import gymnasium as gym
    import quadjax  # noqa: F401  (registers the ids; or gym.make("quadjax:quadjax/Hover-v0"))

    env = gym.make("quadjax/Hover-v0")                          # one drone, NumPy I/O
    venv = gym.make_vec("quadjax/Hover-v0", num_envs=4096)      # one jitted call per step
    venv = gym.make_vec("quadjax/Track-v0", num_envs=64, autoreset_mode="SameStep")

Both take a task name and keyword arguments for :class:`quadjax.envs.QuadEnv` (task
options, ``params``, ``randomization``, ``motor_dynamics``), or a ready ``QuadEnv``
(:func:`~quadjax.envs.core.as_quad_env`, the one factory of every adapter). The vector
env supports Gymnasium 1.x's ``NextStep`` (default) and ``SameStep`` autoreset modes, declared in
``metadata["autoreset_mode"]``; in ``SameStep`` mode ``info["final_obs"]`` /
``info["final_info"]`` (with their ``_`` masks) carry the ended episodes' last step.
Non-finite actions are replaced by 0 (hover) and actions clipped to [-1, 1]; a wrong
action shape raises ``ValueError``.

``array_backend="jax"`` makes the vector env return JAX arrays (observations, rewards,
flags, info) and accept JAX or NumPy actions, so Gymnasium's own ``JaxToTorch`` /
``JaxToNumpy`` vector wrappers apply (zero-copy through DLPack)::

    from gymnasium.wrappers.vector import JaxToTorch
    venv = JaxToTorch(gym.make_vec("quadjax/Hover-v0", num_envs=256, array_backend="jax"))

Both envs pickle and deep-copy (their compiled functions are rebuilt on load).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.envs.core import (
    BatchFunctions,
    CompiledFunctions,
    QuadEnv,
    as_quad_env,
    check_num_envs,
    checked_actions,
)
from quadjax.optional import require
from quadjax.schema import NonNegativeInt, check
from quadjax.tasks.task import reference_path

gym = require("gymnasium", "quadjax.envs.gym_env")
spaces = require("gymnasium.spaces")
_vector = require("gymnasium.vector")
AutoresetMode, VectorEnv = _vector.AutoresetMode, _vector.VectorEnv

__all__ = ["QuadjaxGymEnv", "QuadjaxVectorEnv", "env_spaces"]


def _seed_key(seed) -> jax.Array:
    seed = check("seed", seed, NonNegativeInt)
    return jax.random.PRNGKey(int(seed) % (2**32))


def env_spaces(env: QuadEnv):
    """Single-drone observation and action spaces (float32 boxes)."""
    obs = spaces.Box(-np.inf, np.inf, (env.observation_size,), np.float32)
    act = spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
    return obs, act


class QuadjaxGymEnv(CompiledFunctions, gym.Env):
    """One drone as a ``gymnasium.Env`` (NumPy float32 in and out).

    Truncation after the task's episode length is built in (``truncated=True``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self, task: str | QuadEnv = "hover", render_mode: str | None = None, **kwargs: Any
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.quad_env = as_quad_env(task, **kwargs)
        self.render_mode = render_mode
        self.observation_space, self.action_space = env_spaces(self.quad_env)
        self._key = None
        self._state = None
        self._compile()

    _compiled = ("_reset", "_step")

    def _compile(self):
        self._reset = jax.jit(self.quad_env.reset)
        self._step = jax.jit(self.quad_env.step)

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
        out = self._step(k, self._state, action)
        self._state = out.state
        obs, reward, term, trunc, metrics = jax.device_get(
            (out.obs, out.reward, out.terminated, out.truncated, out.metrics)
        )
        info = {k: np.asarray(v).item() for k, v in metrics.items()}
        return np.array(obs, np.float32), float(reward), bool(term), bool(trunc), info

    def render(self):
        """RGB image (H, W, 3) of the drone (and reference), or None without render_mode."""
        if self.render_mode is None or self._state is None:
            return None
        from quadjax.render import render_frame

        s = jax.device_get(self._state)
        env = self.quad_env
        return render_frame(s.x[None], s.params, reference_path(env.task, s, env.config))


RENDER_MODES = (None, "rgb_array")
"""Render modes of the vector envs: off, or one RGB frame of the batch."""


def check_render_mode(render_mode):
    """Refuse a render mode other than None and ``"rgb_array"``, naming the choices."""
    if render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
    return render_mode


def batch_frame(env: QuadEnv, states, max_drones: int = 16) -> np.ndarray:
    """One RGB frame (H, W, 3) of a batch: its first ``max_drones`` drones and a reference.

    The reference drawn is the first drone's.
    """
    from quadjax.render import render_frame

    s = jax.device_get(states)
    first = jax.tree_util.tree_map(lambda a: a[0], s)
    ref = reference_path(env.task, first, env.config)
    return render_frame(np.asarray(s.x[:max_drones]), env.params, ref)


class QuadjaxVectorEnv(BatchFunctions, VectorEnv):
    """``num_envs`` drones stepped by one jitted, vmapped call (no per-env objects)."""

    def __init__(
        self,
        task: str | QuadEnv = "hover",
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        array_backend: str = "numpy",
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
        if array_backend not in ("numpy", "jax"):
            raise ValueError(f"array_backend: expected 'numpy' or 'jax', got {array_backend!r}")
        self.quad_env = env = as_quad_env(task, **kwargs)
        self.num_envs = num_envs
        self.render_mode = check_render_mode(render_mode)
        self.array_backend = array_backend
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"]}
        self.single_observation_space, self.single_action_space = env_spaces(env)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, (num_envs, env.observation_size), np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, (num_envs, env.action_size), np.float32)
        self._key = None
        self._state = None
        self._needs_reset = None
        self._compile()

    def _out(self, x, dtype=np.float32):
        """A result array in the chosen backend (NumPy copies, or the JAX array itself)."""
        return x if self.array_backend == "jax" else np.array(x, dtype)

    def render(self):
        """One RGB frame of the batch (:func:`batch_frame`), or None without render_mode."""
        if self.render_mode is None or self._state is None:
            return None
        return batch_frame(self.quad_env, self._state)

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
        return self._out(obs), {}

    def step(self, actions):
        """Step all drones with actions (num_envs, n)."""
        if self.array_backend == "jax" and isinstance(actions, jax.Array):
            actions = np.asarray(actions)  # one host copy: validated like NumPy input
        actions = checked_actions(self._state, actions, self.action_space.shape)
        same_step = self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        needs_reset = None if same_step else self._needs_reset
        self._key, out = self._step_all(self._key, self._state, actions, needs_reset)
        self._state = out.state
        if not same_step:
            self._needs_reset = out.terminated | out.truncated
        if self.array_backend == "numpy":
            out = jax.device_get(out._replace(state=None))
        term, trunc = out.terminated, out.truncated
        info: dict[str, Any] = dict(out.metrics)
        if same_step:
            done = np.asarray(term | trunc)
            if done.any():
                info["final_obs"] = self._out(out.final_obs)
                info["_final_obs"] = done
                info["final_info"] = {**out.metrics, **{f"_{k}": done for k in out.metrics}}
                info["_final_info"] = done
        return self._out(out.obs), self._out(out.reward, np.float64), term, trunc, info
