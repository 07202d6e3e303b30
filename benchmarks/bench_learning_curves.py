"""Success and precision against wall-clock for every trainer, several seeds: one figure per task.

    python benchmarks/bench_learning_curves.py hover [--configs hover_brax hover_sb3 hover_apg]
        [--seeds 0 1 2] [--episodes 500] [--points 5] [--runs DIR] [--png PATH] [--set K=V]

Hover plots the success rate and the median final position error, tracking the RMSE and
the success rate, every seed's curve in its trainer's colour.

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
LABELS = {"brax": "Brax PPO", "sb3": "SB3 PPO", "apg": "APG (BPTT)"}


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


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def final_table(curves, keys) -> str:
    """A Markdown table of every run's last checkpoint: wall-clock and figures."""
    lines = ["| config | seed | wall-clock | " + " | ".join(keys) + " |"]
    lines.append("|---|---:|---:|" + "---:|" * len(keys))
    for c in curves.values():
        r = c["rows"][-1]
        cells = " | ".join(_fmt(r[k]) for k in keys)
        lines.append(f"| {c['config']} | {c['seed']} | {r['wall_s']:.1f} s | {cells} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("task", choices=["hover", "track"])
    ap.add_argument("--configs", nargs="+")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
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
    keys = ("success_rate", "final_pos_error_median_m" if args.task == "hover" else "rmse_m")
    curves, baseline = {}, None
    for name in configs:
        cfg = load_config(name, args.overrides)
        for seed in args.seeds:
            out = runs / f"{name}-seed{seed}"
            if not (out / "train_summary.json").exists():
                wall = train(name, cfg.trainer, out, seed, args.points, args.overrides)
                print(f"{name} seed {seed}: trained in {wall:.1f} s (process)", flush=True)
            summary = json.loads((out / "train_summary.json").read_text())
            # From the process start to the run's start (the checkpoints' clock): imports.
            startup = summary["time_s"]["total_s"] - summary["wall_s"]
            rows, baseline = checkpoint_rows(out, args.task, args.episodes)
            for r in rows:
                r["wall_s"] = round(r["wall_s"] + startup, 1)  # since the process started
                print(
                    f"  {name:14} seed {seed} {r['step']:>10} steps {r['wall_s']:>7.1f} s  "
                    + "  ".join(f"{k} {_fmt(r[k])}" for k in keys),
                    flush=True,
                )
            curves[f"{name}-seed{seed}"] = {
                "config": name,
                "seed": seed,
                "trainer": cfg.trainer,
                "rows": rows,
            }
    print("  geometric controller: " + "  ".join(f"{k} {_fmt(baseline[k])}" for k in keys))
    (runs / "curves.json").write_text(json.dumps({"curves": curves, "baseline": baseline}))
    print(final_table(curves, keys))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    colours = {}
    for c in curves.values():
        first = c["config"] not in colours
        colour = colours.setdefault(c["config"], f"C{len(colours)}")
        for ax, key in zip(axes, keys, strict=True):
            pts = [(r["wall_s"], r[key]) for r in c["rows"] if r[key] is not None]
            if pts:
                label = f"{LABELS[c['trainer']]} ({c['config']})" if first else None
                ax.plot(*zip(*pts, strict=True), "o-", color=colour, ms=3, lw=1, label=label)
    for ax, key in zip(axes, keys, strict=True):
        ax.axhline(baseline[key], color="k", ls="--", lw=1, label="geometric controller")
        if key == "success_rate":
            ax.axhline(0.95, color="gray", ls=":", lw=1, label="95 % target")
            ax.set(ylabel="success rate", ylim=(0, 1.02))
        else:
            if args.task == "hover":
                ax.axhline(0.01, color="gray", ls=":", lw=1, label="1 cm target")
            ax.set(ylabel=key.replace("_m", ", m").replace("_", " "), yscale="log")
        ax.set(xlabel="wall-clock since the process started, s (2-core CPU)", xscale="log")
        ticks = [t for t in (10, 20, 50, 100, 200, 500, 1000, 2000) if t <= 2 * x_max(curves)]
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    seeds = ", ".join(str(s) for s in args.seeds)
    fig.suptitle(f"{args.task}: seeds {seeds}, {args.episodes} evaluation episodes per checkpoint")
    fig.tight_layout()
    png = Path(args.png or ROOT / "docs" / "img" / f"learning_{args.task}.png")
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    print(f"wrote {png} and {runs / 'curves.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
