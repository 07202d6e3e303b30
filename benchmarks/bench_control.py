"""iLQR and MPC speed on this machine (single core-ish CPU work; JAX uses what it gets).

    python benchmarks/bench_control.py [--batch 1000] [--track-episodes 500] [--policy RUN]

Prints, for the Crazyflie (X), a 2 s horizon at 50 Hz (100 knots):
- one iLQR solve from a 0.5 m offset: cold (compilation included) and warm (compiled),
  iterations to convergence;
- a warm-started re-solve (the previous plan shifted by one knot, 1 and 3 iterations):
  the work of one MPC step, and the closed-loop MPC rate it allows;
- a closed-loop MPC run (``mpc``): achieved control rate;
- ``--track-episodes`` tracking-env evaluation episodes flown by MPC, the geometric
  controller and (``--policy``) a learned policy;
- ``--batch`` different initial states solved at once (``jax.vmap`` of the solver), vs
  the same number of single solves one after another (extrapolated from the warm time).
"""

import argparse
import time

import jax
import jax.numpy as jnp

import quadjax as qj
from quadjax.controllers import make_mpc, make_solver, reference_states
from quadjax.controllers.rotor_limits import rotor_limits, unsquash
from quadjax.tasks.track import figure_eight, reference


def timed(fn, *args):
    t = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t


def track_episodes(episodes, policy_run=None, seed=12345):
    """MPC, the geometric controller and (optionally) a learned policy on the SAME
    evaluation episodes of the tracking env (default figure-eight, default initial
    distribution, 5 s). MPC runs at 50 Hz (0.5 s horizon, 2 iterations per step), the
    others at the env's 100 Hz. RMSE after the first second, over non-crashed episodes."""
    from quadjax.controllers import make_mpc
    from quadjax.envs.core import QuadEnv
    from quadjax.training.evaluation import (
        baseline_action,
        evaluate,
        evaluation_starts,
        summarize,
    )

    policy = None
    if policy_run:
        from quadjax.training import load_policy

        policy = load_policy(policy_run, task="track")
        env = policy.make_env()
    else:
        env = QuadEnv("track")
    p = env.params
    states = evaluation_starts(env, episodes, seed)
    H, dt = 25, 0.02
    steps = int(round(env.config.episode_seconds / dt))
    ts = jnp.arange(steps + H + 1) * dt

    def refs(s):
        pos, vel, _ = jax.vmap(lambda t: reference(s.ref, t))(ts)
        return reference_states(pos, vel)

    x_ref = jax.vmap(refs)(states)
    run = jax.jit(jax.vmap(make_mpc(p, H, dt, steps, iters=2)))
    res, t = timed(run, states.x, x_ref)
    err = jnp.linalg.norm(res.xs[:, :, 0:3] - x_ref[:, : steps + 1, 0:3], axis=-1)
    crashed = jnp.any(err > env.config.max_pos_error, axis=1)
    rmse = jnp.sqrt(jnp.mean(err[:, int(round(1.0 / dt)) :] ** 2, axis=1))
    mpc_rmse = float(jnp.mean(rmse[~crashed])) if bool(jnp.any(~crashed)) else float("nan")
    print(f"tracking env, default figure-eight, {episodes} evaluation episodes (seed {seed}):")
    print(
        f"  MPC        rmse {mpc_rmse:.4f} m  crash {float(jnp.mean(crashed)):.3f}  "
        f"({t:.1f} s for all, compile included)"
    )
    geo = summarize(evaluate(env, baseline_action(env), episodes, seed), "track")
    print(f"  geometric  rmse {geo['rmse_m']:.4f} m  crash {geo['crash_rate']:.3f}")
    if policy is not None:
        lrn = summarize(evaluate(env, lambda o, s: policy(o), episodes, seed), "track")
        print(f"  PPO policy rmse {lrn['rmse_m']:.4f} m  crash {lrn['crash_rate']:.3f}")


