"""XLA CPU compile time of test-sized programs under several ``XLA_FLAGS`` settings.

``make test`` is compile-bound: its programs are tiny and mostly compiled, not run. This
compiles the same three programs (a gradient through a 5-step ``lax.scan`` of
``quadjax.step``; a vmapped 8-step hover-env rollout over 8 keys; its gradient) in a fresh
Python per setting (XLA reads its flags at start-up), and prints the compile and first-run
times, the settings interleaved ``--repeats`` times. The first setting is the baseline;
the ratio column is against it.

Usage: ``python benchmarks/bench_compile_flags.py [--repeats 2]
[--flags "" "--xla_cpu_use_fusion_emitters=false" ...]`` (each setting is added to
``--xla_backend_optimization_level=0``, the suite's level).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

CHILD = r"""
import time, jax, jax.numpy as jnp, quadjax as qj
from quadjax.envs.gymnax_env import QuadjaxGymnaxEnv
p = qj.load_params("crazyflie_x"); x = qj.hover_state(p); u = qj.hover_omega(p)
def loss(k):
    pk = p.replace(k_thrust=k)
    def body(x, _):
        x = qj.step(x, u, pk, 0.01)
        return x, x[2]
    return jax.lax.scan(body, x, None, length=5)[1].sum()
env = QuadjaxGymnaxEnv("hover"); params = env.default_params
def roll(key):
    _, s = env.reset(key, params)
    def body(s, k):
        _, s, r, *_ = env.step(k, s, jnp.zeros(4), params)
        return s, r
    return jax.lax.scan(body, s, jax.random.split(key, 8))[1].sum()
progs = [(jax.grad(loss), (p.k_thrust,)),
         (jax.vmap(roll), (jax.random.split(jax.random.PRNGKey(0), 8),)),
         (jax.grad(lambda a: roll(jax.random.PRNGKey(0)) + a), (1.0,))]
tc = tr = 0.0
for f, args in progs:
    lowered = jax.jit(f).lower(*args)
    t = time.perf_counter(); c = lowered.compile(); tc += time.perf_counter() - t
    t = time.perf_counter(); jax.block_until_ready(c(*args)); tr += time.perf_counter() - t
print(f"RESULT {tc:.3f} {tr:.4f}")
"""


def _measure(flags: str) -> tuple[float, float]:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_backend_optimization_level=0 {flags}".strip()
    env["JAX_ENABLE_COMPILATION_CACHE"] = "false"  # every compile is a real one
    env["TF_CPP_MIN_LOG_LEVEL"] = "3"
    out = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True
    ).stdout
    line = next(x for x in out.splitlines() if x.startswith("RESULT"))
    compile_s, run_s = (float(v) for v in line.split()[1:])
    return compile_s, run_s


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--flags", nargs="+", default=["", "--xla_cpu_use_fusion_emitters=false"])
    args = ap.parse_args()
    times: dict[str, list[tuple[float, float]]] = {f: [] for f in args.flags}
    for _ in range(args.repeats):
        for flags in args.flags:  # interleaved: load on a shared machine hits both alike
            times[flags].append(_measure(flags))
    base = min(c for c, _ in times[args.flags[0]])
    print(f"{'XLA_FLAGS (+ level 0)':45s} {'compile, s':>11s} {'run, s':>8s} {'ratio':>6s}")
    for flags, ts in times.items():
        c = min(t[0] for t in ts)
        r = min(t[1] for t in ts)
        print(f"{flags or '(level 0 only)':45s} {c:11.2f} {r:8.3f} {c / base:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
