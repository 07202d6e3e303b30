"""Identifying the aerodynamic coefficients (rotor drag k_d, k_z; parasitic drag) and the
products of inertia.

Flies the Crazyflie with RotorPy's rotor drag (``crazyflie_x_aero``, plus a parasitic drag
of 2e-3 / 2e-3 / 3e-3 N/(m/s)^2) in the excited hover of ``bench_sysid.py`` (10 s at
200 Hz, measurement noise at scale 1) in a known constant wind, and in still air; fits
k_d, k_z and c_D from guesses 30-40 % off, with the wind given to the fit. Prints the
true, guessed and fitted values, the relative errors, the reported 1-sigma uncertainty and
identifiability, and the fit's wall-clock beside a NumPy reference timing. Then the
products of inertia (Ixy 6e-7, Ixz -4e-7, Iyz 3e-7 kg m^2 on crazyflie_x) with the
principal moments, from a guess of zero products and principal moments 10-20 % off.

Usage: ``python benchmarks/bench_sysid_aero.py [--seconds 10] [--wind 2.5 -1.0 0.8]``
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--wind", type=float, nargs=3, default=[2.5, -1.0, 0.8])
    args = ap.parse_args()

    from bench_apg_gradients import numpy_reference

    import quadjax as qj
    from quadjax import sysid

    print(f"NumPy reference: {numpy_reference():.2f} s")
    p = qj.load_params("crazyflie_x_aero", parasitic_drag=[2e-3, 2e-3, 3e-3])
    guess = p.replace(
        rotor_drag=p.rotor_drag * np.array([1.3, 0.7]), parasitic_drag=p.parasitic_drag * 1.4
    )
    true = np.concatenate([p.rotor_drag, p.parasitic_drag])
    start = np.concatenate([guess.rotor_drag, guess.parasitic_drag])
    labels = ["k_d", "k_z", "c_Dx", "c_Dy", "c_Dz"]
    print(f"{'':<22}" + "".join(f"{n:>11}" for n in labels))
    print(f"{'true':<22}" + "".join(f"{v:>11.4g}" for v in true))
    print(f"{'guess':<22}" + "".join(f"{v:>11.4g}" for v in start))
    for label, wind in [(f"wind {args.wind} m/s", np.asarray(args.wind)), ("still air", None)]:
        t, xs, us = sysid.simulate_excited_flight(p, args.seconds, 200.0, wind=wind, amplitude=0.5)
        xs = sysid.add_measurement_noise(xs, seed=1)
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fitted, rep = sysid.fit(
                t, xs, us, guess, fit=("rotor_drag", "parasitic_drag"), wind=wind
            )
        wall = time.perf_counter() - t0
        got = np.concatenate([fitted.rotor_drag, fitted.parasitic_drag])
        ident = rep.identifiable["rotor_drag"] + rep.identifiable["parasitic_drag"]
        std = rep.relative_std["rotor_drag"] + rep.relative_std["parasitic_drag"]
        print(f"\n{label}: fit {wall:.1f} s, {rep.iterations} iterations")
        print(f"{'  fitted':<22}" + "".join(f"{v:>11.4g}" for v in got))
        print(f"{'  error':<22}" + "".join(f"{v:>10.2%} " for v in got / true - 1))
        print(f"{'  1-sigma':<22}" + "".join(f"{(v or 0):>10.2%} " for v in std))
        print(f"{'  identifiable':<22}" + "".join(f"{v:>11}" for v in ident))
        for w in caught:
            print(f"  note: {w.message}")

    J = np.diag(np.asarray(qj.load_params("crazyflie_x").inertia, dtype=np.float64))
    J[0, 1] = J[1, 0] = 6e-7
    J[0, 2] = J[2, 0] = -4e-7
    J[1, 2] = J[2, 1] = 3e-7
    p = qj.load_params("crazyflie_x", inertia=J.tolist())
    guess = p.replace(
        products_of_inertia=p.products_of_inertia * 0,
        inertia=p.inertia * np.array([1.2, 0.8, 1.1]),
    )
    t, xs, us = sysid.simulate_excited_flight(p, args.seconds, 200.0)
    xs = sysid.add_measurement_noise(xs, seed=1)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted, rep = sysid.fit(t, xs, us, guess, fit=("inertia", "products_of_inertia"))
    wall = time.perf_counter() - t0
    print(f"\nproducts of inertia (guess 0; principal moments 10-20 % off): fit {wall:.1f} s")
    names = ["Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"]
    true = np.concatenate([p.inertia, p.products_of_inertia])
    got = np.concatenate([fitted.inertia, fitted.products_of_inertia])
    print(f"{'':<22}" + "".join(f"{n:>11}" for n in names))
    print(f"{'  true':<22}" + "".join(f"{v:>11.4g}" for v in true))
    print(f"{'  fitted':<22}" + "".join(f"{v:>11.4g}" for v in got))
    print(
        f"{'  error / mean Jii':<22}"
        + "".join(f"{v:>10.3%} " for v in (got - true) / J.diagonal().mean())
    )
    ident = rep.identifiable["inertia"] + rep.identifiable["products_of_inertia"]
    print(f"{'  identifiable':<22}" + "".join(f"{v:>11}" for v in ident))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
