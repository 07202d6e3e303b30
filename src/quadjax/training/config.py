"""Training configuration: one YAML file per run, validated before anything trains.

A config has these sections (``configs/train/*.yaml``)::

    trainer: brax            # "brax" (Brax PPO), "sb3" (SB3 PPO) or "apg" (BPTT / SHAC)
    task: hover              # a registered task: "hover", "track", "reach" or your own
    seed: 0
    env:                     # the QuadEnv the policy trains on
      params: crazyflie_x    # preset name or YAML path
      randomization: default # null, a name in configs/randomization, or a YAML path
      motor_dynamics: null   # null keeps the vehicle's own setting
      options: {}            # task options (HoverConfig / TrackConfig fields)
    network:
      policy_hidden: [32, 32]
      value_hidden: [64, 64]
      activation: tanh       # tanh | relu | silu | elu
      init_noise_std: 0.5    # initial action noise (std of the Gaussian)
      value_obs: observation # or privileged: the critic also reads the episode's physics
    ppo: {...}               # the trainer's own PPO arguments, by their own names
    eval:
      episodes: 1000         # evaluation episodes (train/evaluate.py's default)
      seed: 12345
      select: null           # or {episodes: 500, seed: 2024}: the run's policy is the best
                             # of its last stage's checkpoints on those episodes

``ppo`` keys are those of ``brax.training.agents.ppo.train.train`` (scalars only) or of
``stable_baselines3.PPO`` plus ``num_timesteps``, ``num_envs``, ``num_checkpoints`` and
``normalize_observations`` (SB3's ``VecNormalize`` on observations, default true) and
``normalize_rewards`` (``VecNormalize`` scaling rewards by the running return's std, for
PPO's value targets; default false);
each value must have the type of the trainer's own default.

The schema is pydantic (:mod:`quadjax.schema`): :func:`load_config` returns a
:class:`BraxTrainConfig` or :class:`SB3TrainConfig` with typed access
(``cfg.ppo.num_timesteps``); unknown keys, wrong types and bad values raise
:class:`~quadjax.schema.ConfigError` naming the key. Overrides use dotted keys with YAML
values, ``ppo.learning_rate=3e-4``, and go through the same schema.
"""

from __future__ import annotations

import copy
import functools
import inspect
import os
import typing
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    Field,
    WithJsonSchema,
    create_model,
    field_serializer,
    model_validator,
)

from quadjax.registry import get_task, task_names
from quadjax.schema import (
    STRICT,
    ConfigError,
    Count,
    NonNegativeInt,
    Positive,
    validate,
)

__all__ = [
    "ACTIVATIONS",
    "TRAINERS",
    "apply_overrides",
    "check_config",
    "list_train_configs",
    "load_config",
    "make_env",
    "save_config",
    "train_config_schema",
]

TRAINERS = ("brax", "sb3", "apg")
Activation = Literal["tanh", "relu", "silu", "elu"]
ACTIVATIONS = typing.get_args(Activation)
ValueObs = Literal["observation", "privileged"]
"""What the value network reads: the policy's observation, or that plus the episode's
physics factors (an asymmetric actor-critic; Brax only)."""


def _registered_task(name: str) -> str:
    if name not in task_names():
        raise ValueError(f"unknown task {name!r}; expected one of {task_names()}")
    return name


TaskName = Annotated[str, AfterValidator(_registered_task), WithJsonSchema({"type": "string"})]
"""A registered task (shipped, or added with :func:`quadjax.register_task`)."""
LayerSizes = Annotated[list[Count], Field(min_length=1)]


class EnvSection(BaseModel):
    """The environment a policy trains on (a :class:`~quadjax.envs.QuadEnv`)."""

    model_config = STRICT

    params: str = "crazyflie_x"
    """Vehicle preset name or YAML path."""
    randomization: str | None = None
    """``null``, a name in ``configs/randomization``, or a YAML path."""
    motor_dynamics: bool | None = None
    """``null`` keeps the vehicle's own setting."""
    options: dict[str, Any] = {}
    """Task options: the fields of the task's config (e.g. ``HoverConfig``)."""


