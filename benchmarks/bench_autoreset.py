"""Brax training auto-reset: every start drawn at every step against quadjax's, same episodes.

    python benchmarks/bench_autoreset.py [--num-envs 512] [--steps 20] [--episode-length 200]
        [--repeats 15]

What ``ppo.train`` steps: the hover env (``hover_brax``'s options: thrust + torque
actions, the precision bonus) under a wrapper that draws a fresh start for every drone
at every step and selects the ended drones' (what Brax's ``AutoResetWrapper`` costs when
an env hands it fresh starts) and under ``quadjax.envs.brax_env.wrap_for_training``
(:func:`~quadjax.envs.autoreset.auto_reset`: starts drawn only for the drones whose
episode ended). Each is a jitted ``lax.scan`` of ``--steps`` wrapped steps with an
action from the observation, from states whose episode counters are spread over the
episode (as in training, where about ``num_envs / episode_length`` drones reach the time
limit per step). Prints compile time, median wall-clock per scan, env-steps/s and the
ratio, and checks that both produced the same states. A NumPy reference (a fixed matrix
product) times the machine at the start.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--num-envs", type=int, default=512)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--episode-length", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_apg_gradients import numpy_reference

    print(f"NumPy reference: {numpy_reference():.2f} s")

    from quadjax.envs.autoreset import auto_reset
    from quadjax.envs.brax_env import (
        RESET_KEY,
        AutoResetWrapper,
        HoverBraxEnv,
        restart_counts,
        wrap_for_training,
    )

    class DrawEveryStart(AutoResetWrapper):
        """The baseline: every drone's next start drawn at every step, then selected."""

        def step(self, state, action):
            state = self.env.step(restart_counts(state), action)
            fresh = jax.vmap(self.env.unwrapped.fresh_start)(state.info[RESET_KEY])
            pair = auto_reset(state.done != 0, (state.obs, state.pipeline_state), fresh)
            return state.replace(obs=pair[0], pipeline_state=pair[1])

    env = HoverBraxEnv(w_pos_fine=1.0, action_mode="thrust_torque")
    n, length = args.num_envs, args.episode_length
    ours = wrap_for_training(env, episode_length=length)
    wrappers = {"every start drawn": DrawEveryStart(ours.env), "quadjax AutoResetWrapper": ours}
    runs, states = {}, {}
    for name, wrapped in wrappers.items():
        state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), n))
        # spread the episode counters as in training (not all at the limit together)
        steps = jnp.arange(n, dtype=state.info["steps"].dtype) % length
        state.info["steps"] = steps

        def scan(s, wrapped=wrapped):
            def body(s, _):
                return wrapped.step(s, jnp.tanh(s.obs[:, :4])), None

            return jax.lax.scan(body, s, None, length=args.steps)[0]

        fn = jax.jit(scan)
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(state))
        compile_s = time.perf_counter() - t0
        runs[name] = (fn, state, compile_s, [])
        states[name] = out
    for _ in range(args.repeats):  # interleaved, so the machine's drift hits both
        for fn, state, _, times in runs.values():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(state).obs)
            times.append(time.perf_counter() - t0)
    a, b = states.values()
    same = all(
        np.array_equal(x, y)
        for x, y in zip(
            jax.tree.leaves((a.obs, a.pipeline_state, a.reward, a.done)),
            jax.tree.leaves((b.obs, b.pipeline_state, b.reward, b.done)),
            strict=True,
        )
    )
    print(f"{n} drones, {args.steps}-step scans, {length}-step episodes; same states: {same}")
    rates = {}
    for name, (_, _, compile_s, times) in runs.items():
        median = float(np.median(times))
        rates[name] = n * args.steps / median
        print(
            f"{name:<26} compile {compile_s:5.1f} s   {1e3 * median:7.2f} ms per scan   "
            f"{rates[name] / 1e3:7.0f} k env-steps/s"
        )
    every, only = rates.values()
    print(f"ratio quadjax / every start drawn: {only / every:.2f}x")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
