"""Training configuration: one YAML file per run, validated before anything trains.

A config has these sections (``configs/train/*.yaml``)::

    trainer: brax            # "brax" (brax.training.agents.ppo) or "sb3" (stable-baselines3)
    task: hover              # "hover" or "track"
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

``ppo`` keys are those of ``brax.training.agents.ppo.train.train`` (scalars only) or of
``stable_baselines3.PPO`` plus ``num_timesteps``, ``num_envs``, ``num_checkpoints`` and
``normalize_observations`` (SB3's ``VecNormalize`` on observations, default true) and
``normalize_rewards`` (``VecNormalize`` scaling rewards by the running return's std, for
PPO's value targets; default false);
each value must have the type of the trainer's own default. Unknown keys anywhere raise
``ValueError`` naming them. Overrides use dotted keys with YAML values: ``ppo.learning_rate=3e-4``.
"""

from __future__ import annotations

import copy
import inspect
import math
import os
from pathlib import Path
from typing import Any

import yaml


def _load_yaml(text: str):
    from quadjax.resources import load_yaml

    return load_yaml(text)


__all__ = [
    "ACTIVATIONS",
    "TRAINERS",
    "apply_overrides",
    "check_config",
    "list_train_configs",
    "load_config",
    "save_config",
]

TRAINERS = ("brax", "sb3")
ACTIVATIONS = ("tanh", "relu", "silu", "elu")
VALUE_OBS = ("observation", "privileged")
"""What the value network reads: the policy's observation, or that plus the episode's
physics factors (an asymmetric actor-critic; Brax only)."""

_DEFAULTS: dict[str, Any] = {
    "trainer": None,
    "task": "hover",
    "seed": 0,
    "env": {"params": "crazyflie_x", "randomization": None, "motor_dynamics": None, "options": {}},
    "network": {
        "policy_hidden": [32, 32],
        "value_hidden": [64, 64],
        "activation": "tanh",
        "init_noise_std": 0.5,
        "value_obs": "observation",
    },
    "ppo": {},
    "stages": [],
    "eval": {"episodes": 1000, "seed": 12345},
}

# Brax ppo.train arguments a YAML file may set: its scalar options. The rest (environment,
# network_factory, callbacks, checkpoint paths) belong to quadjax's trainer.
_BRAX_OWNED = {
    "environment",
    "eval_env",
    "network_factory",
    "progress_fn",
    "policy_params_fn",
    "randomization_fn",
    "wrap_env_fn",
    "save_checkpoint_path",
    "restore_checkpoint_path",
    "restore_params",
    "restore_value_fn",
    "seed",
    "vision",
    "augment_pixels",
}
# stable-baselines3 PPO arguments a YAML file may set, besides num_timesteps / num_envs.
_SB3_KEYS = (
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "target_kl",
    "normalize_advantage",
)


def _brax_ppo_defaults() -> dict[str, Any]:
    from brax.training.agents.ppo import train as brax_ppo

    out = {}
    for name, p in inspect.signature(brax_ppo.train).parameters.items():
        if name in _BRAX_OWNED or p.default is inspect.Parameter.empty:
            if name == "num_timesteps":
                out[name] = 0
            continue
        if p.default is None or isinstance(p.default, bool | int | float | str):
            out[name] = p.default
    return out


def _brax_ppo_choices() -> dict[str, list[str]]:
    """Brax PPO arguments that take one of a few names (enums) instead of a number."""
    from brax.training.agents.ppo.optimizer import LRSchedule

    return {"learning_rate_schedule": [e.value for e in LRSchedule]}


def _sb3_ppo_defaults() -> dict[str, Any]:
    from stable_baselines3 import PPO

    sig = inspect.signature(PPO.__init__).parameters
    out = {
        "num_timesteps": 0,
        "num_envs": 1,
        "num_checkpoints": 5,
        "normalize_observations": True,
        "normalize_rewards": False,
    }
    out.update({k: sig[k].default for k in _SB3_KEYS})
    return out


def _type_ok(value, default) -> bool:
    if default is None:  # optional numbers (max_grad_norm, target_kl, episode_length)
        return value is None or (isinstance(value, int | float) and not isinstance(value, bool))
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, int | float) and not isinstance(value, bool)
    return isinstance(value, type(default))