class NetworkSection(BaseModel):
    """Policy and value networks (multi-layer perceptrons)."""

    model_config = STRICT

    policy_hidden: LayerSizes = [32, 32]
    """Hidden layer sizes of the policy."""
    value_hidden: LayerSizes = [64, 64]
    """Hidden layer sizes of the value function."""
    activation: Activation = "tanh"
    """Hidden-layer activation."""
    init_noise_std: Positive = 0.5
    """Initial action noise (std of the Gaussian policy)."""
    value_obs: ValueObs = "observation"
    """``privileged``: the critic also reads the episode's physics (Brax only)."""


class SelectSection(BaseModel):
    """Choose the run's policy by evaluation (:mod:`quadjax.training.selection`)."""

    model_config = STRICT

    episodes: Count = 500
    """Episodes of the training env per candidate checkpoint."""
    seed: NonNegativeInt = 2024
    """Their seed: not ``eval.seed``, so the report never scores the episodes it chose on."""


class EvalSection(BaseModel):
    """The evaluation after training (``quadjax-evaluate``'s defaults)."""

    model_config = STRICT

    episodes: Count = 1000
    """Evaluation episodes."""
    seed: NonNegativeInt = 12345
    """Seed of the evaluation episodes."""
    select: SelectSection | None = None
    """If set, the run's policy is the best of its last stage's checkpoints on these
    episodes (``RUN/selected.json``), not the newest."""

    @model_validator(mode="after")
    def _select_elsewhere(self):
        if self.select is not None and self.select.seed == self.seed:
            raise ValueError(
                f"select.seed: must differ from eval.seed ({self.seed}); choosing the "
                "policy on the report's own episodes would score it on what it was chosen by"
            )
        return self


class _TrainConfigBase(BaseModel):
    model_config = STRICT

    task: TaskName = "hover"
    """A registered task (:mod:`quadjax.registry`)."""
    seed: NonNegativeInt = 0
    """Training seed."""
    env: EnvSection = EnvSection()
    network: NetworkSection = NetworkSection()
    eval: EvalSection = EvalSection()

    @model_validator(mode="after")
    def _task_options(self):  # the options are the task config's own fields
        get_task(self.task).config_cls.from_dict(self.env.options, "env.options")
        return self

    @field_serializer("ppo", check_fields=False)
    def _set_ppo_keys(self, ppo):  # a saved config lists what the file set, not defaults
        return ppo.model_dump(exclude_unset=True)

    def raw(self) -> dict[str, Any]:
        """The config as plain YAML-ready data (``config.yaml`` of a run)."""
        return self.model_dump(mode="json")


class _BraxChecks(_TrainConfigBase):
    @model_validator(mode="after")
    def _stages_continue(self):
        end = self.ppo.num_timesteps
        for i, stage in enumerate(self.stages):
            if (
                "normalize_observations" in stage.model_fields_set
                and not stage.normalize_observations
            ):
                raise ValueError(
                    f"stages[{i}].normalize_observations: quadjax policies are saved normalised"
                )
            if stage.num_timesteps <= end:
                raise ValueError(
                    f"stages[{i}].num_timesteps: must exceed the previous stage's end {end}, "
                    f"got {stage.num_timesteps!r}"
                )
            end = stage.num_timesteps
        return self

    @field_serializer("stages", check_fields=False)
    def _set_stage_keys(self, stages):
        return [s.model_dump(exclude_unset=True) for s in stages]


class _OwnCriticChecks(_TrainConfigBase):
    """SB3 and APG: the critic reads the policy's observation (no privileged critic)."""

    @model_validator(mode="after")
    def _critic(self):
        if self.network.value_obs == "privileged":
            raise ValueError(
                "network.value_obs: 'privileged' (the asymmetric critic) is Brax-only"
            )
        return self


