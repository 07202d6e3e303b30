"""System identification: fit k_thrust, k_drag, inertia (and more) to flight data.

    from quadjax import sysid
    t, xs, us = sysid.simulate_excited_flight(params_true, duration=10.0, rate=200.0)
    xs = sysid.add_measurement_noise(xs)
    params, report = sysid.fit(t, xs, us, params_guess, fit=("k_thrust", "k_drag", "inertia"))

Command line: ``python -m quadjax.sysid fit DATA --params PRESET --out fitted.yaml``.
"""

from quadjax.sysid.data import Flight, check_flight, load_flight, save_flight
from quadjax.sysid.excitation import (
    NOISE,
    add_measurement_noise,
    multisine,
    simulate_excited_flight,
    simulate_lagged_rotors,
)
from quadjax.sysid.fit import (
    FITTABLE,
    FitReport,
    IdentifiabilityWarning,
    fit,
    loss_function,
    savgol_kernels,
)
from quadjax.sysid.latency import delay_commands, fit_latency

__all__ = [
    "delay_commands",
    "fit_latency",
    "FITTABLE",
    "NOISE",
    "Flight",
    "FitReport",
    "IdentifiabilityWarning",
    "add_measurement_noise",
    "check_flight",
    "fit",
    "load_flight",
    "loss_function",
    "multisine",
    "save_flight",
    "savgol_kernels",
    "simulate_excited_flight",
    "simulate_lagged_rotors",
]
