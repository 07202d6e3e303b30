"""Train a quadjax policy with analytic policy gradients (console script ``quadjax-train-apg``).

python train/apg.py --config configs/train/hover_apg.yaml --out runs/hover_apg
python train/apg.py --config hover_apg --out runs/hover_apg --resume
"""

import os
import sys

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # XLA's harmless cache notices

from quadjax.cli import train_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(train_main("apg", prog="train/apg.py"))
