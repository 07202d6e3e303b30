"""Training, checkpoints, trained-policy loading and evaluation (needs the ``rl`` extra).

    from quadjax.training import load_policy, evaluate_run

    policy = load_policy("runs/hover")       # obs -> action, a pure JAX function
    report = evaluate_run("runs/hover", episodes=1000, json_path="hover.json")

Scripts: ``train/ppo_brax.py``, ``train/ppo_sb3.py``, ``train/evaluate.py``. Frameworks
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
    "train_brax",
    "train_sb3",
]


def __getattr__(name):
    if name == "evaluate_run":
        from quadjax.training.report import evaluate_run

        return evaluate_run
    if name == "train_brax":
        from quadjax.training.brax_ppo import train_brax

        return train_brax
    if name == "train_sb3":
        from quadjax.training.sb3_ppo import train_sb3

        return train_sb3
    raise AttributeError(f"module 'quadjax.training' has no attribute {name!r}")
