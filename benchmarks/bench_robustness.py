"""Success of a trained hover policy on fixed off-nominal vehicles, beside the baseline.

    python benchmarks/bench_robustness.py RUN_DIR [--episodes 500] [--factor 0.2]
        [--json ROWS.json]

Flies the run's newest checkpoint (or the checkpoint folder given) and the geometric
controller on the same episodes, for the run's own training randomisation, the nominal
vehicle, mass and k_thrust each off by ±factor, and the four corners with both off at
once. The policy and the geometric controller assume the nominal vehicle, as a flight
controller would; a second geometric controller that is told the true physics shows how
hard each vehicle is. One row per case: the policy's success rate, crash rate and final
position error, the geometric controller's success, the told one's success and crashes.
The domain randomisation criterion is >= 90 % success on each vehicle.
"""

import argparse
import json
import time


def _fmt(v):
    return "-" if v is None else f"{v:.4f}"  # None: every episode crashed


def cases(f: float):
    """(label, perturbation) for every vehicle of the table; None = training randomisation."""
    hi, lo = 1.0 + f, 1.0 - f
    out = [("training randomisation", None), ("nominal", {})]
    for name in ("mass", "k_thrust"):
        out += [(f"{name} x{v:g}", {name: v}) for v in (hi, lo)]
    for m in (hi, lo):
        out += [(f"mass x{m:g}, k_thrust x{k:g}", {"mass": m, "k_thrust": k}) for k in (lo, hi)]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run", help="run folder (newest checkpoint) or checkpoint folder")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--factor", type=float, default=0.2, help="relative offset (0.2 = ±20 %)")
    ap.add_argument("--seed", type=int, help="episode seed (default: config eval.seed)")
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args()
    if not 0 < args.factor < 1:
        ap.error(f"--factor: expected a number in (0, 1), got {args.factor}")

    from quadjax.training import load_policy
    from quadjax.training.evaluation import baseline_action, evaluate, summarize
    from quadjax.training.report import fixed_physics

    policy = load_policy(args.run)
    if policy.task != "hover":
        ap.error(f"{args.run}: a {policy.task!r} policy; this benchmark flies hover policies")
    seed = policy.meta["config"]["eval"]["seed"] if args.seed is None else args.seed
    print(f"{policy.meta['path']} ({policy.step} steps), {args.episodes} episodes each")
    print(f"{'':<56}| {'nominal':>9} | {'true physics':>15}")
    print(
        f"{'vehicle':<30} {'success':>8} {'crash':>7} {'pos err':>8} | {'geometric':>9} | "
        f"{'success':>7} {'crash':>7}"
    )
    rows = []
    for label, perturb in cases(args.factor):
        t0 = time.time()
        env = policy.make_env(
            **({} if perturb is None else {"randomization": fixed_physics(perturb)})
        )
        learned = summarize(evaluate(env, lambda o, s: policy(o), args.episodes, seed), "hover")
        classic = summarize(evaluate(env, baseline_action(env), args.episodes, seed), "hover")
        oracle = baseline_action(env, knows_physics=True)
        told = summarize(evaluate(env, oracle, args.episodes, seed), "hover")
        rows.append(
            {
                "vehicle": label,
                "perturbation": perturb,
                **learned,
                "baseline": classic,
                "baseline_true_physics": told,
            }
        )
        print(
            f"{label:<30} {learned['success_rate']:8.3f} {learned['crash_rate']:7.3f} "
            f"{_fmt(learned['final_pos_error_m']):>8} | {classic['success_rate']:9.3f} | "
            f"{told['success_rate']:7.3f} {told['crash_rate']:7.3f}   ({time.time() - t0:.0f} s)",
            flush=True,
        )
    worst = min(rows[1:], key=lambda r: r["success_rate"])
    print(f"worst fixed vehicle: {worst['vehicle']}, success {worst['success_rate']:.3f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
