"""Train a quadjax policy with Brax PPO.

python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover
python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover --resume
"""

import os
import sys
from pathlib import Path

# XLA's C++ log reports each reload from the run's compilation cache as an "error" about
# CPU tuning flags; harmless. TF_CPP_MIN_LOG_LEVEL=0 brings the log back.
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import train_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(train_main("brax"))
