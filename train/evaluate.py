"""Evaluate a trained run (either trainer) against the classical baseline.

The ``quadjax-evaluate`` console script; usage:

    python train/evaluate.py RUN_DIR --episodes 1000 --json REPORT.json
    python train/evaluate.py RUN_DIR --perturb mass=1.2 --perturb k_thrust=0.8

Writes the JSON report (success_rate, crash_rate, final_pos_error_m or rmse_m,
control_effort, episodes, and the same keys under "baseline" for the geometric
controller flown on the same episodes), PNG plots and a GIF beside it.
"""

import sys

from quadjax.cli import evaluate_main

if __name__ == "__main__":
    sys.exit(evaluate_main(prog="train/evaluate.py"))
