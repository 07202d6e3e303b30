"""The reverse pass through the RK4 step with and without XLA's CPU fusion emitters.

    python benchmarks/bench_gradient_emitters.py [--drones 4096] [--repeats 20]

Compiles one vmapped RK4 step of the Crazyflie (forward) and its gradient with respect to
state and rotor speeds (reverse), each with XLA's default CPU emitters and with
``xla_cpu_use_fusion_emitters: false`` (the option the APG trainers compile with,
``quadjax.training.apg.CPU_GRADIENT_OPTIONS``), in this one process, and prints compile
time and drone-steps/s side by side with their ratios.
"""

import argparse
import time


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--drones", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    import quadjax as qj
    from quadjax.training.apg import CPU_GRADIENT_OPTIONS

    p = qj.load_params("crazyflie_x")
    n = args.drones
    x = jnp.broadcast_to(qj.hover_state(p), (n, 13)) + 0.01
    u = jnp.broadcast_to(qj.hover_omega(p), (n, 4))

    def forward(x, u):
        return qj.step(x, u, p, 0.005)

    reverse = jax.vmap(
        jax.grad(lambda x, u: jnp.sum(qj.step(x, u, p, 0.005) ** 2), argnums=(0, 1))
    )
    print(f"{n} drones, one RK4 step, {args.repeats} calls each")
    print("| program | emitters | compile | M drone-steps/s |")
    print("|---|---|---:|---:|")
    rates = {}
    for name, fn in (("forward", forward), ("reverse", reverse)):
        for label, opts in (("default", None), ("off", CPU_GRADIENT_OPTIONS)):
            t = time.time()
            compiled = jax.jit(fn).lower(x, u).compile(compiler_options=opts)
            compile_s = time.time() - t
            jax.block_until_ready(compiled(x, u))
            t = time.time()
            for _ in range(args.repeats):
                jax.block_until_ready(compiled(x, u))
            rate = n * args.repeats / (time.time() - t) / 1e6
            rates[name, label] = (compile_s, rate)
            print(f"| {name} | {label} | {compile_s:.2f} s | {rate:.2f} |", flush=True)
    for name in ("forward", "reverse"):
        (c0, r0), (c1, r1) = rates[name, "default"], rates[name, "off"]
        print(f"{name}: emitters off run {r1 / r0:.2f}x as fast, compile in {c1 / c0:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
