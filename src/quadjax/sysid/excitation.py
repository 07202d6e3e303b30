"""Exciting flights for identification: multi-sine wrench perturbations around hover.

A free-flying multicopter is unstable, so excitation is added to a stabilising controller's
command: a sum of sinusoids on the thrust and each torque axis, on disjoint interleaved
frequency sets (so the axes stay separable), with Schroeder phases (low crest factor).
:func:`simulate_excited_flight` flies it in quadjax and logs it like a real drone would.
:func:`simulate_lagged_rotors` logs open-loop rotor commands that act late, for a latency
and motor-lag fit.
"""

from __future__ import annotations

import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.controllers import geometric_wrench
from quadjax.dynamics import hover_omega, hover_state, wrench_to_omega
from quadjax.params import QuadParams
from quadjax.schema import Count, NonNegative, NonNegativeInt, Positive, check
from quadjax.sim import rollout, step
from quadjax.sysid.latency import delay_commands

__all__ = [
    "NOISE",
    "add_measurement_noise",
    "multisine",
    "simulate_excited_flight",
    "simulate_lagged_rotors",
]

NOISE = {"position": 1e-3, "quaternion": 1e-3, "velocity": 1e-2, "rate": 1e-2}
"""Default measurement noise (standard deviations): m, -, m/s, rad/s."""


def multisine(t, channels=4, f_min=0.2, f_max=4.0, per_channel=6, seed=0):
    """Unit-amplitude multi-sines (len(t), channels) on disjoint, interleaved frequencies.

    Frequencies: ``channels * per_channel`` log-spaced values in [f_min, f_max] Hz, dealt
    round-robin to the channels; Schroeder phases; each channel scaled to peak 1.
    """
    t = np.asarray(t, dtype=np.float64)
    freqs = np.geomspace(f_min, f_max, channels * per_channel)
    rng = np.random.default_rng(seed)
    out = np.zeros((len(t), channels))
    for c in range(channels):
        f = freqs[c::channels]
        k = np.arange(1, len(f) + 1)
        phase = -np.pi * k * (k - 1) / len(f) + rng.uniform(0, 2 * np.pi)
        sig = np.sin(2 * np.pi * f[None, :] * t[:, None] + phase[None, :]).sum(axis=1)
        out[:, c] = sig / np.max(np.abs(sig))
    return out


def _nonnegative(a) -> bool:
    real = isinstance(a, numbers.Real) and not isinstance(a, bool | np.bool_)
    return real and math.isfinite(a) and a >= 0


def simulate_excited_flight(
    params: QuadParams,
    duration: float = 10.0,
    rate: float = 200.0,
    amplitude: float = 0.3,
    substeps: int = 5,
    seed: int = 0,
    wind=None,
):
    """Closed-loop hover with multi-sine wrench excitation, logged at ``rate`` Hz.

    ``wind``: a constant wind (3,), world frame, m/s, to fly in (None: still air); the
    aerodynamic terms see it (identify them with the same ``wind`` given to ``fit``).

    The SE(3) controller holds the origin; the excitation adds ``amplitude`` x (hover
    thrust) on the thrust axis (``amplitude`` may also be 4 values: thrust, roll, pitch,
    yaw) and ``amplitude`` x (one rotor's hover thrust x arm) on roll
    and pitch, ``amplitude`` x (the rotors' total hover drag torque) on yaw. Rotor speeds
    are held between samples (zero-order hold) and physics runs at ``rate *
    substeps`` Hz (RK4).

    Returns:
        ``(t, xs, us)`` as NumPy arrays: times (T,), true states (T, 13), rotor speeds (T, n).

    Raises:
        ValueError: a duration, rate or sub-step count that is not a finite positive
            number, fewer than 2 samples, a negative or non-finite amplitude, or a
            negative seed.
    """
    check("duration", duration, Positive)
    check("rate", rate, Positive)
    check("substeps", substeps, Count)
    amp = np.asarray(amplitude, dtype=object)
    flat = amp.reshape(-1).tolist()
    if amp.ndim > 1 or len(flat) not in (1, 4) or not all(_nonnegative(a) for a in flat):
        raise ValueError(f"amplitude: expected 1 or 4 finite numbers >= 0, got {amplitude!r}")
    check("seed", seed, NonNegativeInt)
    n_samples = int(round(duration * rate))
    if n_samples < 2:
        raise ValueError(f"duration: {duration} s at {rate} Hz gives {n_samples} samples; need 2+")
    t = np.arange(n_samples) / rate
    exc = jnp.asarray(multisine(t, seed=seed), dtype=params.mass.dtype)
    w_h = hover_omega(params)
    f_rotor = params.k_thrust * w_h[0] ** 2
    scale = jnp.stack(
        [
            params.mass * params.gravity,
            f_rotor * params.arm_length,
            f_rotor * params.arm_length,
            params.num_rotors * params.k_drag * w_h[0] ** 2,
        ]
    )
    dt = 1.0 / (rate * substeps)
    amp = jnp.broadcast_to(jnp.asarray(amplitude, dtype=exc.dtype), (4,))
    w = None if wind is None else jnp.asarray(wind, dtype=exc.dtype)

    def body(x, e):
        wrench = geometric_wrench(x, params) + amp * scale * e
        u = wrench_to_omega(wrench, params)
        # A loop, not unrolled: XLA compiles an unrolled chain of RK4 steps with the
        # aerodynamic terms and wind in minutes.
        x_next = jax.lax.fori_loop(0, substeps, lambda _, y: step(y, u, params, dt, wind=w), x)
        return x_next, (x, u)

    _, (xs, us) = jax.jit(lambda x0, e: jax.lax.scan(body, x0, e))(hover_state(params), exc)
    return t, np.asarray(xs, dtype=np.float64), np.asarray(us, dtype=np.float64)


