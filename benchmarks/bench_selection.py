"""Checkpoint selection: one compiled evaluation for all candidates against one each.

    python benchmarks/bench_selection.py RUN [--episodes 500] [--seed 2024]

RUN is a run folder with several checkpoints, for example ``hover_robust_brax`` trained
briefly with its stage's checkpoints (the commands: docs/training.md). On a copy of the
folder (the run's own ``selected.json`` is left alone):

- ``select_checkpoint``: every checkpoint of the run, their weights arguments of one
  compiled evaluation (``quadjax.training.evaluation.evaluate_weights``);
- the reference: each checkpoint's own policy through ``evaluate``, a program per
  checkpoint (how selection ran before).

Both fly the same episodes. Prints the seconds of each, their ratio, and whether they
chose the same checkpoint. A NumPy reference (a fixed matrix product) times the machine
at the start.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_apg_gradients import numpy_reference

    from quadjax.training import load_policy
    from quadjax.training.checkpoint import list_checkpoints
    from quadjax.training.evaluation import evaluate, summarize
    from quadjax.training.selection import best_candidate, select_checkpoint

    print(f"NumPy reference: {numpy_reference():.3f} s")
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        shutil.copytree(args.run, run)
        (run / "selected.json").unlink(missing_ok=True)
        t0 = time.perf_counter()
        record = select_checkpoint(run, args.episodes, args.seed)
        shared = time.perf_counter() - t0
        t0 = time.perf_counter()
        rows = []
        for ckpt in list_checkpoints(run):
            policy = load_policy(ckpt)
            result = evaluate(
                policy.make_env(), lambda o, s, p=policy: p(o), args.episodes, args.seed
            )
            rows.append({"step": policy.step, **summarize(result, policy.task)})
        each = time.perf_counter() - t0
    reference = best_candidate(rows, record["metric"])
    n = len(record["candidates"])
    print("| selection | candidates x episodes | seconds | chosen step |")
    print("|---|---|---|---|")
    print(f"| one compiled evaluation | {n} x {args.episodes} | {shared:.1f} | {record['step']} |")
    chosen = reference["step"]
    print(f"| a program per checkpoint | {len(rows)} x {args.episodes} | {each:.1f} | {chosen} |")
    print(f"ratio {each / shared:.1f}x; same choice: {reference['step'] == record['step']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
