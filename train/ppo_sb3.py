"""Train a quadjax policy with stable-baselines3 PPO (the ``quadjax-train-sb3`` console script).

python train/ppo_sb3.py --config configs/train/hover_sb3.yaml --out runs/hover
python train/ppo_sb3.py --config hover_sb3 --out runs/hover --resume
"""

import os
import sys

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # XLA's harmless cache notices

from quadjax.cli import train_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(train_main("sb3", prog="train/ppo_sb3.py"))
