"""Shared command-line plumbing of the training scripts (not a public module)."""

from __future__ import annotations

import argparse
import json
import sys


def train_main(trainer: str, argv=None) -> int:
    """``python train/ppo_<trainer>.py --config C --out RUN_DIR [--resume] [--set K=V ...]``."""
    parser = argparse.ArgumentParser(
        prog=f"train/ppo_{trainer}.py",
        description=f"Train a quadjax policy with {'Brax' if trainer == 'brax' else 'SB3'} PPO.",
    )
    parser.add_argument("--config", required=True, help="training config YAML (configs/train/)")
    parser.add_argument("--out", required=True, help="run folder: new or empty, or --resume")
    parser.add_argument("--resume", action="store_true", help="continue RUN_DIR's checkpoint")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config entry, e.g. --set ppo.num_timesteps=2000000 (repeatable)",
    )
    parser.add_argument("--steps", type=int, help="shortcut for --set ppo.num_timesteps=N")
    parser.add_argument("--seed", type=int, help="shortcut for --set seed=N")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    from quadjax.training.checkpoint import CheckpointError
    from quadjax.training.config import load_config

    overrides = list(args.overrides)
    if args.steps is not None:
        overrides.append(f"ppo.num_timesteps={args.steps}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    try:
        cfg = load_config(args.config, overrides)
        if cfg["trainer"] != trainer:
            raise ValueError(
                f"{args.config}: trainer is {cfg['trainer']!r}; use train/ppo_{cfg['trainer']}.py"
            )
        if trainer == "brax":
            from quadjax.training.brax_ppo import train_brax as train
        else:
            from quadjax.training.sb3_ppo import train_sb3 as train
        summary = train(cfg, args.out, resume=args.resume, show_progress=not args.quiet)
    except (ValueError, FileExistsError, FileNotFoundError, CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=1))
    print(f"run folder: {args.out}  (evaluate: python train/evaluate.py {args.out})")
    return 0
