"""Recover actuator latency and motor rise / fall time constants from synthetic logs.

    python benchmarks/bench_sysid_latency.py [--latencies 0 0.01 0.0175 0.025]
        [--rate 200] [--seconds 2] [--rpm-noise 5] [--no-reference]

For each true latency: a Crazyflie with asymmetric motor lag (``crazyflie_x_lag``,
0.136 s up, 0.120 s down) flies multisine rotor commands around hover, simulated at
10x the log rate with every command acting ``latency`` s late. The log holds the
commands as issued, the states with the usual measurement noise
(``sysid.add_measurement_noise``) and the rotor speeds with Gaussian noise of
``--rpm-noise`` rad/s. ``sysid.fit_latency`` starts from time constants 40 % / 30 % off
and searches 0-50 ms. Prints the recovered values, their errors and the wall time of each
search: the first includes compiling the fit, the later ones reuse it. On the first log
the same search runs again as the reference, every fit compiling its own optimiser.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def lagged_log(true, latency, rate, seconds, rpm_noise, seed=0):
    """(t, xs with rotor speeds, issued commands) of a flight whose commands act late."""
    from quadjax import sysid

    t, xs, us = sysid.simulate_lagged_rotors(true, latency, seconds, rate, seed=seed)
    xs = sysid.add_measurement_noise(xs, seed=seed)
    rng = np.random.default_rng(seed + 1)
    xs[:, 13:] += rng.normal(0.0, rpm_noise, xs[:, 13:].shape)
    return t, xs, us


def search(t, xs, us, guess, compile_each_fit=False):
    """``(latency, params, wall s)`` of one ``fit_latency`` search over 0-50 ms.

    ``compile_each_fit``: the reference, every fit compiling its own optimiser (as each
    did before the compiled solver was shared between fits of one layout).
    """
    import functools
    import importlib

    import jax

    from quadjax import sysid

    fit_module = importlib.import_module("quadjax.sysid.fit")
    shared = fit_module._solver
    if compile_each_fit:
        fit_module._solver = lambda rows, max_iter: jax.jit(
            functools.partial(fit_module._lbfgs, rows=rows, max_iter=max_iter)
        )
    try:
        t0 = time.perf_counter()
        found, fp, _ = sysid.fit_latency(t, xs, us, guess, max_latency=0.05)
        return found, fp, time.perf_counter() - t0
    finally:
        fit_module._solver = shared


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--latencies", type=float, nargs="+", default=[0.0, 0.01, 0.0175, 0.025])
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rpm-noise", type=float, default=5.0, help="rad/s")
    ap.add_argument(
        "--no-reference", dest="reference", action="store_false",
        help="skip the reference search (every fit compiling its own optimiser)",
    )  # fmt: skip
    args = ap.parse_args()

    import quadjax as qj

    true = qj.load_params("crazyflie_x_lag")
    guess = true.replace(motor_tau=true.motor_tau * 1.4, motor_tau_down=true.motor_tau_down * 0.7)
    print("| true latency | search | found | tau up (0.136 s) | tau down (0.120 s) | wall |")
    print("|---|---|---|---|---|---|")
    for i, latency in enumerate(args.latencies):
        t, xs, us = lagged_log(true, latency, args.rate, args.seconds, args.rpm_noise)
        runs = [("fit_latency", False)]
        if i == 0 and args.reference:
            runs.append(("each fit compiling its own optimiser", True))
        for label, each in runs:
            found, fp, wall = search(t, xs, us, guess, compile_each_fit=each)
            up, down = float(fp.motor_tau), float(fp.motor_tau_down)
            print(
                f"| {1000 * latency:.1f} ms | {label} | {1000 * found:.2f} ms | {up:.4f} s "
                f"({100 * (up / 0.136 - 1):+.1f} %) | {down:.4f} s "
                f"({100 * (down / 0.120 - 1):+.1f} %) | {wall:.1f} s |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
