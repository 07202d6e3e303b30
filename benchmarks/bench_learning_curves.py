"""Success (hover) or RMSE (track) against wall-clock for every trainer: one figure per task.

    python benchmarks/bench_learning_curves.py hover [--configs hover_brax hover_sb3 hover_apg]
        [--seed 0] [--episodes 500] [--points 5] [--runs DIR] [--png PATH] [--set K=V]

Trains each config in a fresh process, one after the other (cold start: the persistent
compilation cache is off), through the pinned command lines (``train/ppo_brax.py``,
``train/ppo_sb3.py``, ``train/apg.py``), then flies every checkpoint and the geometric
controller on the same evaluation episodes (``--points`` checkpoints per run: the
shipped hover_brax writes one, at its end; each extra Brax checkpoint costs about 2 s).
The time axis is seconds since the training
process started (start-up and compilation included). A run already in ``--runs`` (it has
a ``train_summary.json``) is evaluated, not retrained. Prints one row per checkpoint,
writes the PNG and ``curves.json`` beside the runs.
"""

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
LABELS = {"brax": "Brax PPO", "sb3": "SB3 PPO", "apg": "APG (short-horizon actor-critic)"}


POINTS = {
    "brax": "ppo.num_evals={}",
    "sb3": "ppo.num_checkpoints={}",
    "apg": "apg.num_checkpoints={}",
}


def train(name: str, trainer: str, out: Path, seed: int, points: int, overrides=()) -> float:
    """Train one config in a fresh process (cold: no cache); returns its wall-clock, s."""
    from bench_training import run_training

    overrides = list(overrides)
    if points:  # Brax counts its step-0 evaluation among num_evals
        overrides.append(POINTS[trainer].format(points + (trainer == "brax")))
    return run_training(name, trainer, out, seed, "off", overrides)


def x_max(curves) -> float:
    """The latest checkpoint time of all curves, s."""
    return max(r["wall_s"] for c in curves.values() for r in c["rows"])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("task", choices=["hover", "track"])
    ap.add_argument("--configs", nargs="+")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--runs", help="folder of the runs (default: a new temporary one)")
    ap.add_argument("--png")
    ap.add_argument(
        "--set", dest="overrides", action="append", default=[], help="override (every config)"
    )
    ap.add_argument(
        "--points", type=int, default=5, help="checkpoints per run (0: the config's own)"
    )
    args = ap.parse_args()

    from bench_training import checkpoint_rows

    from quadjax.training.config import load_config

    configs = args.configs or [f"{args.task}_{t}" for t in ("brax", "sb3", "apg")]
    runs = Path(args.runs or f"/tmp/quadjax-curves-{time.strftime('%Y%m%d-%H%M%S')}")
    runs.mkdir(parents=True, exist_ok=True)
    key = "success_rate" if args.task == "hover" else "rmse_m"
    curves, baseline = {}, None
    for name in configs:
        cfg = load_config(name, args.overrides)
        out = runs / f"{name}-seed{args.seed}"
        if not (out / "train_summary.json").exists():
            wall = train(name, cfg.trainer, out, args.seed, args.points, args.overrides)
            print(f"{name}: trained in {wall:.1f} s (process wall-clock)", flush=True)
        summary = json.loads((out / "train_summary.json").read_text())
        # From the process start to the run's start (the checkpoints' clock): imports.
        startup = summary["time_s"]["total_s"] - summary["wall_s"]
        rows, baseline = checkpoint_rows(out, args.task, args.episodes)
        for r in rows:
            r["wall_s"] = round(r["wall_s"] + startup, 1)  # since the process started
            print(f"  {name:14} {r['step']:>10} steps {r['wall_s']:>7.1f} s  {key} {r[key]}")
        curves[name] = {"trainer": cfg.trainer, "rows": rows}
    print(f"  geometric controller: {key} {baseline[key]}")
    (runs / "curves.json").write_text(json.dumps({"curves": curves, "baseline": baseline}))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, c in curves.items():
        pts = [(r["wall_s"], r[key]) for r in c["rows"] if r[key] is not None]
        ax.plot(*zip(*pts, strict=True), "o-", label=f"{LABELS[c['trainer']]} ({name})")
    ax.axhline(baseline[key], color="k", ls="--", lw=1, label="geometric controller")
    if key == "success_rate":
        ax.axhline(0.95, color="gray", ls=":", lw=1, label="95 % target")
        ax.set(ylabel="success rate", ylim=(0, 1.02))
    else:
        ax.set(ylabel="RMSE, m", yscale="log")
    ax.set(xlabel="wall-clock since the process started, s (2-core CPU)", xscale="log")
    ticks = [t for t in (10, 20, 50, 100, 200, 500, 1000, 2000, 5000) if t <= 2 * x_max(curves)]
    ax.set_xticks(ticks, [str(t) for t in ticks])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_title(f"{args.task}: seed {args.seed}, {args.episodes} evaluation episodes")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = Path(args.png or ROOT / "docs" / "img" / f"learning_{args.task}.png")
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    print(f"wrote {png} and {runs / 'curves.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