def simulate_lagged_rotors(
    params: QuadParams,
    latency: float = 0.0,
    duration: float = 2.0,
    rate: float = 200.0,
    amplitude: float = 0.08,
    substeps: int = 10,
    seed: int = 0,
):
    """Open-loop multi-sine rotor commands that act ``latency`` s late, logged at ``rate``.

    The log a latency and motor-lag fit reads (:func:`quadjax.sysid.fit_latency`): each
    rotor's commanded speed is hover x (1 + ``amplitude`` x a multi-sine); the vehicle
    flies it ``latency`` s after its log time (:func:`~quadjax.sysid.delay_commands`, at
    the physics rate ``rate * substeps``), through the motor dynamics of ``params``. Open
    loop, so keep ``duration`` short (the vehicle drifts).

    Returns:
        ``(t, xs, us)`` as NumPy arrays: times (T,), true states (T, 13, with
        the rotor speeds appended when ``params.motor_dynamics``: 13 + n), the commands as
        logged (T, n).

    Raises:
        ValueError: a negative latency, or a duration, rate or sub-step count that is not
            a finite positive number.
    """
    check("latency", latency, NonNegative)
    check("duration", duration, Positive)
    check("rate", rate, Positive)
    check("substeps", substeps, Count)
    t = np.arange(int(round(rate * duration))) / rate
    hover = np.asarray(hover_omega(params))
    exc = multisine(t, channels=params.num_rotors, f_min=0.3, f_max=3.0, seed=seed)
    us = hover * (1 + amplitude * exc)
    fine = 1 / (rate * substeps)
    flown = delay_commands(np.repeat(us, substeps, axis=0), latency, fine)
    xs = np.asarray(rollout(np.asarray(hover_state(params)), flown, params, fine))
    return t, np.asarray(xs[::substeps][: len(t)], dtype=np.float64), us


def add_measurement_noise(xs, seed=0, noise=None):
    """Add Gaussian noise to logged states (quaternions renormalised); see :data:`NOISE`."""
    noise = {**NOISE, **(noise or {})}
    rng = np.random.default_rng(seed)
    xs = np.array(xs, dtype=np.float64)
    xs[:, 0:3] += rng.normal(0, noise["position"], xs[:, 0:3].shape)
    xs[:, 3:7] += rng.normal(0, noise["quaternion"], xs[:, 3:7].shape)
    xs[:, 3:7] /= np.linalg.norm(xs[:, 3:7], axis=1, keepdims=True)
    xs[:, 7:10] += rng.normal(0, noise["velocity"], xs[:, 7:10].shape)
    xs[:, 10:13] += rng.normal(0, noise["rate"], xs[:, 10:13].shape)
    return xs
