"""Environment throughput: env-steps per second, next to the raw simulator, same run.

- Brax env (hover task, default 2 RK4 sub-steps per control step, random actions): a
  jitted ``lax.scan`` over ``jax.vmap(env.step)`` for N = 1k / 16k / 64k, next to the raw
  simulator doing the same physics (``rollout(..., trajectory=False)`` of 2 x T steps).
- Gymnasium ``VectorEnv`` and stable-baselines3 ``VecEnv`` through their Python APIs at
  N = 4k (one jitted call and one device round trip per step), next to the same Brax-env
  figure at that size.

Usage: ``python benchmarks/bench_envs.py [--sizes 1024 16384 65536] [--steps 100]``
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import quadjax as qj


def timed(fn, repeats=3):
    """Best wall-clock of ``repeats`` calls after one warm-up call."""
    jax.block_until_ready(fn())
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def brax_rate(env, n, steps):
    """Env-steps/s of a jitted scan of the vmapped Brax env step with random actions."""
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (n, env.action_size), minval=-0.3, maxval=0.3)
            return jax.vmap(env.step)(s, a), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0].obs

    return n * steps / timed(lambda: run(state, jax.random.PRNGKey(1)))


def raw_rate(params, n, steps, substeps):
    """Control-steps/s of the bare simulator doing the same physics (no task logic)."""
    x0 = jnp.broadcast_to(qj.hover_state(params), (n, 13))
    us = jnp.broadcast_to(qj.hover_omega(params), (steps * substeps, n, 4))
    f = jax.jit(lambda x, u: qj.rollout(x, u, params, 0.01 / substeps, trajectory=False))
    return n * steps / timed(lambda: f(x0, us))


def python_api_rate(venv_step, reset, n, steps, action_size):
    """Env-steps/s through a vector env's Python step()."""
    reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.3, 0.3, (8, n, action_size)).astype(np.float32)
    for i in range(3):
        venv_step(acts[i % 8])
    t0 = time.perf_counter()
    for i in range(steps):
        venv_step(acts[i % 8])
    return n * steps / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 16384, 65536])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--api-envs", type=int, default=4096)
    ap.add_argument("--api-steps", type=int, default=200)
    args = ap.parse_args()

    import quadjax.envs.brax_env as brax_env
    from quadjax.envs.gym_env import QuadjaxVectorEnv
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    env = brax_env.HoverBraxEnv()
    params = env.quad_env.params
    substeps = env.quad_env.config.plant.substeps
    print(f"jax {jax.__version__}, {os.cpu_count()} CPUs; hover task, crazyflie_x, float32,")
    print(f"{substeps} RK4 sub-steps per control step, {args.steps} steps per scan\n")
    print("env-steps per second (millions), jitted scan")
    print(f"{'envs':>8} | {'brax env':>9} | {'raw sim':>8} | {'env / raw':>9}")
    for n in args.sizes:
        b = brax_rate(env, n, args.steps) / 1e6
        r = raw_rate(params, n, args.steps, substeps) / 1e6
        print(f"{n:>8} | {b:>9.2f} | {r:>8.2f} | {b / r:>8.2f}x")

    n = args.api_envs
    gym_env = QuadjaxVectorEnv("hover", num_envs=n)
    sb3_env = QuadjaxVecEnv("hover", num_envs=n)
    g = python_api_rate(gym_env.step, lambda: gym_env.reset(seed=0), n, args.api_steps, 4)
    s = python_api_rate(sb3_env.step, sb3_env.reset, n, args.api_steps, 4)
    b = brax_rate(env, n, args.steps)
    print(f"\nPython API at {n} envs (env-steps per second, millions)")
    print(f"{'gymnasium VectorEnv':>22} | {g / 1e6:>6.2f} | {g / b:.2f}x of the Brax-env scan")
    print(f"{'SB3 VecEnv':>22} | {s / 1e6:>6.2f} | {s / b:.2f}x of the Brax-env scan")
    print(f"{'Brax env (scan)':>22} | {b / 1e6:>6.2f} |")


if __name__ == "__main__":
    main()
