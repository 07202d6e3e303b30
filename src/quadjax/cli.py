"""Command-line entry points, installed as console scripts (``[project.scripts]``).

=======================  ==========================================================
``quadjax-demo``         train a hover policy through the simulator's gradients, evaluate it
``quadjax-train``        train a config with the trainer it names (``--config hover_apg``)
``quadjax-train-brax``   the same, for a config of Brax PPO only (``hover_brax``)
``quadjax-train-sb3``    the same, for stable-baselines3 PPO only
``quadjax-train-apg``    the same, for gradients through the simulator only (BPTT, SHAC)
``quadjax-evaluate``     evaluate a run against the geometric controller
``quadjax-recover``      train a recovery policy for starts around one observed state
``quadjax-sysid``        simulate flight logs, fit parameters (``python -m quadjax.sysid``)
``quadjax-schema``       write the JSON Schema of every configuration file kind
=======================  ==========================================================

The scripts in the repository's ``train/`` folder call the same functions.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from quadjax.errors import USER_ERRORS, fail

__all__ = [
    "evaluate_main",
    "exit_cleanly_on_sigterm",
    "recover_main",
    "schema_main",
    "train_any_main",
    "TRAINER_NAMES",
    "train_apg_main",
    "train_brax_main",
    "train_main",
    "train_sb3_main",
]


def exit_cleanly_on_sigterm() -> None:
    """Turn SIGTERM into ``SystemExit``, so ``finally`` blocks run as on Ctrl-C.

    Temporary compilation caches and partial files are then removed.
    """
    import atexit
    import signal
    import threading

    from quadjax.files import run_abort_cleanups

    def last_resort(code):
        run_abort_cleanups()  # whatever a writer thread left since
        os._exit(code)

    def handler(signum, frame):
        atexit.register(run_abort_cleanups)  # once more at the exit, after every finally
        run_abort_cleanups()  # now: the SystemExit below may land where it is swallowed
        # (JAX's garbage-collection callback ignores exceptions); then exit anyway.
        timer = threading.Timer(ABORT_GRACE_S, last_resort, (128 + signum,))
        timer.daemon = True
        timer.start()
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, handler)


ABORT_GRACE_S = 10.0
"""Seconds the ``finally`` blocks get after SIGTERM before the process exits regardless."""


def _quiet_xla() -> None:
    # XLA's C++ log reports each reload from a compilation cache as an "error" about CPU
    # tuning flags; harmless. TF_CPP_MIN_LOG_LEVEL=0 brings the log back.
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")


TRAINER_NAMES = {
    "brax": "Brax PPO",
    "sb3": "stable-baselines3 PPO",
    "apg": "analytic policy gradients through the simulator (BPTT or SHAC)",
}
"""What each ``trainer`` of a config is, in words (the scripts' help, the demo)."""


def train_main(trainer: str | None = None, argv=None, prog: str | None = None) -> int:
    """``quadjax-train --config C --out RUN_DIR [--resume] [--set K=V ...]``.

    ``--config`` takes a shipped config's name (``hover_brax``) or a YAML path; the
    config's ``trainer`` picks the trainer. With ``trainer`` given (the per-trainer
    aliases ``quadjax-train-brax`` and so on), a config of another trainer is refused.
    """
    what = TRAINER_NAMES[trainer] if trainer else "the trainer its config names"
    parser = argparse.ArgumentParser(
        prog=prog or ("quadjax-train" if trainer is None else f"quadjax-train-{trainer}"),
        description=f"Train a quadjax policy with {what}.",
    )
    parser.add_argument(
        "--config", required=True, help="training config: a name (hover_brax, ...) or a YAML path"
    )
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
    parser.add_argument(
        "--steps", type=int, help="shortcut for --set ppo.num_timesteps=N (apg: apg.num_timesteps)"
    )
    parser.add_argument("--seed", type=int, help="shortcut for --set seed=N")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    from quadjax.training.compilation import use_fast_cpu_compile
    from quadjax.training.config import load_config
    from quadjax.training.run import format_breakdown

    exit_cleanly_on_sigterm()
    use_fast_cpu_compile()  # before JAX starts its backend
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    try:
        cfg = load_config(args.config, overrides)
        if trainer is not None and cfg.trainer != trainer:
            raise ValueError(
                f"{args.config}: trainer is {cfg.trainer!r}; use quadjax-train-{cfg.trainer}"
                " (or quadjax-train, which follows the config)"
            )
        if args.steps is not None:
            section = "apg" if cfg.trainer == "apg" else "ppo"
            overrides.append(f"{section}.num_timesteps={args.steps}")
            cfg = load_config(args.config, overrides)
        from quadjax.training import trainer as trainer_for

        train = trainer_for(cfg.trainer)
        summary = train(cfg, args.out, resume=args.resume, show_progress=not args.quiet)
    except USER_ERRORS as e:
        return fail(e)
    print(json.dumps(summary, indent=1))
    if "time_s" in summary:
        print(format_breakdown(summary["time_s"]))
    if "selected" in summary:
        sel = summary["selected"]
        print(
            f"policy: checkpoint {sel['checkpoint']}, the best {sel['metric']} of "
            f"{len(sel['candidates'])} on {sel['episodes']} episodes (seed {sel['seed']})"
        )
    print(f"run folder: {args.out}  (evaluate: quadjax-evaluate {args.out})")
    return 0


def train_any_main(argv=None) -> int:
    """``quadjax-train``: :func:`train_main`, the trainer named by the config."""
    _quiet_xla()
    return train_main(None, argv)


def schema_main(argv: list[str] | None = None) -> int:
    """``quadjax-schema --out DIR [--force]``: write every JSON Schema file into DIR.

    Files are written atomically; an existing one is replaced only with ``--force``, and a
    symbolic link is never written through.
    """
    from quadjax.files import write_text
    from quadjax.schema_export import json_schemas

    parser = argparse.ArgumentParser(prog="quadjax-schema", description=schema_main.__doc__)
    parser.add_argument("--out", required=True, help="folder to write into")
    parser.add_argument("--force", action="store_true", help="replace existing files")
    args = parser.parse_args(argv)
    out = Path(args.out)
    schemas = {name: json.dumps(s, indent=2) + "\n" for name, s in json_schemas().items()}
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name in schemas:
            target = out / name
            if target.is_symlink():
                raise ValueError(f"{str(target)!r} is a symbolic link; not written through")
            if target.exists() and not args.force:
                raise ValueError(f"{str(target)!r} exists; --force replaces it")
        for name, text in schemas.items():
            write_text(out / name, text)
            print(out / name)
    except OSError as e:
        print(f"error: {e.filename or args.out}: {e.strerror}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def train_brax_main(argv=None) -> int:
    """``quadjax-train-brax``: :func:`train_main` for Brax PPO."""
    _quiet_xla()
    return train_main("brax", argv)


def train_sb3_main(argv=None) -> int:
    """``quadjax-train-sb3``: :func:`train_main` for stable-baselines3 PPO."""
    _quiet_xla()
    return train_main("sb3", argv)


def train_apg_main(argv=None) -> int:
    """``quadjax-train-apg``: :func:`train_main` for analytic policy gradients."""
    _quiet_xla()
    return train_main("apg", argv)


def recover_main(argv=None) -> int:
    """``quadjax-recover --start "px,...,wz" --out RUN [--params PRESET] [--seed N]``."""
    _quiet_xla()
    parser = argparse.ArgumentParser(
        prog="quadjax-recover",
        description="Train a recovery policy (BPTT) for starts around one observed state.",
    )
    parser.add_argument(
        "--start",
        required=True,
        help="the state: px,py,pz,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz (position relative to the "
        "hover target in m, quaternion, body-frame velocity in m/s, body rates in rad/s)",
    )
    parser.add_argument("--out", required=True, help="run folder (new or empty)")
    parser.add_argument("--params", default="crazyflie_x", help="vehicle preset or YAML path")
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("--episodes", type=int, default=1000, help="perturbed starts flown")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    from quadjax.training.compilation import use_fast_cpu_compile
    from quadjax.training.recover import parse_start, train_recovery

    exit_cleanly_on_sigterm()
    use_fast_cpu_compile()  # before JAX starts its backend
    try:
        record = train_recovery(
            parse_start(args.start),
            args.out,
            params=args.params,
            seed=args.seed,
            episodes=args.episodes,
            show_progress=not args.quiet,
        )
    except USER_ERRORS as e:
        return fail(e)
    print(json.dumps(record, indent=1))
    print(
        f"recovered {record['success_rate']:.1%} of {record['episodes']} perturbed starts; "
        f"training {record['train_s']:.2f} s after {record['compile_s']:.1f} s of compilation"
    )
    print(f"run folder: {args.out}  (evaluate: quadjax-evaluate {args.out})")
    return 0


def evaluate_main(argv=None, prog: str | None = None) -> int:
    """Parse arguments, evaluate, print the report; exit status 2 on bad input."""
    parser = argparse.ArgumentParser(
        prog=prog or "quadjax-evaluate",
        description="Evaluate a trained run (either trainer) against the classical baseline.",
    )
    parser.add_argument(
        "run", help="run folder (its selected or newest checkpoint) or a checkpoint folder"
    )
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
    parser.add_argument("--wind", type=float, metavar="SPEED", help="mean wind, m/s")
    parser.add_argument(
        "--turbulence", type=float, default=0.0, metavar="SIGMA", help="Dryden sigma_w, m/s"
    )
    parser.add_argument(
        "--push", type=float, metavar="FRACTION", help="pushes of this fraction of the weight"
    )
    parser.add_argument(
        "--params", help="fly another vehicle (preset or YAML), e.g. crazyflie_x_aero for wind"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--no-gif", action="store_true", help="skip the GIF")
    parser.add_argument("--force", action="store_true", help="replace an existing report")
    args = parser.parse_args(argv)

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
            wind=args.wind,
            turbulence=args.turbulence,
            push=args.push,
            params=args.params,
        )
    except USER_ERRORS as e:
        return fail(e)
    print(json.dumps(report, indent=1))
    return 0
