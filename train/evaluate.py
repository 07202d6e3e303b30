"""Evaluate a trained run (either trainer) against the classical baseline.

    python train/evaluate.py RUN_DIR --episodes 1000 --json REPORT.json
    python train/evaluate.py RUN_DIR --perturb mass=1.2 --perturb k_thrust=0.8

Writes the JSON report (success_rate, crash_rate, final_pos_error_m or rmse_m,
control_effort, episodes, and the same keys under "baseline" for the geometric
controller flown on the same episodes), PNG plots and a GIF beside it.
"""

import argparse
import json
import sys


def main(argv=None) -> int:
    """Parse arguments, evaluate, print the report; exit status 2 on bad input."""
    parser = argparse.ArgumentParser(prog="train/evaluate.py", description=__doc__.split("\n")[0])
    parser.add_argument("run", help="run folder (newest checkpoint) or a checkpoint folder")
    parser.add_argument("--episodes", type=int, help="episodes (default: config eval.episodes)")
    parser.add_argument("--json", help="report path (default RUN/eval/report.json)")
    parser.add_argument("--seed", type=int, help="episode seed (default: config eval.seed)")
    parser.add_argument(
        "--perturb",
        action="append",
        default=[],
        metavar="NAME=FACTOR",
        help="fly off-nominal physics, e.g. mass=1.2 (repeatable); controllers keep nominal",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--no-gif", action="store_true", help="skip the GIF")
    parser.add_argument("--force", action="store_true", help="replace an existing report")
    args = parser.parse_args(argv)

    from quadjax.training.checkpoint import CheckpointError
    from quadjax.training.report import evaluate_run, parse_perturbation

    try:
        report = evaluate_run(
            args.run,
            episodes=args.episodes,
            json_path=args.json,
            seed=args.seed,
            perturb=parse_perturbation(args.perturb),
            plots=not args.no_plots,
            gif=not args.no_gif,
            force=args.force,
        )
    except (ValueError, FileExistsError, CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
