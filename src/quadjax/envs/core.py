"""``QuadEnv``: a task + a vehicle + optional domain randomisation, as pure functions.

Every framework wrapper (Brax, Gymnasium, stable-baselines3) drives one of these. All
methods act on ONE drone and are jit/vmap friendly; keys are explicit.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.envs.autoreset import auto_reset
from quadjax.params import QuadParams, load_params
from quadjax.plant.actions import action_size
from quadjax.plant.randomization import Randomization, load_randomization, sample_params
from quadjax.registry import get_task, task_names
from quadjax.schema import Count, check
from quadjax.tasks.episode import layout
from quadjax.tasks.task import StepResult, Task

__all__ = [
    "TASKS",
    "BatchFunctions",
    "CompiledFunctions",
    "QuadEnv",
    "batch_functions",
    "check_num_envs",
    "checked_actions",
    "as_quad_env",
    "make",
    "make_swarm",
]


class _Tasks(Mapping):
    """Read-only view of the task registry: name -> :class:`~quadjax.tasks.task.Task`."""

    def __getitem__(self, name):
        if name not in task_names():
            raise KeyError(name)
        return get_task(name)

    def __iter__(self):
        return iter(task_names())

    def __len__(self):
        return len(task_names())


TASKS = _Tasks()
"""Every registered task by name (see :mod:`quadjax.registry`)."""


def _resolve_params(params, motor_dynamics):
    if isinstance(params, str | os.PathLike):
        params = load_params(params)
    if not isinstance(params, QuadParams):
        raise ValueError(f"params: expected a preset name, a path or QuadParams, got {params!r}")
    if params.batch_shape:
        raise ValueError("params: give one nominal vehicle; randomisation makes the batch")
    if motor_dynamics is not None:
        check("motor_dynamics", motor_dynamics, bool)
        params = dataclasses.replace(params, motor_dynamics=motor_dynamics)
    return params


def _with_surroundings(config, randomization, params: QuadParams):
    """The task config with the randomisation's wind and pushes; checks they can act."""
    for name in ("wind", "disturbance"):
        extra = getattr(randomization, name, None)
        if extra is None:
            continue
        if getattr(config.plant, name) is not None:
            raise ValueError(
                f"{name}: set both in the task options and in the randomization; give it once"
            )
        config = config.replace(**{name: extra})
    wind = config.plant.wind
    if wind is not None and wind.active and not params.aero and not np.any(params.body_drag):
        raise ValueError(
            "wind: the vehicle has no drag (aero off and body_drag 0), so wind would not act "
            "on it; fly a vehicle with rotor or parasitic drag (e.g. params='crazyflie_x_aero')"
        )
    return config


def _resolve_randomization(randomization):
    if randomization is None or isinstance(randomization, Randomization):
        return randomization
    if isinstance(randomization, dict):
        return Randomization.from_dict(randomization)
    if isinstance(randomization, str | os.PathLike):
        return load_randomization(randomization)
    raise ValueError(f"randomization: expected a name, path or mapping, got {randomization!r}")


