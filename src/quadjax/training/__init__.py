"""Training, checkpoints, trained-policy loading and evaluation (needs the ``rl`` extra).

    from quadjax.training import load_policy, evaluate_run

    policy = load_policy("runs/hover")       # obs -> action, a pure JAX function
    report = evaluate_run("runs/hover", episodes=1000, json_path="hover.json")

Scripts: ``train/ppo_brax.py``, ``train/ppo_sb3.py``, ``train/apg.py``,
``train/evaluate.py``. Frameworks
(Brax, stable-baselines3, torch, matplotlib) are imported only by the functions that
need them.
"""

from quadjax.training.checkpoint import CheckpointError, latest_checkpoint
from quadjax.training.config import check_config, load_config
from quadjax.training.policy import Policy, load_policy

__all__ = [
    "CheckpointError",
    "Policy",
    "check_config",
    "evaluate_run",
    "latest_checkpoint",
    "load_config",
    "load_policy",
    "train_apg",
    "train_brax",
    "train_sb3",
    "trainer",
]

_TRAINERS = {
    "brax": ("quadjax.training.brax_ppo", "train_brax"),
    "sb3": ("quadjax.training.sb3_ppo", "train_sb3"),
    "apg": ("quadjax.training.apg", "train_apg"),
}


def trainer(name: str):
    """The training function of a config's ``trainer``: ``trainer(cfg.trainer)(cfg, run)``."""
    import importlib

    if name not in _TRAINERS:
        raise ValueError(f"trainer: expected one of {list(_TRAINERS)}, got {name!r}")
    module, func = _TRAINERS[name]
    return getattr(importlib.import_module(module), func)


def __getattr__(name):
    if name == "evaluate_run":
        from quadjax.training.report import evaluate_run

        return evaluate_run
    if name in ("train_brax", "train_sb3", "train_apg"):
        return trainer(name.removeprefix("train_"))
    raise AttributeError(f"module 'quadjax.training' has no attribute {name!r}")