Rate = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Weight = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class BPTTCost(BaseModel):
    """Weights of the per-step cost BPTT descends (:func:`~quadjax.training.bptt.step_cost`)."""

    model_config = STRICT

    pos: Weight = 1.0
    """Squared position error, 1/m^2."""
    pos_l1: Weight = 1.0
    """Position error norm (smoothed over 1 cm), 1/m: removes the last centimetres."""
    vel: Weight = 0.05
    """Squared velocity error (world frame), s^2/m^2."""
    rate: Weight = 0.01
    """Squared body rates, s^2/rad^2."""
    tilt: Weight = 0.5
    """Tilt ``1 - R_zz`` (0 upright, 2 upside down)."""
    action: Weight = 0.01
    """Squared action."""
    action_rate: Weight = 0.05
    """Squared change of the action from the previous step."""


class APGSection(BaseModel):
    """Settings of the analytic-policy-gradient trainer (:mod:`quadjax.training.apg`)."""

    model_config = STRICT

    method: Literal["shac", "bptt"] = "shac"
    """``bptt``: a deterministic policy descends the window's cost, no critic
    (:mod:`quadjax.training.bptt`); ``shac``: a stochastic policy ascends the window's
    reward bootstrapped by a learnt value (:mod:`quadjax.training.apg`)."""
    num_timesteps: Count
    """Training budget, env steps (rounded up to whole iterations per checkpoint)."""
    num_envs: Count = 256
    """Drones flown in parallel."""
    horizon: Count = 32
    """Window length, control steps: the gradient's reach back in time."""
    learning_rate: Rate = 2e-3
    """Actor (policy) learning rate (Adam)."""
    critic_learning_rate: Rate = 2e-3
    """Critic (value) learning rate (Adam; shac)."""
    lr_schedule: Literal["constant", "linear", "cosine"] = "linear"
    """The learning rates constant, or decaying linearly or along a cosine to 0."""
    discounting: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 0.99
    """Discount factor per control step."""
    gae_lambda: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.95
    """TD(lambda) of the critic's targets (shac)."""
    max_grad_norm: Rate = 1.0
    """Global gradient-norm clip of every update."""
    critic_epochs: Count = 4
    """Passes of the critic over each window (shac)."""
    critic_minibatches: Count = 4
    """Minibatches per pass (``num_envs * horizon`` must divide evenly; shac)."""
    target_critic_alpha: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.2
    """Polyak factor of the target critic (0: the critic itself; shac)."""
    reward_scaling: Rate = 1.0
    """Factor on every reward before learning (shac)."""
    redraw_steps: Count = 128
    """A drone takes a fresh start after this many control steps of its episode (bptt);
    also when it leaves the task's box or its state is not finite."""
    random_phase: bool = False
    """A fresh start (bptt) begins at a random step of its episode, up to
    ``redraw_steps``, moved onto the reference there (position and velocity shifted by
    the reference's change): every window sees every part of a trajectory, not only its
    start. Evaluation starts every episode at its beginning."""
    train_substeps: Count | None = None
    """Physics sub-steps per control step while training (bptt); null: the task's own.
    Evaluation always flies the task's own."""
    cost: BPTTCost = BPTTCost()
    """The per-step cost (bptt)."""
    num_checkpoints: Count = 5
    """Checkpoints (and progress records) over the run."""

    @model_validator(mode="after")
    def _minibatches(self):
        if self.method == "shac" and (self.num_envs * self.horizon) % self.critic_minibatches:
            raise ValueError(
                f"apg.critic_minibatches: must divide num_envs * horizon "
                f"({self.num_envs * self.horizon}), got {self.critic_minibatches}"
            )
        return self


