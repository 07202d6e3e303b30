"""Train a quadjax policy with stable-baselines3 PPO.

python train/ppo_sb3.py --config configs/train/hover_sb3.yaml --out runs/hover
python train/ppo_sb3.py --config configs/train/hover_sb3.yaml --out runs/hover --resume
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import train_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(train_main("sb3"))