class QuadEnv:
    """A quadjax task on one vehicle model.

    Args:
        task: a registered task name (``"hover"``, ``"track"``, ``"reach"``; see
            :mod:`quadjax.registry`).
        params: nominal vehicle: a preset name (``configs/params``), a YAML path or
            :class:`QuadParams`.
        randomization: ``None``, a name in ``configs/randomization``, a YAML path, or a
            mapping ``{param: [low, high]}`` of multiplicative ranges.
        motor_dynamics: override the vehicle's motor model (first-order rotor lag).
        config: a ready task config; otherwise ``**options`` build one (unknown options
            raise ``ValueError``).

    Holds only data (a task name, a config, parameters), so it pickles and deep-copies.
    """

    def __init__(
        self,
        task: str = "hover",
        params: Any = "crazyflie_x",
        randomization: Any = None,
        motor_dynamics: bool | None = None,
        config: Any = None,
        **options: Any,
    ):
        config_cls = get_task(task).config_cls
        self.task_name = task
        if config is not None and options:
            raise ValueError("options: pass either config= or keyword options, not both")
        if config is None:
            config = config_cls.from_dict(options)
        if not isinstance(config, config_cls):
            raise ValueError(
                f"config: expected {config_cls.__name__}, got {type(config).__name__}"
            )
        self.params = _resolve_params(params, motor_dynamics)
        self.randomization = _resolve_randomization(randomization)
        self.config = _with_surroundings(config, self.randomization, self.params)

    @property
    def task(self) -> Task:
        """The task's functions and facts (:class:`~quadjax.tasks.task.Task`)."""
        return get_task(self.task_name)

    # -- sizes ---------------------------------------------------------------------------
    @property
    def num_rotors(self) -> int:
        """Rotor count n of the vehicle (the action size in the "rotors" action mode)."""
        return self.params.num_rotors

    @property
    def action_size(self) -> int:
        """Length of the action vector: n, or 4 in the "thrust_torque" action mode."""
        return action_size(self.config.plant, self.num_rotors)

    @property
    def obs_layout(self) -> dict[str, slice]:
        """Named slices of the observation vector, e.g. ``obs[env.obs_layout["vel"]]``.

        Names and frames: the task's ``observation_parts`` (hover: ``pos_error``,
        ``rotation``, ``vel`` (world frame), ``rate``, ``last_action``, extras).
        """
        return layout(self.task.observation_parts(self.num_rotors, self.config))

    @property
    def observation_size(self) -> int:
        """Length of the observation vector."""
        return self.task.observation_size(self.num_rotors, self.config)

    @property
    def episode_steps(self) -> int:
        """Control steps before truncation."""
        return self.config.episode_steps

    # -- pure functions ------------------------------------------------------------------
    def sample_params(self, key) -> QuadParams:
        """Physics for one episode (the nominal vehicle when randomisation is off)."""
        return sample_params(key, self.params, self.randomization)

    def reset(self, key):
        """New episode with freshly drawn physics: ``(obs, state)``."""
        k_params, k_reset = jax.random.split(key)
        return self.task.reset(k_reset, self.sample_params(k_params), self.config, self.params)

    def reference(self, state, t_steps):
        """The task's reference ``(pos, vel, acc)`` for ``state`` at control step ``t_steps``."""
        return self.task.reference(state, t_steps, self.config)

    def step(self, key, state, action) -> StepResult:
        """One control step of one drone (no auto-reset; ``final_obs`` is ``obs``)."""
        if self.randomization is None:
            # Every drone flies the nominal vehicle: hand the physics the shared constant
            # parameters, not the per-drone copies in the (vmapped) state. XLA then derives
            # the coefficients once instead of per drone and step.
            out = self.task.step(key, state._replace(params=self.params), action, self.config)
            return out._replace(state=out.state._replace(params=state.params))
        return self.task.step(key, state, action, self.config)

    def step_autoreset(self, key, state, action) -> StepResult:
        """Step one drone, then start a fresh episode (new state AND physics) if it ended.

        ``obs``/``state`` belong to the new episode where one ended; ``final_obs`` is the
        ended episode's last observation.
        """
        k_step, k_reset = jax.random.split(key)
        out = self.step(k_step, state, action)
        done = out.terminated | out.truncated
        obs, state = auto_reset(done, (out.obs, out.state), self.reset, k_reset)
        return out._replace(obs=obs, state=state)

    # -- batched helpers (for vector-env adapters) ---------------------------------------
    def reset_batch(self, key, num_envs: int):
        """Reset ``num_envs`` drones: ``(obs, states)`` with a leading batch axis."""
        return jax.vmap(self.reset)(jax.random.split(key, num_envs))

    def step_autoreset_batch(self, key, states, actions, needs_reset=None) -> StepResult:
        """Step a batch (leading axis) with the one auto-reset (:mod:`quadjax.envs.autoreset`).

        Two modes, as Gymnasium names them:

        - same step (``needs_reset`` is None; SB3, Gymnasium "SameStep", gymnax): where
          an episode ends, ``obs``/``state`` are the next episode's first and
          ``final_obs`` the ended one's last observation.
        - next step (``needs_reset`` given; Gymnasium "NextStep"): drones whose episode
          ended on the PREVIOUS call are reset now instead (their action is ignored,
          reward 0, not done, metrics 0); the others step.

        Starts are drawn only for the drones that need one; drone ``i``'s with the
        ``i``-th key of the step's reset key, as :meth:`reset_batch` would draw it.
        """
        n = actions.shape[0]
        k_step, k_reset = jax.random.split(key)
        out = jax.vmap(self.step)(jax.random.split(k_step, n), states, actions)
        mask = out.terminated | out.truncated if needs_reset is None else needs_reset
        keys = jax.random.split(k_reset, n)
        obs, states = auto_reset(mask, (out.obs, out.state), self.reset, keys)
        out = out._replace(obs=obs, state=states)
        if needs_reset is None:
            return out
        zero = jnp.zeros_like(out.terminated)
        return out._replace(
            reward=jnp.where(mask, 0.0, out.reward),
            terminated=jnp.where(mask, zero, out.terminated),
            truncated=jnp.where(mask, zero, out.truncated),
            final_obs=obs,
            metrics={k: jnp.where(mask, 0.0, v) for k, v in out.metrics.items()},
        )


