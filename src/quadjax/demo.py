"""``make demo``: train a hover policy on the CPU, evaluate it, show where.

1. trains ``configs/train/hover_apg.yaml`` (backpropagation through the simulator, the
   fastest shipped hover recipe: under a minute on a 2-core CPU; ``--config hover_brax``
   for Brax PPO) into ``RUN/train`` (checkpoints, resolved config, TensorBoard log);
2. flies the policy and the geometric baseline on the same 1000 evaluation episodes and
   writes ``RUN/report.json``, ``RUN/report_flights.png``, ``RUN/report_paths.png`` and
   ``RUN/report.gif``;
3. prints the two side by side and the paths.

Usage: ``python -m quadjax.demo [--out runs/demo-...] [--episodes N] [--set KEY=VALUE]``.
An existing run folder is never reused.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["DEMO_CONFIG", "comparison_table", "main"]

DEMO_CONFIG = "hover_apg"
"""The config ``make demo`` trains: the shipped hover recipe that reaches its target
soonest from a cold start (docs/training.md, "Time to a hover policy")."""


def main(argv=None) -> int:
    """Command-line entry point of ``python -m quadjax.demo``."""
    ap = argparse.ArgumentParser(description="Train and evaluate a hover policy.")
    ap.add_argument(
        "--config",
        default=None,
        help=f"training config: a name or a YAML path (default {DEMO_CONFIG})",
    )
    ap.add_argument("--out", default=None, help="run folder (must not exist)")
    ap.add_argument("--episodes", type=int, default=None, help="evaluation episodes")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    from quadjax.cli import TRAINER_NAMES, exit_cleanly_on_sigterm
    from quadjax.registry import get_task
    from quadjax.training import trainer
    from quadjax.training.compilation import use_fast_cpu_compile
    from quadjax.training.config import load_config
    from quadjax.training.report import evaluate_run
    from quadjax.training.run import format_breakdown

    exit_cleanly_on_sigterm()
    use_fast_cpu_compile()  # before JAX starts its backend
    run = Path(args.out or f"runs/demo-{time.strftime('%Y%m%d-%H%M%S')}")
    if run.exists():
        raise SystemExit(f"error: run folder {run} already exists; pass another --out")
    from quadjax.training.evaluation import check_episodes

    try:
        cfg = load_config(args.config or DEMO_CONFIG, args.overrides)
        episodes = check_episodes(cfg.eval.episodes if args.episodes is None else args.episodes)
    except (ValueError, FileNotFoundError) as e:  # before anything trains
        raise SystemExit(f"error: {e}") from None
    run.mkdir(parents=True)
    steps = (cfg.apg if cfg.trainer == "apg" else cfg.ppo).num_timesteps
    print(f"training {cfg.task} with {TRAINER_NAMES[cfg.trainer]}: {steps:,} env steps")
    summary = trainer(cfg.trainer)(cfg, run / "train", show_progress=not args.quiet)
    print(f"trained in {summary['wall_s']:.1f} s (compilation included)")
    print(f"  {format_breakdown(summary['time_s'])}")
    print(f"evaluating the policy and the geometric controller on {episodes} episodes ...")
    t_eval = time.time()
    report = evaluate_run(run / "train", episodes=episodes, json_path=run / "report.json")
    print(f"evaluated in {time.time() - t_eval:.1f} s (plots and animation included)")

    err = get_task(cfg.task).error_metric
    print()
    rows = (("policy", report), ("geometric", report["baseline"]))
    print(comparison_table(err, rows))
    print(f"\nreport:     {run / 'report.json'}")
    print(f"plots:      {report['plots'][0]}\n            {report['plots'][1]}")
    print(f"animation:  {report['gif']}")
    print(f"checkpoint: {summary['checkpoint']}")
    print(f"TensorBoard: tensorboard --logdir {run / 'train' / 'tb'}")
    return 0


def comparison_table(err: str, rows) -> str:
    """Report rows side by side: success, crash, the headline error (and more for hold tasks).

    For hold tasks also the error's median and the share of episodes held within 1 cm and
    2 cm over the last second.

    ``rows``: ``(name, summary)`` pairs (:func:`~quadjax.training.evaluation.summarize`).
    """

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    hold = err == "final_pos_error_m"
    head = f"{'':12}{'success':>9}{'crash':>8}{err:>20}"
    if hold:
        head += f"{'median (m)':>12}{'<1cm':>7}{'<2cm':>7}"
    lines = [head]
    for name, r in rows:
        line = f"{name:12}{r['success_rate']:>9.3f}{r['crash_rate']:>8.3f}{fmt(r[err], '.4f'):>20}"
        if hold:
            line += f"{fmt(r['final_pos_error_median_m'], '.4f'):>12}"
            line += f"{r['within_1cm_rate']:>7.3f}{r['within_2cm_rate']:>7.3f}"
        lines.append(line)
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
