"""gymnax adapter: every quadjax task as a ``gymnax.environments.environment.Environment``.

For JAX RL code written against gymnax 1.0 (purejaxrl-style loops, evolution strategies
through ``gymnax.experimental.RolloutWrapper``, gymnax's wrappers)::

    import jax
    from quadjax.envs.gymnax_env import make

    env, env_params = make("hover")                     # or "track", "reach"
    obs, state = env.reset(key, env_params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, env_params)

:class:`EnvParams` carries the vehicle (:class:`~quadjax.params.QuadParams`) and the task's
numeric options (reward weights, initial-state ranges, termination distance, target or
trajectory numbers) as array leaves. A new vehicle or new weights therefore do not
retrace, and domain randomisation is a ``jax.vmap`` over stacked ``EnvParams``. Options
that change the computation's structure (control period, sub-steps, episode length,
action mode, observation switches, trajectory kind, look-ahead) stay static in the env.
Build params with :meth:`QuadjaxGymnaxEnv.make_params`, which validates them by the task
config's own rules.

Transitions are differentiable (``supports_transition_gradients``):
``env.with_transition_gradients()`` lets gradients flow through ``step`` (dynamics,
reward, observation); by default observation and state are detached, as gymnax's base
class does. Auto-reset is quadjax's own (:func:`~quadjax.envs.autoreset.auto_reset`, the
one every adapter uses), same step as gymnax's: ``info["final_observation"]`` holds the ended
episode's last observation. Raw ``PRNGKey`` and typed ``jax.random.key`` keys both work.
"""

from __future__ import annotations

import warnings
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
from pydantic import ValidationError

from quadjax.envs.autoreset import auto_reset
from quadjax.envs.core import QuadEnv, as_quad_env
from quadjax.optional import require
from quadjax.params import QuadParams
from quadjax.plant.randomization import sample_params
from quadjax.registry import gym_id
from quadjax.schema import ConfigError, format_errors
from quadjax.tasks.config import traced_config

environment = require("gymnax.environments.environment", "quadjax.envs.gymnax_env")
spaces = require("gymnax.environments.spaces", "quadjax.envs.gymnax_env")
struct = require("flax.struct", "quadjax.envs.gymnax_env")

__all__ = [
    "STATIC_OPTIONS",
    "EnvParams",
    "QuadjaxGymnaxEnv",
    "make",
    "numeric_options",
    "stack_env_params",
]

STATIC_OPTIONS = ("control_dt", "episode_seconds", "fine_error_scale", "hover_estimator_tau")
"""Float options that stay static: they set the episode length or switch code on."""


@struct.dataclass
class EnvParams:
    """Everything a gymnax step may vary without retracing (a pytree of arrays)."""

    vehicle: QuadParams
    """Physics flown (the centre of the env's randomisation ranges, if any)."""
    nominal: QuadParams
    """Vehicle the action mapping is centred on, as a flight controller knows it."""
    options: dict
    """The task's numeric options by name (:func:`numeric_options`), as arrays."""
    max_steps_in_episode: int = struct.field(pytree_node=False, default=500)
    """Control steps before truncation (static: from the env's config)."""


def numeric_options(config) -> dict[str, Any]:
    """The options of a task config that ``EnvParams`` carries: floats and float tuples.

    By their own names (:meth:`~quadjax.tasks.config.TaskConfig.flat`): ``w_pos``, not
    ``reward.w_pos``.
    """
    out = {}
    for name, v in config.flat().items():
        if name in STATIC_OPTIONS or isinstance(v, bool):
            continue
        if isinstance(v, float) or (
            isinstance(v, tuple) and v and all(isinstance(t, float) for t in v)
        ):
            out[name] = v
    return out