# ---------------------------------------------------------------------------- PPO sections
# The PPO keys a config file may set, listed here (not read from the installed trainer):
# a dependency upgrade cannot change what a file may say. tests/training/test_config.py
# checks each name and default against the installed Brax and SB3 signatures. Any other
# scalar argument goes through ``ppo.passthrough``, handed to the trainer as it is.
BRAX_PPO_KEYS: dict[str, Any] = {
    "max_devices_per_host": None, "wrap_env": True, "num_envs": 1, "episode_length": None,
    "action_repeat": 1, "learning_rate": 1e-4, "entropy_cost": 1e-4, "discounting": 0.9,
    "unroll_length": 10, "batch_size": 32, "num_minibatches": 16,
    "num_updates_per_batch": 2, "num_resets_per_eval": 0, "normalize_observations": False,
    "normalize_observations_std_eps": 0.0, "normalize_observations_mode": "welford",
    "normalize_until_count": None, "reward_scaling": 1.0, "clipping_epsilon": 0.3,
    "clipping_epsilon_value": None, "gae_lambda": 0.95, "max_grad_norm": None,
    "normalize_advantage": True, "vf_loss_coefficient": 0.5, "bootstrap_on_timeout": False,
    "use_distributional_critic": False, "desired_kl": 0.01, "learning_rate_schedule": None,
    "learning_rate_schedule_min_lr": 1e-5, "learning_rate_schedule_max_lr": 1e-2,
    "use_pmap_on_reset": True, "num_evals": 1, "num_eval_envs": 128,
    "deterministic_eval": False, "log_training_metrics": False,
    "training_metrics_steps": None, "run_evals": True,
}  # fmt: skip
"""``brax.training.agents.ppo.train`` arguments (with Brax 0.14's defaults) a file may set."""
SB3_PPO_KEYS: dict[str, Any] = {
    "learning_rate": 3e-4, "n_steps": 2048, "batch_size": 64, "n_epochs": 10, "gamma": 0.99,
    "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0, "vf_coef": 0.5,
    "max_grad_norm": 0.5, "target_kl": None, "normalize_advantage": True,
}  # fmt: skip
"""``stable_baselines3.PPO`` arguments (with SB3 2.9's defaults) a file may set."""
_OPTIONAL_INTS = {
    "max_devices_per_host", "episode_length", "normalize_until_count", "training_metrics_steps",
}  # fmt: skip
"""Keys whose default is None and whose value is an integer (other None defaults: floats)."""
_SB3_OWN = {
    "num_envs": (Count, 1),
    "num_checkpoints": (Count, 5),
    "normalize_observations": (bool, True),
    "normalize_rewards": (bool, False),
}
"""The SB3 trainer's own ``ppo`` keys (not ``stable_baselines3.PPO`` arguments)."""
_COUNTS = {
    "num_envs", "batch_size", "num_minibatches", "unroll_length", "num_evals",
    "num_eval_envs", "num_updates_per_batch", "episode_length", "action_repeat", "n_steps",
    "n_epochs", "max_devices_per_host", "normalize_until_count", "training_metrics_steps",
}  # fmt: skip
"""PPO integers that count something: >= 1 (every other integer >= 0)."""
_BOUNDS = {
    "learning_rate": {"gt": 0},
    "discounting": {"gt": 0, "le": 1},
    "gamma": {"gt": 0, "le": 1},
    "gae_lambda": {"ge": 0, "le": 1},
    "clipping_epsilon": {"gt": 0},
    "clipping_epsilon_value": {"gt": 0},
    "clip_range": {"gt": 0},
    "reward_scaling": {"gt": 0},
    "max_grad_norm": {"gt": 0},
    "target_kl": {"gt": 0},
    "desired_kl": {"gt": 0},
}
"""PPO numbers with a range; every other number is >= 0."""
_LR_SCHEDULES = ("NONE", "ADAPTIVE_KL")
"""Brax's ``LRSchedule`` names."""
PassThrough = dict[str, bool | int | float | str | None]
"""Further scalar trainer arguments, unchecked by quadjax (the trainer checks them)."""