def _check_keys(section: str, data, allowed) -> None:
    if not isinstance(data, dict):
        raise ValueError(f"{section}: expected a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"{section}: unknown keys {unknown}; allowed: {sorted(allowed)}")


_COUNTS = {
    "num_timesteps", "num_envs", "num_checkpoints", "batch_size", "num_minibatches",
    "unroll_length", "num_evals", "num_eval_envs", "num_updates_per_batch", "episode_length",
    "action_repeat", "n_steps", "n_epochs", "num_resets_per_eval",
}  # fmt: skip
"""PPO integers that count something: >= 1 (``num_resets_per_eval`` >= 0)."""
_RANGES = {
    "learning_rate": (0.0, None, "> 0"),
    "discounting": (0.0, 1.0, "in (0, 1]"),
    "gamma": (0.0, 1.0, "in (0, 1]"),
    "gae_lambda": (-1e-300, 1.0, "in [0, 1]"),
    "clipping_epsilon": (0.0, None, "> 0"),
    "clip_range": (0.0, None, "> 0"),
    "clip_range_vf": (0.0, None, "> 0"),
    "reward_scaling": (0.0, None, "> 0"),
    "max_grad_norm": (0.0, None, "> 0"),
    "target_kl": (0.0, None, "> 0"),
    "desired_kl": (0.0, None, "> 0"),
}
"""PPO floats with a range: ``(exclusive low, inclusive high, text)``; others >= 0."""


def _check_ppo_number(name: str, key: str, value, default) -> None:
    """The range rule for one PPO number (types were checked before)."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if isinstance(value, int) and key in _COUNTS:
        low = 0 if key == "num_resets_per_eval" else 1
        if value < low:
            raise ValueError(f"{name}: expected an integer >= {low}, got {value!r}")
        return
    if key in _RANGES:
        low, high, text = _RANGES[key]
        if not value > low or (high is not None and value > high):
            raise ValueError(f"{name}: must be {text}, got {value!r}")
        return
    floor = min(0, default) if isinstance(default, int | float) else 0
    if value < floor:  # e.g. SB3's sde_sample_freq defaults to -1
        raise ValueError(f"{name}: must be >= {floor}, got {value!r}")


def _check_ppo_values(section: str, ppo: dict, defaults: dict, choices: dict) -> None:
    for key, value in ppo.items():
        if key in choices:
            if value is not None and value not in choices[key]:
                raise ValueError(
                    f"{section}.{key}: expected null or one of {choices[key]}, got {value!r}"
                )
            continue
        if not _type_ok(value, defaults[key]):
            want = "null or a number" if defaults[key] is None else type(defaults[key]).__name__
            raise ValueError(f"{section}.{key}: expected {want}, got {value!r}")
        _check_ppo_number(f"{section}.{key}", key, value, defaults[key])


def _check_stages(cfg: dict, defaults: dict, choices: dict) -> None:
    """Validate ``stages``: later phases of one run (brax trainer only).

    Each is ``num_timesteps`` (the run's total at its end, increasing) plus the PPO
    settings it changes, e.g. a lower learning rate.
    """
    stages = cfg["stages"]
    if not isinstance(stages, list):
        raise ValueError(f"stages: expected a list of mappings, got {stages!r}")
    if stages and cfg["trainer"] != "brax":
        raise ValueError("stages: only the brax trainer trains in stages")
    end = cfg["ppo"]["num_timesteps"]
    for i, stage in enumerate(stages):
        name = f"stages[{i}]"
        _check_keys(name, stage, defaults)
        if "num_timesteps" not in stage:
            raise ValueError(f"{name}.num_timesteps: required (the run's total at its end)")
        _check_ppo_values(name, stage, defaults, choices)
        if stage.get("normalize_observations") is False:
            raise ValueError(
                f"{name}.normalize_observations: quadjax policies are saved normalised"
            )
        if stage["num_timesteps"] <= end:
            raise ValueError(
                f"{name}.num_timesteps: must exceed the previous stage's end {end}, "
                f"got {stage['num_timesteps']!r}"
            )
        end = stage["num_timesteps"]


def _positive_int(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")


def check_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """Fill defaults and validate a config mapping; returns the resolved config.

    Raises:
        ValueError: unknown keys, wrong types, bad values (the message names the key).
    """
    _check_keys("config", cfg, _DEFAULTS)
    out = copy.deepcopy(_DEFAULTS)
    for key, value in cfg.items():
        if isinstance(_DEFAULTS[key], dict):
            _check_keys(key, value, _DEFAULTS[key] if key != "ppo" else value)
            out[key].update(copy.deepcopy(value))
        else:
            out[key] = value
    if out["trainer"] not in TRAINERS:
        raise ValueError(f"trainer: expected one of {list(TRAINERS)}, got {out['trainer']!r}")
    from quadjax.envs.core import TASKS

    if out["task"] not in TASKS:
        raise ValueError(f"task: expected one of {sorted(TASKS)}, got {out['task']!r}")
    if isinstance(out["seed"], bool) or not isinstance(out["seed"], int) or out["seed"] < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {out['seed']!r}")

    net = out["network"]
    for name in ("policy_hidden", "value_hidden"):
        sizes = net[name]
        if not isinstance(sizes, list | tuple) or not sizes:
            raise ValueError(f"network.{name}: expected a list of layer sizes, got {sizes!r}")
        for s in sizes:
            _positive_int(f"network.{name}", s)
        net[name] = [int(s) for s in sizes]
    if net["activation"] not in ACTIVATIONS:
        raise ValueError(
            f"network.activation: expected one of {list(ACTIVATIONS)}, got {net['activation']!r}"
        )
    std = net["init_noise_std"]
    if isinstance(std, bool) or not isinstance(std, int | float) or not 0 < std < math.inf:
        raise ValueError(f"network.init_noise_std: expected a number > 0, got {std!r}")
    if net["value_obs"] not in VALUE_OBS:
        raise ValueError(
            f"network.value_obs: expected one of {list(VALUE_OBS)}, got {net['value_obs']!r}"
        )
    if net["value_obs"] == "privileged" and out["trainer"] != "brax":
        raise ValueError("network.value_obs: 'privileged' (the asymmetric critic) is Brax-only")

    defaults = _brax_ppo_defaults() if out["trainer"] == "brax" else _sb3_ppo_defaults()
    _check_keys(f"ppo ({out['trainer']})", out["ppo"], defaults)
    choices = _brax_ppo_choices() if out["trainer"] == "brax" else {}
    _check_ppo_values("ppo", out["ppo"], defaults, choices)
    if "num_timesteps" not in out["ppo"]:
        raise ValueError("ppo.num_timesteps: required (the training budget in env steps)")
    _positive_int("ppo.num_timesteps", out["ppo"]["num_timesteps"])
    if out["trainer"] == "sb3":  # the trainer's own keys, defaults from _sb3_ppo_defaults
        for key in ("num_envs", "num_checkpoints", "normalize_observations", "normalize_rewards"):
            out["ppo"].setdefault(key, defaults[key])
        _positive_int("ppo.num_envs", out["ppo"]["num_envs"])
        _positive_int("ppo.num_checkpoints", out["ppo"]["num_checkpoints"])

    _check_stages(out, defaults, choices)

    _positive_int("eval.episodes", out["eval"]["episodes"])
    es = out["eval"]["seed"]
    if isinstance(es, bool) or not isinstance(es, int) or es < 0:
        raise ValueError(f"eval.seed: expected an integer >= 0, got {es!r}")

    env = out["env"]
    if not isinstance(env["options"], dict):
        raise ValueError(f"env.options: expected a mapping, got {env['options']!r}")
    make_env(out)  # builds the env: the task and vehicle options are validated here
    return out


def make_env(cfg: dict[str, Any]):
    """The :class:`~quadjax.envs.QuadEnv` a config trains on."""
    from quadjax.envs.core import QuadEnv

    env = cfg["env"]
    return QuadEnv(
        cfg["task"],
        params=env["params"],
        randomization=env["randomization"],
        motor_dynamics=env["motor_dynamics"],
        **env["options"],
    )


def _read_yaml(name_or_path) -> tuple[Any, str]:
    from quadjax.resources import ConfigNotFoundError, read_config_text

    try:
        text, label = read_config_text("train", name_or_path)
    except ConfigNotFoundError as e:
        raise ConfigNotFoundError(f"config: {e}") from None
    try:
        return _load_yaml(text), label
    except yaml.YAMLError as e:
        raise ValueError(f"config {label!r}: not valid YAML ({e})") from None


def list_train_configs() -> list[str]:
    """Names of the shipped training configs (``--config NAME``)."""
    from quadjax.resources import list_configs

    return list_configs("train")


def apply_overrides(cfg: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``section.key=value`` overrides (values parsed as YAML) to a raw config."""
    cfg = copy.deepcopy(cfg)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r}: expected KEY=VALUE, e.g. ppo.learning_rate=3e-4")
        key, text = item.split("=", 1)
        try:
            value = _load_yaml(text)
        except yaml.YAMLError as e:
            raise ValueError(f"override {item!r}: value is not valid YAML ({e})") from None
        node = cfg
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"override {item!r}: {part!r} is not a section")
        node[parts[-1]] = value
    return cfg


def load_config(path: str | os.PathLike, overrides: list[str] = ()) -> dict[str, Any]:
    """Read, override and validate a training config: a name (``hover_brax``) or a path.

    Raises:
        ValueError: an unknown name (the message lists the shipped ones), a missing file
            (also a ``FileNotFoundError``), or an invalid config naming the key.
    """
    raw, label = _read_yaml(path)
    if not isinstance(raw, dict):
        raise ValueError(f"config {label!r}: expected a mapping at the top level")
    return check_config(apply_overrides(raw, list(overrides)))


def save_config(cfg: dict[str, Any], path: str | os.PathLike) -> None:
    """Write a resolved config as YAML, atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump(cfg, sort_keys=False))
    os.replace(tmp, path)