def batched(p, H, dt, n, x_ref, w_hover):
    """n different initial states solved at once (vmap) vs one after another."""
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    offs = jax.vmap(lambda k: jax.random.uniform(k, (3,), minval=-0.5, maxval=0.5))(keys)
    X0 = jax.vmap(lambda o: qj.hover_state(p).at[0:3].set(o))(offs)
    batch = jax.jit(jax.vmap(make_solver(p, H, dt, iters=20), in_axes=(0, None, None)))
    rb, cold_b = timed(batch, X0, x_ref, w_hover)
    rb, warm_b = timed(batch, X0, x_ref, w_hover)
    solve20 = make_solver(p, H, dt, iters=20)
    timed(solve20, X0[0], x_ref, w_hover)
    _, one = timed(solve20, X0[0], x_ref, w_hover)
    ok = float(jnp.mean(jnp.linalg.norm(rb.xs[:, -1, 0:3], axis=-1) < 0.02))
    print(
        f"batched: {n} initial states x 20 iterations: {warm_b:.2f} s "
        f"({n / warm_b:.0f} solves/s; cold {cold_b:.1f} s); one at a time: "
        f"{one * n:.1f} s ({1 / one:.0f} solves/s) -> batched {one * n / warm_b:.1f}x; "
        f"{ok:.3f} end within 2 cm"
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--track-episodes", type=int, default=500)
    ap.add_argument("--policy", help="a tracking run folder: its policy joins the comparison")
    args = ap.parse_args()
    p = qj.load_params("crazyflie_x")
    H, dt = args.horizon, 0.02
    lo, hi = rotor_limits(p, None)
    w_hover = unsquash(jnp.broadcast_to(qj.hover_omega(p), (H, 4)), lo, hi)
    x0 = qj.hover_state(p).at[0:3].set(jnp.array([0.5, -0.3, 0.2]))
    x_ref = jnp.broadcast_to(qj.hover_state(p), (H + 1, 13))

    solve = make_solver(p, H, dt, iters=100)
    r, cold = timed(solve, x0, x_ref, w_hover)
    r, warm = timed(solve, x0, x_ref, w_hover)
    print(f"iLQR {H} knots @ {1 / dt:.0f} Hz, crazyflie_x, 0.5 m offset:")
    print(f"  cold (compile + solve) {cold:7.2f} s")
    print(
        f"  warm solve             {warm * 1e3:7.1f} ms  ({int(r.iterations)} iterations, "
        f"converged={bool(r.converged)}, {warm / max(int(r.iterations), 1) * 1e3:.1f} ms/iter)"
    )
    w_shift = jnp.concatenate([r.w[1:], r.w[-1:]])
    x1 = r.xs[1]
    for iters in (1, 3):
        s = make_solver(p, H, dt, iters=iters)
        timed(s, x1, x_ref, w_shift)
        _, t = min((timed(s, x1, x_ref, w_shift) for _ in range(5)), key=lambda o: o[1])
        print(
            f"  warm-started re-solve, {iters} iter: {t * 1e3:6.1f} ms  -> MPC up to "
            f"{1 / t:6.0f} Hz"
        )

    steps = 100
    for Hm in (25, 50, 100):
        ts = jnp.arange(steps + Hm + 1) * dt
        pos, vel, _ = jax.vmap(lambda t: reference(figure_eight(), t))(ts)
        xr = reference_states(pos, vel)
        run = make_mpc(p, Hm, dt, steps, iters=1)  # compiled once, flown twice
        timed(run, xr[0], xr)
        res, t = timed(run, xr[0], xr)
        e = jnp.linalg.norm(res.xs[:, 0:3] - pos[: steps + 1], axis=-1)
        rmse = float(jnp.sqrt(jnp.mean(e**2)))
        print(
            f"closed-loop MPC, {Hm}-knot ({Hm * dt:.1f} s) horizon, 1 iter/step: "
            f"{steps / t:6.0f} steps/s ({t / steps * 1e3:.2f} ms/step), figure-eight RMSE "
            f"{rmse:.4f} m"
        )

    if args.batch:
        batched(p, H, dt, args.batch, x_ref, w_hover)
    if args.track_episodes:
        track_episodes(args.track_episodes, args.policy)


if __name__ == "__main__":
    main()
