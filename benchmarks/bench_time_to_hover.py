"""Time to a hover policy: cold and warm starts of the shipped configs, several seeds.

    python benchmarks/bench_time_to_hover.py [--seeds 0 1 2] [--configs hover_brax hover_apg]
        [--episodes 1000] [--warm [CONFIG ...]] [--out DIR] [--set KEY=VALUE ...]

For each config and seed: one cold start (a fresh process and an empty compilation
cache) through the pinned command line, ``python train/ppo_brax.py --config C --out RUN``
(``train/apg.py`` for APG configs), then, for the ``--warm`` configs (default: the
first), the same again with the cache that run filled (warm start). Prints the process
wall-clock, the run's time breakdown (``train_summary.json``: start-up, env compile,
train compile, training, evaluation), the final policy's success over ``--episodes``
evaluation episodes (the existing criterion; the geometric controller's on the same
episodes beside it) with its median final position error and the share of episodes held
within 1 cm over the last second, the ratio of the configs' mean cold-start times to the first
config's, and a NumPy reference timing at the start and the end of the run (machines of
this kind differ by ~1.5x).
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="+", default=["hover_brax", "hover_apg"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument(
        "--warm", nargs="*", help="configs to warm-start too (default: the first config)"
    )
    ap.add_argument("--out", help="folder for the runs (default: a temporary one)")
    ap.add_argument(
        "--set", dest="overrides", action="append", default=[], help="a config override"
    )
    args = ap.parse_args()

    from bench_apg_gradients import numpy_reference
    from bench_training import checkpoint_rows, run_training

    from quadjax.training.config import load_config

    root = Path(args.out or tempfile.mkdtemp(prefix="quadjax-hover-time-"))
    results = []
    ref0 = numpy_reference()
    print(f"NumPy reference at the start: {ref0:.2f} s", flush=True)
    for config in args.configs:
        cfg = load_config(config, args.overrides)
        for seed in args.seeds:
            cache = root / f"cache-{config}-{seed}"  # empty: a cold start
            row = {"config": config, "seed": seed}
            out = root / f"{config}-seed{seed}-cold"
            row["cold_s"] = run_training(config, cfg.trainer, out, seed, cache, args.overrides)
            row["time_s"] = json.loads((out / "train_summary.json").read_text())["time_s"]
            (mine,), base = checkpoint_rows(out, cfg.task, args.episodes, newest_only=True)
            row.update(success=mine["success_rate"], crash=mine["crash_rate"])
            row["median_m"] = mine["final_pos_error_median_m"]
            row["within_1cm"] = mine["within_1cm_rate"]
            row["geometric_success"] = base["success_rate"]
            if config in (args.configs[:1] if args.warm is None else args.warm):
                warm = root / f"{config}-seed{seed}-warm"
                row["warm_s"] = run_training(
                    config, cfg.trainer, warm, seed, cache, args.overrides
                )
                row["warm_time_s"] = json.loads((warm / "train_summary.json").read_text())[
                    "time_s"
                ]
            results.append(row)
            t = row["time_s"]
            print(
                f"{config:12} seed {seed}: cold {row['cold_s']:6.1f} s "
                f"(start-up {t['startup_s']:.1f}, env compile {t['env_compile_s']:.1f}, "
                f"train compile {t['train_compile_s']:.1f}, training {t['train_s']:.1f}, "
                f"evaluation {t['eval_s']:.1f})"
                + (f", warm {row['warm_s']:6.1f} s" if "warm_s" in row else "")
                + f"; success {row['success']:.3f} (crash {row['crash']:.3f}, median final "
                f"error {_cm(row['median_m'])}, within 1 cm {row['within_1cm']:.3f}; geometric "
                f"{row['geometric_success']:.3f})",
                flush=True,
            )
    print(f"NumPy reference at the end: {numpy_reference():.2f} s")
    first = [r["cold_s"] for r in results if r["config"] == args.configs[0]]
    for config in args.configs:
        rows = [r for r in results if r["config"] == config]
        cold = sum(r["cold_s"] for r in rows) / len(rows)
        ok = sum(r["success"] >= 0.95 for r in rows)
        print(
            f"{config:12} mean cold start {cold:6.1f} s, {ok}/{len(rows)} seeds >= 95 %, "
            f"time ratio to {args.configs[0]}: {cold / (sum(first) / len(first)):.2f}"
        )
    (root / "time_to_hover.json").write_text(json.dumps(results, indent=1))
    print(f"runs and time_to_hover.json in {root}")
    return 0


def _cm(metres) -> str:
    return "-" if metres is None else f"{metres * 100:.2f} cm"


if __name__ == "__main__":
    sys.exit(main())
