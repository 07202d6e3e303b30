"""Train a quadjax policy with Brax PPO (the ``quadjax-train-brax`` console script).

python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover
python train/ppo_brax.py --config hover_brax --out runs/hover --resume
"""

import os
import sys

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # XLA's harmless cache notices

from quadjax.cli import train_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(train_main("brax", prog="train/ppo_brax.py"))
