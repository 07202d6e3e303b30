"""stable-baselines3 adapter: a natively batched ``VecEnv`` over quadjax drones.

    from stable_baselines3 import PPO
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    venv = QuadjaxVecEnv("hover", num_envs=256, randomization="default")
    PPO("MlpPolicy", venv).learn(100_000)

The first argument is a task name (keyword arguments build its
:class:`~quadjax.envs.QuadEnv`) or a ready ``QuadEnv``
(:func:`~quadjax.envs.core.as_quad_env`).

One jitted, vmapped call per step for all drones, one transfer to the device (the actions)
and one back (observations, rewards, flags, terminal observations). Auto-reset happens in
the same step, as SB3 expects: where an episode ended, ``obs`` is already the new episode's
first observation, ``infos[i]["terminal_observation"]`` is the ended episode's last one,
and ``infos[i]["TimeLimit.truncated"]`` says whether it ended on the time limit (so PPO
bootstraps from the value of the terminal observation). At an episode's end
``infos[i]["is_success"]`` is the task's success rule (what SB3's logger and
``evaluate_policy`` read) and ``infos[i]["episode"]`` holds its return ``r`` and length
``l`` in control steps (Monitor's keys, without wall time; ``VecMonitor`` adds it).
For the single-env checker use ``quadjax.envs.gym_env.QuadjaxGymEnv``.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from quadjax.envs.core import (
    BatchFunctions,
    QuadEnv,
    as_quad_env,
    check_num_envs,
    checked_actions,
)
from quadjax.optional import require
from quadjax.schema import NonNegativeInt, check

VecEnv = require("stable_baselines3.common.vec_env", "quadjax.envs.sb3_env").VecEnv

from quadjax.envs.gym_env import (  # noqa: E402  (SB3's message first)
    batch_frame,
    check_render_mode,
    env_spaces,
)

__all__ = ["QuadjaxVecEnv"]


class QuadjaxVecEnv(BatchFunctions, VecEnv):
    """``num_envs`` quadjax drones as one stable-baselines3 ``VecEnv``."""

    render_mode = None

    def __init__(
        self,
        task: str | QuadEnv = "hover",
        num_envs: int = 1,
        seed: int = 0,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        check_num_envs(num_envs)
        check("seed", seed, NonNegativeInt)
        self.render_mode = check_render_mode(render_mode)
        self.quad_env = env = as_quad_env(task, **kwargs)
        obs_space, act_space = env_spaces(env)
        super().__init__(num_envs, obs_space, act_space)
        self._compile()
        self._key = jax.random.PRNGKey(seed)
        self._state = None
        self._actions = None

    def seed(self, seed: int | None = None):
        """Seed the batch; takes effect at the next :meth:`reset` (as in SB3)."""
        check("seed", seed, NonNegativeInt | None)
        return super().seed(seed)

    def reset(self) -> np.ndarray:
        """Reset all drones and return their observations (num_envs, obs)."""
        if self._seeds[0] is not None:
            self._key = jax.random.PRNGKey(int(self._seeds[0]) % (2**32))
            self._seeds = [None] * self.num_envs
        self._key, obs, self._state = self._reset_all(self._key)
        return np.array(obs, np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        """Store actions (num_envs, n) for :meth:`step_wait`."""
        expected = (self.num_envs,) + self.action_space.shape
        self._actions = checked_actions(self._state, actions, expected)

    def step_wait(self):
        """Step every drone; returns ``(obs, rewards, dones, infos)``."""
        self._key, out = self._step_all(self._key, self._state, self._actions)
        self._state = out.state
        m = out.metrics
        obs, rew, term, trunc, final_obs, success, ret, length = jax.device_get(
            (out.obs, out.reward, out.terminated, out.truncated, out.final_obs,
             m["is_success"], m["episode_return"], m["episode_length"])
        )  # fmt: skip
        rew = np.array(rew, np.float32)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i] = {
                "terminal_observation": np.asarray(final_obs[i], np.float32),
                "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                "is_success": bool(success[i]),
                "episode": {"r": float(ret[i]), "l": int(length[i])},
            }
        return np.array(obs, np.float32), rew, dones, infos

    def close(self) -> None:
        """Nothing to release."""

    def get_images(self) -> list[np.ndarray]:
        """One frame of the batch (its first 16 drones together): what ``render()`` tiles."""
        if self._state is None:
            raise ValueError("render: reset the env first")
        return [batch_frame(self.quad_env, self._state)]

    def _indices(self, indices):
        return list(range(self.num_envs)) if indices is None else list(np.atleast_1d(indices))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """Attribute of the (shared) task env (or of this VecEnv), once per index."""
        owner = self.quad_env if hasattr(self.quad_env, attr_name) else self
        return [getattr(owner, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Not supported: the batch shares one compiled task."""
        raise AttributeError("set_attr: quadjax drones share one compiled task; rebuild the env")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """Call a method of the shared task env, once per index."""
        fn = getattr(self.quad_env, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """No gymnasium wrappers are involved."""
        return [False] * len(self._indices(indices))