class QuadjaxGymnaxEnv(environment.Environment):
    """A quadjax task as a gymnax environment (one drone; vmap for many).

    Args:
        task: a registered task name (``"hover"``, ``"track"``, ``"reach"``), or a ready
            :class:`~quadjax.envs.QuadEnv` (:func:`~quadjax.envs.core.as_quad_env`).
        **kwargs: as for :class:`~quadjax.envs.QuadEnv` (``params``, ``randomization``,
            ``motor_dynamics``, task options); they set the defaults and static options.
    """

    _supports_transition_gradients = True

    def __init__(self, task: str | QuadEnv = "hover", **kwargs: Any):
        super().__init__()
        self.quad_env = as_quad_env(task, **kwargs)

    # -- gymnax interface ------------------------------------------------------------------
    @property
    def name(self) -> str:
        """Environment name: the task's Gymnasium id, e.g. ``quadjax/Hover-v0``."""
        return gym_id(self.quad_env.task_name)

    @property
    def num_actions(self) -> int:
        """Length of the action vector."""
        return self.quad_env.action_size

    @property
    def default_params(self) -> EnvParams:
        """The env's vehicle and options as :class:`EnvParams`."""
        env = self.quad_env
        return self._env_params(env.params, env.params, env.config)

    def _env_params(self, vehicle: QuadParams, nominal: QuadParams, config) -> EnvParams:
        return EnvParams(
            vehicle=vehicle,
            nominal=nominal,
            options={k: jnp.asarray(v) for k, v in numeric_options(config).items()},
            max_steps_in_episode=self.quad_env.episode_steps,
        )

    def make_params(self, vehicle=None, nominal=None, **options: Any) -> EnvParams:
        """Validated :class:`EnvParams` for a vehicle and numeric task options.

        ``vehicle`` and ``nominal`` are preset names or ``QuadParams`` (default: the
        env's vehicle): ``vehicle`` is flown, ``nominal`` is what the action mapping is
        centred on, as domain randomisation would have it. A ``UserWarning`` says when
        their hover thrusts differ by more than 2x (another airframe with the env's
        mapping: pass ``nominal`` too). Options not given keep the env's values. Stack
        several with :func:`stack_env_params` for ``jax.vmap``.

        Raises:
            ValueError: an invalid vehicle (naming the field), an unknown option, a
                static option, or an option value the task config refuses.
        """
        env = self.quad_env
        allowed = numeric_options(env.config)
        unknown = set(options) - set(allowed)
        if unknown:
            raise ValueError(
                f"options: {sorted(unknown)} are not numeric options of the "
                f"{env.task_name} task; EnvParams carries {sorted(allowed)}"
            )
        try:
            checked = env.config.replace(**options)  # the config's own rules
        except ValidationError as err:
            raise ConfigError(format_errors(err)) from None
        vehicle = _vehicle("vehicle", env.params if vehicle is None else vehicle, env.params)
        nominal = _vehicle("nominal", env.params if nominal is None else nominal, env.params)
        ratio = float(vehicle.mass * vehicle.gravity / (nominal.mass * nominal.gravity))
        if not 0.5 <= ratio <= 2.0:
            warnings.warn(
                f"make_params: the vehicle's weight is {ratio:.3g}x the nominal vehicle's, "
                "which the action mapping is centred on; pass nominal=... for another "
                "airframe",
                UserWarning,
                stacklevel=2,
            )
        return self._env_params(vehicle, nominal, checked)

    def reset_env(self, key: jax.Array, params: EnvParams):
        """Start an episode: physics drawn around ``params.vehicle``; ``(obs, state)``."""
        env = self.quad_env
        k_params, k_reset = jax.random.split(key)
        physics = sample_params(k_params, params.vehicle, env.randomization)
        config = traced_config(env.config, params.options)
        return env.task.reset(k_reset, physics, config, params.nominal)

    def step_env(self, key: jax.Array, state, action, params: EnvParams):
        """One control step: ``(obs, state, reward, terminated, info)``."""
        env = self.quad_env
        config = traced_config(env.config, params.options)
        out = env.task.step(key, state, action, config)
        obs, new = self._apply_transition_gradient_policy(out.obs, out.state)
        info = dict(out.metrics)
        return obs, new, out.reward, out.terminated, info

    @partial(jax.jit, static_argnames=("self",))
    def step(self, key: jax.Array, state, action, params: EnvParams | None = None):
        """Step with same-step auto-reset (quadjax's shared one; gymnax's semantics).

        Returns ``(obs, state, reward, terminated, truncated, info)``; where the episode
        ended, ``obs``/``state`` start the next one and ``info["final_observation"]`` is
        the ended episode's last observation.
        """
        if params is None:
            params = self.default_params
        key_step, key_reset = jax.random.split(key)
        obs, new, reward, terminated, info = self.step_env(key_step, state, action, params)
        truncated = self.is_truncated(new, params) & ~terminated
        done = terminated | truncated
        obs_next, state_next = auto_reset(
            done, (obs, new), lambda k: self.reset_env(k, params), key_reset
        )
        info = {
            **info,
            "terminated": terminated,
            "truncated": truncated,
            "final_observation": obs,
        }
        return obs_next, state_next, reward, terminated, truncated, info

    def is_truncated(self, state, params: EnvParams) -> jax.Array:
        """Time limit reached."""
        return state.t >= params.max_steps_in_episode

    def is_terminated(self, state, params: EnvParams) -> jax.Array:
        """Whether ``state`` ends its episode: the task's own rule, or a non-finite state.

        The same rule ``step_env`` applies to the state it returns.
        """
        config = traced_config(self.quad_env.config, params.options)
        task = self.quad_env.task
        err, _ = task.errors(state, config)
        return task.terminated(err, config) | ~jnp.all(jnp.isfinite(state.x))

    def action_space(self, params: EnvParams | None = None) -> spaces.Box:
        """Actions in [-1, 1] per entry (float32)."""
        return spaces.Box(-1.0, 1.0, (self.quad_env.action_size,), jnp.float32)

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        """Unbounded float32 observation vector."""
        n = self.quad_env.observation_size
        return spaces.Box(-jnp.inf, jnp.inf, (n,), jnp.float32)