def ppo_arguments(section, trainer_fn, owned=()) -> dict[str, Any]:
    """The ``ppo`` keys a config sets, then its ``passthrough`` ones, as trainer arguments.

    Args:
        section: the config's ``ppo`` section.
        trainer_fn: the function the arguments go to (its signature names the valid ones).
        owned: arguments quadjax passes itself.

    Raises:
        ConfigError: a passthrough key that the trainer does not take, that quadjax sets
            itself, or that the ``ppo`` section lists (set it there).
    """
    kw = section.model_dump(exclude_unset=True)
    extra = kw.pop("passthrough", {})
    taken = set(inspect.signature(trainer_fn).parameters)
    for key in extra:
        if key in kw or key in type(section).model_fields:
            raise ConfigError(f"ppo.passthrough.{key}: a checked key; set it as ppo.{key}")
        if key in owned or key not in taken:
            raise ConfigError(
                f"ppo.passthrough.{key}: not an argument {trainer_fn.__qualname__} takes "
                "from a config"
            )
    return {**kw, **extra}


def _number_type(key: str, default: Any):
    """The schema type of one PPO argument, from its default."""
    if isinstance(default, bool):
        return bool
    kind = type(default)
    if default is None:  # Optional[int] / Optional[float]
        kind = int if key in _OPTIONAL_INTS else float
    if kind is int:
        out = Annotated[int, Field(ge=1 if key in _COUNTS else 0)]
    elif kind is float:
        out = Annotated[float, Field(allow_inf_nan=False, **_BOUNDS.get(key, {"ge": 0}))]
    else:
        out = kind
    return out | None if default is None else out


def _brax_fields() -> dict[str, tuple]:
    fields = {"num_timesteps": (Count, ...)}
    for name, default in BRAX_PPO_KEYS.items():
        if name == "learning_rate_schedule":
            fields[name] = (Literal[_LR_SCHEDULES] | None, default)
        else:
            fields[name] = (_number_type(name, default), default)
    return fields


def _sb3_fields() -> dict[str, tuple]:
    fields = {"num_timesteps": (Count, ...), **_SB3_OWN}
    for key, default in SB3_PPO_KEYS.items():
        fields[key] = (_number_type(key, default), default)
    return fields


@functools.cache
def _model(trainer: str) -> type[BaseModel]:
    """One trainer's config model, built on first use (no framework is imported)."""
    if trainer == "brax":
        brax = _brax_fields()
        brax_ppo = create_model(
            "BraxPPO", __config__=STRICT, passthrough=(PassThrough, {}), **brax
        )
        stage = create_model(
            "BraxStage",
            __config__=STRICT,
            **{k: (v[0], ...) if k == "num_timesteps" else v for k, v in brax.items()},
        )
        return create_model(
            "BraxTrainConfig",
            __base__=_BraxChecks,
            trainer=(Literal["brax"], ...),
            ppo=(brax_ppo, ...),
            stages=(list[stage], []),
        )
    if trainer == "apg":
        return create_model(
            "APGTrainConfig",
            __base__=_OwnCriticChecks,
            trainer=(Literal["apg"], ...),
            apg=(APGSection, ...),
        )
    sb3_ppo = create_model(
        "SB3PPO", __config__=STRICT, passthrough=(PassThrough, {}), **_sb3_fields()
    )
    return create_model(
        "SB3TrainConfig",
        __base__=_OwnCriticChecks,
        trainer=(Literal["sb3"], ...),
        ppo=(sb3_ppo, ...),
    )


def __getattr__(name: str):  # BraxTrainConfig / SB3TrainConfig / TrainConfig, built lazily
    if name == "BraxTrainConfig":
        return _model("brax")
    if name == "SB3TrainConfig":
        return _model("sb3")
    if name == "APGTrainConfig":
        return _model("apg")
    if name == "TrainConfig":
        models = tuple(_model(t) for t in TRAINERS)
        return Annotated[Union[models], Field(discriminator="trainer")]  # noqa: UP007
    raise AttributeError(name)


