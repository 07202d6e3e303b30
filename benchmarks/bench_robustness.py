"""Success of a trained hover policy on fixed off-nominal vehicles, beside the baseline.

    python benchmarks/bench_robustness.py RUN_DIR [--episodes 500] [--factor 0.2]
        [--json ROWS.json] [--mpc N]

Flies the run's newest checkpoint (or the checkpoint folder given) and the geometric
controller on the same episodes, for the run's own training randomisation, the nominal
vehicle, mass and k_thrust each off by ±factor, and the four corners with both off at
once. The policy and the geometric controller assume the nominal vehicle, as a flight
controller would; a second geometric controller that is told the true physics shows how
hard each vehicle is. One row per case: the policy's success rate, crash rate and final
position error, the geometric controller's success, the told one's success and crashes.
The domain randomisation criterion is >= 90 % success on each vehicle.

With ``--mpc N``, the policy's worst vehicle is also flown by model-predictive control
told the true physics (iLQR, 50 Hz, 0.5 s horizon, 5 iterations per step, rotor limits)
on N starts drawn with the same seed, and the policy on those N: what a near-optimal
controller reaches there, i.e. whether that vehicle's bar is physically reachable.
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


def mpc_told_physics(env, episodes: int, seed: int, iters: int = 5) -> dict:
    """Success and crash rate of MPC that knows the vehicle, on ``evaluate``'s starts.

    ``env`` must fly one fixed vehicle (``fixed_physics``); the starts are the ones
    ``evaluate(env, ..., episodes, seed)`` draws. Same criteria as the env: a crash is a
    position-error component over ``max_pos_error``; success, the last second within
    5 cm and 0.1 m/s (sampled at the planner's 50 Hz).
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    from quadjax.controllers import make_mpc, reference_states
    from quadjax.training.evaluation import HOVER_SUCCESS, evaluation_starts

    states = evaluation_starts(env, episodes, seed)
    true = jax.tree.map(lambda a: a[0], states.params)  # one fixed vehicle
    H, dt = 25, 0.02
    steps = int(round(env.config.episode_seconds / dt))
    target = states.ref[0]
    ref = reference_states(jnp.broadcast_to(target, (steps + H + 1, 3)), params=true)
    run = jax.jit(jax.vmap(make_mpc(true, H, dt, steps, iters=iters, plant=true), (0, None)))
    res = run(states.x, ref)
    err = np.asarray(res.xs[:, :, 0:3] - target)
    speed = np.linalg.norm(np.asarray(res.xs[:, :, 7:10]), axis=-1)
    crashed = np.any(np.abs(err) > env.config.max_pos_error, axis=(1, 2))
    w = int(round(HOVER_SUCCESS["window_s"] / dt))
    ok = (np.linalg.norm(err[:, -w:], axis=-1).max(1) < HOVER_SUCCESS["pos_error_m"]) & (
        speed[:, -w:].max(1) < HOVER_SUCCESS["speed_m_s"]
    )
    return {"success_rate": float(np.mean(ok & ~crashed)), "crash_rate": float(crashed.mean())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run", help="run folder (newest checkpoint) or checkpoint folder")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--factor", type=float, default=0.2, help="relative offset (0.2 = ±20 %%)")
    ap.add_argument("--seed", type=int, help="episode seed (default: config eval.seed)")
    ap.add_argument("--json", help="also write the rows as JSON here")
    ap.add_argument("--mpc", type=int, default=0, metavar="N", help="MPC on N episodes")
    args = ap.parse_args()
    if not 0 < args.factor < 1:
        ap.error(f"--factor: expected a number in (0, 1), got {args.factor}")
    if args.mpc < 0:
        ap.error(f"--mpc: expected an episode count >= 0, got {args.mpc}")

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
    if args.mpc:
        t0 = time.time()
        env = policy.make_env(randomization=fixed_physics(worst["perturbation"]))
        mpc = mpc_told_physics(env, args.mpc, seed)
        same = summarize(evaluate(env, lambda o, s: policy(o), args.mpc, seed), "hover")
        worst["mpc_true_physics"] = {**mpc, "episodes": args.mpc}
        print(
            f"{worst['vehicle']}, {args.mpc} episodes: MPC told the true physics "
            f"success {mpc['success_rate']:.3f} crash {mpc['crash_rate']:.3f}; policy "
            f"{same['success_rate']:.3f} / {same['crash_rate']:.3f} ({time.time() - t0:.0f} s)"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
