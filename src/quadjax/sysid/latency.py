"""Identify the actuator latency (with the motor time constants) from a flight log.

A latency ``L`` delays every command: the rotor command in force at time t is the one
logged at ``t - L``. It is not a smooth parameter of the model (a delay of a sampled
signal), so it is found by search: for each candidate latency the logged commands are
delayed (:func:`delay_commands`; a fraction of a sample blends the two commands in force
over the interval, which is exact for the linear motor model), the remaining parameters
are fitted (:func:`~quadjax.sysid.fit`), and the latency with the lowest final loss wins.
Whole samples up to ``max_latency`` first, then a golden-section search between the best
one's neighbours to ``resolution``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadjax.params import QuadParams
from quadjax.schema import NonNegative, Positive, check
from quadjax.sysid.data import check_flight
from quadjax.sysid.fit import FitReport, fit

__all__ = ["delay_commands", "fit_latency"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def delay_commands(us, latency: float, dt: float) -> np.ndarray:
    """Commands ``us`` (T, n), held between samples, as flown ``latency`` seconds later.

    Row i is the mean command in force over ``[t_i, t_i + dt)``: a blend of the commands
    logged ``k`` and ``k + 1`` samples earlier (``latency = (k + f) dt``, weights ``1 - f``
    and ``f``). Before the log's start the first command is in force.
    """
    us = np.asarray(us, dtype=np.float64)
    check("latency", latency, NonNegative)
    steps = latency / dt
    k = int(math.floor(steps + 1e-9))
    f = steps - k
    pad = np.concatenate([np.repeat(us[:1], k + 1, axis=0), us], axis=0)
    now = pad[1 : 1 + len(us)]  # logged k samples earlier
    before = pad[: len(us)]  # k + 1 samples earlier
    return (1.0 - f) * now + f * before


MIN_RESOLUTION = 1e-3
"""The finest search interval, in samples (below it the fits no longer differ)."""
MAX_GRID_FITS = 200
"""Most fits of the search's first pass (one per sample of latency)."""
MAX_REFINEMENTS = 40
"""Most golden-section steps after it (0.618^40: 4e-9 of a sample)."""


def fit_latency(
    t,
    xs,
    us,
    params0: QuadParams,
    fit_names: tuple[str, ...] = ("motor_tau", "motor_tau_down"),
    max_latency: float = 0.05,
    resolution: float | None = None,
    **kwargs: Any,
) -> tuple[float, QuadParams, FitReport]:
    """The latency (s) and parameters that best explain a log of commands and motion.

    Args:
        t: (T,) sample times, s, uniform (the flight log as for
            :func:`~quadjax.sysid.fit`).
        xs: (T, 13) or (T, 13 + n) logged states; with measured rotor speeds the motor
            rows locate the delay best.
        us: (T, n) the rotor commands as issued, rad/s.
        params0: initial guess of the parameters in ``fit_names`` (the rest is known).
        fit_names: parameters fitted at every candidate latency.
        max_latency: the largest latency searched, s.
        resolution: the search's final interval, s (default a tenth of a sample).
        **kwargs: passed to :func:`~quadjax.sysid.fit` (``warn`` defaults to False
            for the search; the winner's report keeps its notes).

    Returns:
        ``(latency, params, report)``: the latency in seconds and the fit at it.
    """
    check("max_latency", max_latency, NonNegative)
    flight = check_flight(t, xs, us)
    dt = flight.dt
    resolution = check("resolution", dt / 10 if resolution is None else resolution, Positive)
    duration = float(np.asarray(t)[-1] - np.asarray(t)[0])
    if max_latency >= duration:
        raise ValueError(
            f"max_latency: {max_latency:g} s is not shorter than the log ({duration:g} s)"
        )
    if resolution < dt * MIN_RESOLUTION:
        raise ValueError(
            f"resolution: {resolution:g} s is below {MIN_RESOLUTION:g} of a sample "
            f"({dt * MIN_RESOLUTION:g} s)"
        )
    n_grid = int(math.floor(max_latency / dt + 1e-9)) + 1
    if n_grid > MAX_GRID_FITS:
        raise ValueError(
            f"max_latency: {max_latency:g} s is {n_grid} samples, more than the "
            f"{MAX_GRID_FITS} fits the search may plan; shorten it"
        )
    kwargs.setdefault("warn", False)
    cache: dict[float, tuple[QuadParams, FitReport]] = {}

    def loss(latency: float) -> float:
        key = round(latency, 12)
        if key not in cache:
            cache[key] = fit(t, xs, delay_commands(us, latency, dt), params0, fit_names, **kwargs)
        return cache[key][1].final_loss

    grid = [k * dt for k in range(n_grid)]
    best = int(np.argmin([loss(d) for d in grid]))
    lo = grid[max(best - 1, 0)]
    hi = grid[min(best + 1, len(grid) - 1)]
    a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    for _ in range(MAX_REFINEMENTS):  # (each shrinks the interval by 0.618)
        if hi - lo <= resolution:
            break
        if loss(a) < loss(b):
            hi, b = b, a
            a = hi - _GOLDEN * (hi - lo)
        else:
            lo, a = a, b
            b = lo + _GOLDEN * (hi - lo)
    latency = min(cache, key=lambda d: cache[d][1].final_loss)
    params, report = cache[latency]
    return float(latency), params, report