def train_config_schema() -> dict[str, Any]:
    """JSON Schema of a training config file (either trainer)."""
    from pydantic import TypeAdapter

    return TypeAdapter(__getattr__("TrainConfig")).json_schema()


# ---------------------------------------------------------------------------- loading
def check_config(cfg) -> BaseModel:
    """Validate a config mapping (or re-validate a config); returns the typed config.

    Raises:
        ConfigError: unknown keys, wrong types, bad values (the message names the key).
        ConfigNotFoundError: the vehicle preset or randomisation named does not exist.
    """
    if isinstance(cfg, BaseModel):
        cfg = cfg.model_dump(exclude_unset=True)
    if not isinstance(cfg, dict):
        raise ConfigError(f"config: expected a mapping, got {type(cfg).__name__}")
    trainer = cfg.get("trainer")
    if trainer not in TRAINERS:
        raise ConfigError(f"trainer: expected one of {list(TRAINERS)}, got {trainer!r}")
    out = validate(_model(trainer), cfg)
    make_env(out)  # builds the env: the vehicle preset and randomisation are loaded here
    return out


def make_env(cfg, **overrides):
    """The :class:`~quadjax.envs.QuadEnv` a config trains on.

    ``cfg`` is a loaded config or the plain ``config`` a checkpoint's ``meta.json``
    records; keyword arguments replace entries of its ``env`` section (e.g.
    ``randomization=None``, or a :class:`~quadjax.envs.Randomization`).
    """
    from quadjax.envs.core import QuadEnv

    if isinstance(cfg, BaseModel):
        cfg = cfg.model_dump()
    env = {**cfg["env"], **overrides}
    return QuadEnv(
        cfg["task"],
        params=env["params"],
        randomization=env.get("randomization"),
        motor_dynamics=env.get("motor_dynamics"),
        **env.get("options", {}),
    )


def list_train_configs() -> list[str]:
    """Names of the shipped training configs (``--config NAME``)."""
    from quadjax.resources import list_configs

    return list_configs("train")


def apply_overrides(cfg: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``section.key=value`` overrides (values parsed as YAML) to a raw config.

    A task option's short form (``env.options.action_mode``) sets it in its section
    (``env.options.plant.action_mode``), where the shipped files keep it.
    """
    from quadjax.resources import load_yaml
    from quadjax.tasks.config import TaskConfig

    cfg = copy.deepcopy(cfg)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r}: expected KEY=VALUE, e.g. ppo.learning_rate=3e-4")
        key, text = item.split("=", 1)
        value = load_yaml(text, f"override {item!r}: value")
        node = cfg
        parts = key.strip().split(".")
        if parts[:2] == ["env", "options"] and len(parts) > 2:
            # the short form of a section's option lands in its section (as in the file)
            section = TaskConfig.section_of().get(parts[2])
            if section is not None:
                parts = parts[:2] + [section] + parts[2:]
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"override {item!r}: {part!r} is not a section")
        node[parts[-1]] = value
    return cfg


def load_config(path: str | os.PathLike, overrides: list[str] = ()):
    """Read, override and validate a training config: a name (``hover_brax``) or a path.

    Raises:
        ConfigNotFoundError: an unknown name (the message lists the shipped ones) or a
            missing file (a ``ValueError`` and a ``FileNotFoundError``).
        ConfigError: an invalid config, naming the key.
    """
    from quadjax.resources import ConfigNotFoundError, read_config

    try:
        raw, label = read_config("train", path)
    except ConfigNotFoundError as e:
        raise ConfigNotFoundError(f"config: {e}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"config {label!r}: expected a mapping at the top level")
    return check_config(apply_overrides(raw, list(overrides)))


def save_config(cfg, path: str | os.PathLike) -> None:
    """Write a config as YAML, atomically (a plain mapping is checked first)."""
    from quadjax.files import write_text
    from quadjax.resources import dump_yaml

    data = (cfg if isinstance(cfg, BaseModel) else check_config(cfg)).raw()
    write_text(path, dump_yaml(data))
