"""System identification accuracy and speed (Crazyflie "x", guesses 30 % off).

Prints, for simulated excited flights at 200 Hz with measurement noise (1 mm, 1e-3, 1 cm/s,
0.01 rad/s at scale 1): the relative errors of k_thrust, Ixx/Iyy (worst) and k_drag/Izz,
the reported 1-sigma uncertainty, iterations and fit wall-clock; against noise scale and
data length. The same fit with almost no smoothing (3-tap window) runs in the same table as
the baseline.

Usage: ``python benchmarks/bench_sysid.py``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import quadjax as qj
from quadjax import sysid


def main():
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    p = qj.load_params("crazyflie_x")
    guess = p.replace(
        k_thrust=p.k_thrust * 1.3,
        k_drag=p.k_drag * 0.7,
        inertia=p.inertia * np.array([1.3, 0.7, 1.3]),
    )
    flights = {d: sysid.simulate_excited_flight(p, d, 200.0) for d in (2.5, 5.0, 10.0, 20.0)}
    header = (
        f"{'seconds':>7} {'noise':>5} {'window':>7} | {'k_thrust':>9} {'Ixx/Iyy':>9}"
        f" {'kd/Izz':>9} | {'std kT':>8} {'std Ixx':>8} | {'iters':>5} {'fit s':>6}"
    )
    print(header)
    print("-" * len(header))
    cases = [(10.0, 1.0, None), (10.0, 1.0, 1)]
    cases += [(10.0, s, None) for s in (0.0, 0.5, 2.0, 4.0)]
    cases += [(d, 1.0, None) for d in (2.5, 5.0, 20.0)]
    for dur, noise_scale, k in cases:
        t, xs, us = flights[dur]
        noise = {key: v * noise_scale for key, v in sysid.NOISE.items()}
        x = sysid.add_measurement_noise(xs, seed=1, noise=noise) if noise_scale else xs
        kwargs = {} if k is None else {"half_window": k, "poly_order": 1}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            fp, rep = sysid.fit(t, x, us, guess, **kwargs)
            wall = time.perf_counter() - t0
        e_kt = abs(float(fp.k_thrust / p.k_thrust) - 1)
        e_ixy = float(np.max(np.abs(np.asarray(fp.inertia[:2]) / np.asarray(p.inertia[:2]) - 1)))
        e_ratio = abs(float(fp.k_drag / fp.inertia[2] / (p.k_drag / p.inertia[2])) - 1)
        win = "3-tap" if k == 1 else "SG 17"
        print(
            f"{dur:>7.1f} {noise_scale:>5.1f} {win:>7} | {e_kt:>9.2e} {e_ixy:>9.2e}"
            f" {e_ratio:>9.2e} | {rep.relative_std['k_thrust']:>8.1e}"
            f" {rep.relative_std['inertia'][0]:>8.1e} | {rep.iterations:>5} {wall:>6.1f}"
        )


if __name__ == "__main__":
    main()
