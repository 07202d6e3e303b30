"""Recovery from one observed state: training time and recovery rate on several seeds.

    python benchmarks/bench_recover.py [--seeds 0 1 2] [--start "px,...,wz"] [--episodes 1000]

For each seed, trains ``quadjax.training.recover.train_recovery`` for the start (default:
60 degrees of roll, 1.5 m/s sideways, 4 rad/s) in this process, with the compilation cache
off, and prints the training time after compilation, the compilation time and the
recovery rate on ``--episodes`` perturbed starts, beside a NumPy reference timed at the
start and the end of the run (machines of this kind differ by ~1.5x).
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

THROWN = "0.1,-0.1,0,0.8660254,0.5,0,0,0,1.5,0,4,0,0"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--start", default=THROWN)
    ap.add_argument("--episodes", type=int, default=1000)
    args = ap.parse_args()
    os.environ["QUADJAX_COMPILE_CACHE"] = "off"  # every seed compiles: a cold start

    from bench_apg_gradients import numpy_reference

    from quadjax.training.recover import parse_start, train_recovery

    start = parse_start(args.start)
    ref0 = numpy_reference()
    print(f"NumPy reference at the start: {ref0:.2f} s", flush=True)
    root = Path(tempfile.mkdtemp(prefix="quadjax-recover-"))
    print("| seed | training (after compile) | compile | recovered | crash | median final error |")
    print("|---:|---:|---:|---:|---:|---:|")
    for seed in args.seeds:
        r = train_recovery(start, root / f"seed{seed}", seed=seed, episodes=args.episodes)
        med = r["final_pos_error_median_m"]
        print(
            f"| {seed} | {r['train_s']:.2f} s | {r['compile_s']:.1f} s | {r['success_rate']:.3f} "
            f"| {r['crash_rate']:.3f} | {'-' if med is None else f'{med * 100:.2f} cm'} |",
            flush=True,
        )
    print(f"NumPy reference at the end: {numpy_reference():.2f} s (start {ref0:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
