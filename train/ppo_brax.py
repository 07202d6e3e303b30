"""Train a quadjax policy with Brax PPO.

python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover
python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover --resume
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import train_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(train_main("brax"))
