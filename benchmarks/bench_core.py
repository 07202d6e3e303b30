"""Core simulator throughput: RK4 drone-steps per second, JAX vs vectorised NumPy.

Prints, for batches of 1k / 16k / 128k drones (float32, Crazyflie "x" preset):
- ``rollout``: the structure-of-arrays fast path (one compiled ``lax.scan``, every state
  returned), and ``rollout(..., trajectory=False)`` (final state only),
- ``vmap(step)`` inside a ``lax.scan`` over (N, 13) rows (what users and environments
  write), also returning every state,
- a vectorised NumPy RK4 of the same model (the baseline), and the ratios;
- the hardware reference: a hand-written C RK4 of the same model (``c_rk4.c``: float32,
  blocks of drones kept in the L1 cache for all steps, vectorised, OpenMP over every
  CPU; built here with ``cc``, checked to agree), final state only, and the ratio of
  ``rollout``'s final-only figure to it;
- the cost of each term beyond the seed's model (wind, aerodynamics, products of inertia,
  ground effect, external wrench, all together), as ``rollout`` throughput beside the
  plain model's in the same run (``--terms-size`` drones).

Usage: ``python benchmarks/bench_core.py [--sizes 1024 16384 131072] [--steps 100]
[--terms-size 16384] [--no-c]``
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import quadjax as qj


def numpy_rk4_rollout(x0, us, p, dt):
    """Vectorised NumPy RK4 of the same model (batch-last SoA arrays), float32."""
    m = float(p.mass)
    g = float(p.gravity)
    Ixx, Iyy, Izz = (float(v) for v in p.inertia)
    kt, kd, d, im = float(p.k_thrust), float(p.k_drag), float(p.arm_length), float(p.rotor_inertia)
    ang = np.asarray(p.rotor_angles, dtype=np.float64)
    spin = np.asarray(p.rotor_spins, dtype=np.float64)
    mx = (kt * d * np.sin(ang)).astype(np.float32)[:, None]
    my = (-kt * d * np.cos(ang)).astype(np.float32)[:, None]
    mz = (-spin * kd).astype(np.float32)[:, None]
    si = (spin * im).astype(np.float32)[:, None]
    wlo, whi = float(p.omega_min), float(p.omega_max)

    def f(x, u):
        px, py, pz, q0, q1, q2, q3, vx, vy, vz, wx, wy, wz = x
        u = np.clip(u, wlo, whi)
        sq = u * u
        thrust = kt * sq.sum(0) / m
        tx, ty, tz = (mx * sq).sum(0), (my * sq).sum(0), (mz * sq).sum(0)
        h = (si * u).sum(0)
        r00 = 1 - 2 * (q2 * q2 + q3 * q3)
        r01 = 2 * (q1 * q2 - q0 * q3)
        r02 = 2 * (q0 * q2 + q1 * q3)
        r10 = 2 * (q0 * q3 + q1 * q2)
        r11 = 1 - 2 * (q1 * q1 + q3 * q3)
        r12 = 2 * (q2 * q3 - q0 * q1)
        r20 = 2 * (q1 * q3 - q0 * q2)
        r21 = 2 * (q0 * q1 + q2 * q3)
        r22 = 1 - 2 * (q1 * q1 + q2 * q2)
        return np.stack(
            [
                r00 * vx + r01 * vy + r02 * vz,
                r10 * vx + r11 * vy + r12 * vz,
                r20 * vx + r21 * vy + r22 * vz,
                0.5 * (-q1 * wx - q2 * wy - q3 * wz),
                0.5 * (q0 * wx + q2 * wz - q3 * wy),
                0.5 * (q0 * wy - q1 * wz + q3 * wx),
                0.5 * (q0 * wz + q1 * wy - q2 * wx),
                -(wy * vz - wz * vy) - g * r20,
                -(wz * vx - wx * vz) - g * r21,
                -(wx * vy - wy * vx) - g * r22 + thrust,
                (tx - (Izz - Iyy) * wy * wz - wy * h) / Ixx,
                (ty - (Ixx - Izz) * wz * wx + wx * h) / Iyy,
                (tz - (Iyy - Ixx) * wx * wy) / Izz,
            ]
        ).astype(np.float32)

    x = np.ascontiguousarray(x0.T)
    out = np.empty((us.shape[0],) + x.shape, dtype=np.float32)
    for t in range(us.shape[0]):
        u = np.ascontiguousarray(us[t].T)
        k1 = f(x, u)
        k2 = f(x + 0.5 * dt * k1, u)
        k3 = f(x + 0.5 * dt * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        x[3:7] /= np.sqrt((x[3:7] ** 2).sum(0))
        out[t] = x
    return out.transpose(0, 2, 1)


def c_reference():
    """The hand-written C RK4 (``benchmarks/c_rk4.c``): ``prepare(x0, us, p, dt) -> go``.

    Built here with ``cc -O3 -march=native -ffast-math -fopenmp`` (OpenMP over every
    CPU); None, with the reason printed, when no C compiler builds it.
    """
    import ctypes
    import importlib
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("C reference: no C compiler (cc) found; skipped")
        return None
    out = Path(tempfile.mkdtemp()) / "c_rk4.so"
    src = Path(__file__).with_name("c_rk4.c")
    flags = ["-O3", "-march=native", "-ffast-math", "-fopenmp", "-shared", "-fPIC"]
    build = subprocess.run([cc, *flags, str(src), "-o", str(out), "-lm"], capture_output=True)
    if build.returncode:
        print(f"C reference: {cc} failed: {build.stderr.decode()[:300]}; skipped")
        return None
    lib = ctypes.CDLL(str(out))
    fp = ctypes.POINTER(ctypes.c_float)
    lib.rk4_rollout.argtypes = [fp, fp, fp, ctypes.c_long, ctypes.c_long, ctypes.c_float]
    dyn = importlib.import_module("quadjax.dynamics")

    def prepare(x0, us, p, dt):
        """The C call on inputs laid out once (batch last): ``go() -> final states``."""
        c = dyn.coefficients(p)
        vals = [p.mass, p.gravity, *p.inertia, p.k_thrust, p.omega_min, p.omega_max]
        for row in (c.moment_x, c.moment_y, c.moment_z, c.spin_inertia):
            vals += list(row)
        par = np.asarray([float(v) for v in vals], np.float32)
        x_soa = np.ascontiguousarray(np.asarray(x0, np.float32).T)
        u = np.ascontiguousarray(np.asarray(us, np.float32).transpose(0, 2, 1))
        n, steps = x_soa.shape[1], u.shape[0]

        def go():
            x = x_soa.copy()  # (13 x n floats: the state the call overwrites)
            lib.rk4_rollout(x.ctypes.data_as(fp), u.ctypes.data_as(fp), par.ctypes.data_as(fp),
                            n, steps, float(dt))  # fmt: skip
            return x.T

        return go

    return prepare


def best_time(fn, repeats):
    """Best wall-clock of ``repeats`` calls (after one warm-up/compile call)."""
    jax.block_until_ready(fn())
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 16384, 131072])
    ap.add_argument("--steps", type=int, default=100, help="steps per compiled scan")
    ap.add_argument("--numpy-steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--terms-size", type=int, default=16384, help="drones, 0: skip the table")
    ap.add_argument("--no-c", dest="c", action="store_false", help="skip the C reference")
    args = ap.parse_args()

    p = qj.load_params("crazyflie_x")
    dt = 0.002  # 500 Hz, as in crazyflow's benchmark setting
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}, {os.cpu_count()} CPUs;")
    print(f"RK4, float32, dt = {dt} s, {args.steps} steps per scan, preset crazyflie_x\n")

    rollout = jax.jit(qj.rollout, static_argnames=("method", "trajectory"))
    vstep = jax.vmap(qj.step, in_axes=(0, 0, None, None))

    @jax.jit
    def vmap_scan(x0, us, params):
        def body(x, u):
            x = vstep(x, u, params, dt)
            return x, x

        return jax.lax.scan(body, x0, us)[1]

    c_run = c_reference() if args.c else None
    header = (
        f"{'drones':>8} | {'rollout':>8} | {'final only':>10} | {'vmap(step)':>10} |"
        f" {'numpy':>6} | {'rollout/numpy':>13} | {'vmap/numpy':>10} | {'rollout/vmap':>12}"
        f" | {'C':>6} | {'final/C':>7}"
    )
    print("drone-steps per second (millions)")
    print(header)
    print("-" * len(header))
    rng = np.random.default_rng(0)
    for n in args.sizes:
        x0 = np.tile(np.asarray(qj.hover_state(p)), (n, 1)).astype(np.float32)
        x0[:, 7:13] += rng.normal(0, 0.1, (n, 6)).astype(np.float32)
        hover = np.asarray(qj.hover_omega(p))
        us = (hover + rng.normal(0, 20.0, (args.steps, n, 4))).astype(np.float32)
        x0_j, us_j = jnp.asarray(x0), jnp.asarray(us)
        t_roll = best_time(lambda: rollout(x0_j, us_j, p, dt), args.repeats)  # noqa: B023
        t_final = best_time(
            lambda: rollout(x0_j, us_j, p, dt, trajectory=False),  # noqa: B023
            args.repeats,
        )
        t_vmap = best_time(lambda: vmap_scan(x0_j, us_j, p), args.repeats)  # noqa: B023
        k = args.numpy_steps
        t0 = time.perf_counter()
        ref = numpy_rk4_rollout(x0, us[:k], p, dt)
        t_np = (time.perf_counter() - t0) / k
        err = float(np.max(np.abs(ref - np.asarray(rollout(x0_j, us_j[:k], p, dt)))))
        assert err < 1e-3, f"NumPy and JAX disagree: max |dx| = {err}"
        r_roll = n * args.steps / t_roll / 1e6
        r_final = n * args.steps / t_final / 1e6
        r_vmap = n * args.steps / t_vmap / 1e6
        r_np = n / t_np / 1e6
        c_cells = f" | {'-':>6} | {'-':>7}"
        if c_run is not None:
            go = c_run(x0, us, p, dt)
            final = np.asarray(rollout(x0_j, us_j, p, dt, trajectory=False))
            err = float(np.max(np.abs(go() - final)))
            assert err < 1e-3, f"C and JAX disagree: max |dx| = {err}"
            t_c = best_time(go, args.repeats)
            r_c = n * args.steps / t_c / 1e6
            c_cells = f" | {r_c:>6.1f} | {r_final / r_c:>7.3f}"
        print(
            f"{n:>8} | {r_roll:>8.1f} | {r_final:>10.1f} | {r_vmap:>10.1f} | {r_np:>6.2f} |"
            f" {r_roll / r_np:>12.1f}x | {r_vmap / r_np:>9.1f}x | {r_roll / r_vmap:>11.2f}x"
            + c_cells
        )
    print(
        "\nmemory per drone: 52 B of state carried (13 x float32), 16 B of input and 52 B of"
        " returned state per step"
    )
    if args.terms_size:
        model_terms_table(rollout, args.terms_size, args.steps, dt, args.repeats)


def model_terms_table(rollout, n, steps, dt, repeats):
    """``rollout`` throughput with each extension of the model on, against it off."""
    base = qj.load_params("crazyflie_x")
    aero = qj.load_params("crazyflie_x_aero")  # RotorPy's rotor drag
    J = np.diag(np.asarray(base.inertia, dtype=np.float64))
    J[0, 1] = J[1, 0] = 1e-7
    full = qj.load_params("crazyflie_x", inertia=J.tolist())
    ground = qj.load_params("crazyflie_x", ground_effect=True, rotor_radius=0.023)
    every = qj.load_params("crazyflie_x_aero", inertia=J.tolist(), ground_effect=True)
    rng = np.random.default_rng(1)
    x0 = np.tile(np.asarray(qj.hover_state(base, (0, 0, 0.1))), (n, 1)).astype(np.float32)
    x0[:, 7:13] += rng.normal(0, 0.1, (n, 6)).astype(np.float32)
    us = (np.asarray(qj.hover_omega(base)) + rng.normal(0, 20.0, (steps, n, 4))).astype(np.float32)
    wind = jnp.asarray(rng.normal(0, 2.0, (n, 3)), jnp.float32)
    push = jnp.asarray(rng.normal(0, 0.05, (n, 3)), jnp.float32)
    cases = [
        ("plain (seed model)", base, {}),
        ("wind (constant per drone)", base, {"wind": wind}),
        ("aero (rotor drag), no wind", aero, {}),
        ("aero + wind", aero, {"wind": wind}),
        ("products of inertia", full, {}),
        ("ground effect", ground, {}),
        ("external force + torque", base, {"ext_force": push, "ext_torque": push * 1e-3}),
        ("everything", every, {"wind": wind, "ext_force": push, "ext_torque": push * 1e-3}),
    ]
    x0_j, us_j = jnp.asarray(x0), jnp.asarray(us)
    print(f"\nmodel terms: rollout, {n} drones, {steps} steps (M drone-steps/s)")
    print(f"{'terms':<28} | {'M/s':>6} | {'vs plain':>8}")
    print("-" * 48)
    plain = None
    for label, params, forcing in cases:
        t = best_time(lambda: rollout(x0_j, us_j, params, dt, **forcing), repeats)  # noqa: B023
        rate = n * steps / t / 1e6
        plain = plain or rate
        print(f"{label:<28} | {rate:>6.1f} | {rate / plain:>7.2f}x")


if __name__ == "__main__":
    main()