def _vehicle(name: str, value, built: QuadParams) -> QuadParams:
    if isinstance(value, str):
        from quadjax.params import load_params

        value = load_params(value)
    if not isinstance(value, QuadParams):
        raise ValueError(f"{name}: expected a preset name or QuadParams, got {value!r}")
    if value.batch_shape:
        raise ValueError(f"{name}: one vehicle per EnvParams (stack_env_params to batch)")
    if value.num_rotors != built.num_rotors:
        raise ValueError(
            f"{name}: the env was built for {built.num_rotors} rotors, got {value.num_rotors}"
        )
    if _terms(value) != _terms(built):
        raise ValueError(
            f"{name}: the env was built for the model terms {_terms(built)}, this vehicle "
            f"has {_terms(value)}; build the env with this vehicle (params=...) or set "
            "the same terms on it (QuadParams.replace)"
        )
    try:
        return value.validate()
    except ValueError as err:
        raise ValueError(f"{name}.{err}") from None


def _terms(p: QuadParams) -> dict[str, bool]:
    """The static model switches of a vehicle, by name (they shape the compiled step)."""
    return {**p.model_terms._asdict(), "motor_tau_down": p.motor_tau_down is not None}


def stack_env_params(params: list[EnvParams]) -> EnvParams:
    """Stack :class:`EnvParams` along a new leading axis, for ``jax.vmap`` over vehicles.

    Raises:
        ValueError: an empty list, or sets whose vehicles differ in rotors or model
            terms, or whose episode lengths differ (naming the first that does).
    """
    if not params or not all(isinstance(p, EnvParams) for p in params):
        raise ValueError("stack_env_params: expected a non-empty list of EnvParams")
    first = params[0]
    for i, p in enumerate(params[1:], start=1):
        for name in ("vehicle", "nominal"):
            a, b = getattr(first, name), getattr(p, name)
            if a.num_rotors != b.num_rotors or _terms(a) != _terms(b):
                raise ValueError(
                    f"stack_env_params: params[{i}].{name} has {b.num_rotors} rotors and "
                    f"model terms {_terms(b)}; params[0].{name} {a.num_rotors} and "
                    f"{_terms(a)}: one batch needs the same of both"
                )
        if p.max_steps_in_episode != first.max_steps_in_episode or set(p.options) != set(
            first.options
        ):
            raise ValueError(f"stack_env_params: params[{i}] is for another env (options)")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *params)


def make(task: str | QuadEnv = "hover", **kwargs: Any) -> tuple[QuadjaxGymnaxEnv, EnvParams]:
    """``(env, env.default_params)``, as ``gymnax.make`` returns them."""
    env = QuadjaxGymnaxEnv(task, **kwargs)
    return env, env.default_params