class CompiledFunctions:
    """Mixin for adapters holding jitted functions: they pickle and deep-copy without them.

    Subclasses list the attribute names in ``_compiled`` and build them in ``_compile``;
    a copy rebuilds them on load (jitted functions do not pickle), keeping the rest of
    the state (keys, episodes).
    """

    _compiled: tuple[str, ...] = ()

    def _compile(self) -> None:
        raise NotImplementedError

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._compiled}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._compile()


class BatchFunctions(CompiledFunctions):
    """:class:`CompiledFunctions` holding :func:`batch_functions`' two functions.

    For adapters with ``quad_env`` and ``num_envs``: ``_reset_all`` and ``_step_all``.
    """

    _compiled = ("_reset_all", "_step_all")

    def _compile(self) -> None:
        # Keys advance inside the compiled calls: one dispatch per step.
        self._reset_all, self._step_all = batch_functions(self.quad_env, self.num_envs)


def checked_actions(state, actions, shape: tuple, name: str = "actions"):
    """Actions as float32 NumPy of exactly ``shape``; a clear error otherwise.

    Raises:
        RuntimeError: ``state`` is None (step before reset).
        ValueError: wrong shape.
    """
    if state is None:
        raise RuntimeError("step() called before reset()")
    actions = np.asarray(actions, dtype=np.float32)
    if actions.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {actions.shape}")
    return actions


def check_num_envs(num_envs) -> int:
    """Validate a batch size for the vector adapters."""
    return check("num_envs", num_envs, Count)


def batch_functions(env: QuadEnv, num_envs: int):
    """Jitted ``reset_all(key)`` and ``step_all(key, states, actions, needs_reset=None)``.

    For vector adapters: :meth:`QuadEnv.step_autoreset_batch` for ``num_envs`` drones
    (same-step auto-reset, or next-step with a ``needs_reset`` mask). Both return the
    advanced key first, so an adapter needs one dispatch per call.
    """

    def reset_all(key):
        key, k = jax.random.split(key)
        return key, *env.reset_batch(k, num_envs)

    def step_all(key, states, actions, needs_reset=None):
        key, k = jax.random.split(key)
        return key, env.step_autoreset_batch(k, states, actions, needs_reset)

    return jax.jit(reset_all), jax.jit(step_all)


def make(task: str = "hover", **kwargs: Any) -> QuadEnv:
    """Build a :class:`QuadEnv` (``make("track", trajectory="circle", params="quad450_x")``)."""
    return QuadEnv(task, **kwargs)


def as_quad_env(task: Any = "hover", **kwargs: Any) -> QuadEnv:
    """The :class:`QuadEnv` an adapter drives: ``task`` itself if it is one, else a new one.

    Every adapter takes either a ready env (``QuadjaxBraxEnv(make_env(cfg))``) or what
    builds one (``QuadjaxBraxEnv("hover", params=...)``), through this one factory.

    Raises:
        ValueError: a ready env with options besides it (they would be ignored).
    """
    if isinstance(task, QuadEnv):
        if kwargs:
            raise ValueError(
                f"options {sorted(kwargs)}: a ready QuadEnv takes no options; build it "
                "with them (quadjax.envs.make(task, **options))"
            )
        return task
    return QuadEnv(task, **kwargs)


def make_swarm(config: Any = None, params: Any = "crazyflie_x", **options: Any):
    """``(SwarmTaskConfig, QuadParams)`` of a multi-drone task, for the swarm adapters.

    Args:
        config: a ready :class:`~quadjax.tasks.swarm.SwarmTaskConfig`; otherwise
            ``**options`` build one (``task="swap", num_drones=8``, sections as mappings).
        params: the vehicle every drone flies: a preset name, a YAML path or QuadParams.

    Raises:
        ValueError: options beside a ready config, or invalid ones (naming the key).
    """
    from quadjax.schema import validate
    from quadjax.tasks.swarm import SwarmTaskConfig

    if config is not None and options:
        raise ValueError("options: pass either config= or keyword options, not both")
    if config is None:
        config = validate(SwarmTaskConfig, options)
    if not isinstance(config, SwarmTaskConfig):
        raise ValueError(f"config: expected SwarmTaskConfig, got {type(config).__name__}")
    return config, _resolve_params(params, None)
