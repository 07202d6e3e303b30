"""Action modes compared: rotor speeds vs thrust and torque vs CTBR, on success, RMSE,
time to train and robustness to latency (hover or tracking).

    python benchmarks/bench_action_modes.py --runs RUN [RUN ...] [--episodes 1000]
        [--latencies 0.01 0.02 0.03]

Each run folder is a policy trained with one of ``configs/train/hover_rotors_brax.yaml``,
``hover_brax.yaml`` (thrust + torque) or ``hover_ctbr_brax.yaml`` (the same recipe and
budget; only the action mode differs), or their tracking twins ``track_rotors_brax``,
``track_brax`` and ``track_ctbr_brax``, on any seed. Per run: the task's success and
position RMSE (mean over the episodes that did not crash) on the config's evaluation
episodes, the training's wall time (``train_summary.json``, from the process start), and
the success when every action acts 10, 20, 30 ms late (a latency the policy never saw in
training). Then a Markdown table: mean and range over the seeds of each mode.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", nargs="+", required=True)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--latencies", type=float, nargs="+", default=[0.01, 0.02, 0.03])
    args = ap.parse_args()

    from quadjax.training import load_policy
    from quadjax.training.evaluation import evaluate, summarize

    by_mode = defaultdict(list)
    for run in args.runs:
        policy = load_policy(run)
        options = policy.meta["config"]["env"].get("options", {})
        mode = options.get("action_mode", "rotors")
        summary = json.loads((Path(run) / "train_summary.json").read_text())
        row = {"seed": policy.meta["config"]["seed"], "time_s": summary["time_s"]["total_s"]}
        for latency in [0.0, *args.latencies]:
            opts = {**options}
            if latency:
                opts["actuator"] = {"latency": [latency, latency]}
            env = policy.make_env(options=opts)
            out = evaluate(env, lambda obs, s, p=policy: p(obs), args.episodes, args.seed)
            row[latency] = float(out["success"].mean())
            if not latency:
                rmse = summarize(out, policy.task)["rmse_m"]  # quadjax-evaluate's figure
                row["rmse_cm"] = np.nan if rmse is None else 100 * rmse
        by_mode[mode].append(row)
        lat = "  ".join(f"{1000 * k:g} ms {row[k]:.3f}" for k in args.latencies)
        print(
            f"{mode:<14} seed {row['seed']}  success {row[0.0]:.3f}  rmse {row['rmse_cm']:.2f} cm"
            f"  train {row['time_s']:.1f} s  latency: {lat}",
            flush=True,
        )

    def cell(rows, key, fmt):
        v = np.array([r[key] for r in rows], dtype=float)
        return f"{fmt(v.mean())} ({fmt(v.min())}-{fmt(v.max())})"

    heads = ["success", "RMSE, cm", "train, s"] + [
        f"success, {1000 * k:g} ms" for k in args.latencies
    ]
    print(f"\n| action mode (seeds) | {' | '.join(heads)} |")
    print(f"|---|{'---|' * len(heads)}")
    for mode, rows in by_mode.items():
        seeds = ",".join(str(r["seed"]) for r in rows)
        cells = [
            cell(rows, 0.0, "{:.3f}".format),
            cell(rows, "rmse_cm", "{:.2f}".format),
            cell(rows, "time_s", "{:.0f}".format),
        ] + [cell(rows, k, "{:.3f}".format) for k in args.latencies]
        print(f"| {mode} ({seeds}) | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
