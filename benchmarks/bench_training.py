"""Success rate vs wall-clock of a training run, from start (compilation included).

    python benchmarks/bench_training.py configs/train/hover_brax.yaml [--episodes 1000]
        [--set KEY=VALUE ...] [--out RUN_DIR]

Trains with the config (into a fresh temporary run folder unless --out), then flies every
checkpoint and the geometric baseline on the same evaluation episodes and prints one row
per checkpoint: env steps, wall-clock seconds since the start of training, success
rate, crash rate and final position error (hover) or RMSE (track).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _fmt(v):
    return "-" if v is None else f"{v:.4f}"


SCRIPTS = {"brax": "ppo_brax.py", "sb3": "ppo_sb3.py", "apg": "apg.py"}
"""The pinned training command line of each trainer (``train/<script>``)."""


def run_training(config, trainer, out, seed: int, cache, overrides=()) -> float:
    """Train a config in a fresh process through its pinned command line.

    ``cache`` is the ``QUADJAX_COMPILE_CACHE`` value (a folder, or ``"off"``). Returns
    the process wall-clock, s.
    """
    env = {**os.environ, "QUADJAX_COMPILE_CACHE": str(cache)}
    cmd = [sys.executable, str(ROOT / "train" / SCRIPTS[trainer]), "--config", config]
    cmd += ["--out", str(out), "--seed", str(seed), "--quiet"]
    cmd += [f"--set={o}" for o in overrides]
    t = time.time()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.time() - t


def checkpoint_rows(out, task, episodes, seed=12345, newest_only=False):
    """Every checkpoint of a run (or its newest) and the geometric baseline, same episodes.

    Returns ``(rows, baseline)``: per checkpoint ``step``, ``wall_s`` (since the run
    started) and the :func:`~quadjax.training.evaluation.summarize` figures.
    """
    from quadjax.training import load_policy
    from quadjax.training.evaluation import baseline_action, evaluate, summarize

    rows, env = [], None
    ckpts = sorted((Path(out) / "checkpoints").iterdir())
    for ckpt in ckpts[-1:] if newest_only else ckpts:
        policy = load_policy(ckpt)
        env = env or policy.make_env()
        s = summarize(evaluate(env, lambda o, st, f=policy: f(o), episodes, seed), task)
        rows.append({"step": policy.step, "wall_s": round(policy.meta["wall_s"], 1), **s})
    base = summarize(evaluate(env, baseline_action(env), episodes, seed), task)
    return rows, base


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out")
    ap.add_argument("--json", help="also write the rows as JSON here")
    ap.add_argument("--run", help="evaluate this finished run instead of training")
    args = ap.parse_args()

    from quadjax.training.config import load_config

    cfg = load_config(args.config, args.overrides)
    if args.run:
        out = Path(args.run)
    else:
        out = Path(args.out or tempfile.mkdtemp(prefix="quadjax-bench-")) / "run"
        t0 = time.time()
        from quadjax.training import trainer

        summary = trainer(cfg.trainer)(cfg, out, show_progress=False)
        print(f"trained {summary['steps']} steps in {time.time() - t0:.1f} s -> {out}")

    key = "final_pos_error_m" if cfg.task == "hover" else "rmse_m"
    rows, base = checkpoint_rows(out, cfg.task, args.episodes)
    print(f"{'steps':>10} {'wall_s':>7} {'success':>8} {'crash':>6} {key:>18}")
    for r in rows:
        v = r[key]
        print(
            f"{r['step']:>10} {r['wall_s']:>7.1f} {r['success_rate']:>8.3f} "
            f"{r['crash_rate']:>6.3f} {_fmt(v):>18}"
        )
    v = base[key]
    print(
        f"{'geometric':>10} {'-':>7} {base['success_rate']:>8.3f} {base['crash_rate']:>6.3f} "
        f"{_fmt(v):>18}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "baseline": base}, indent=1))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    sys.exit(main())
