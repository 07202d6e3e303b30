"""Rotor-speed limits for the optimisers: checked bounds and a smooth squash into them.

iLQR and MPC optimise unconstrained variables ``w``; rotor speeds are
``u = lo + (hi - lo) (1 + tanh w) / 2``, inside the limits by construction.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from quadjax.dynamics import hover_omega
from quadjax.params import QuadParams

__all__ = ["rotor_limits", "squash", "squash_derivative", "unsquash"]


def rotor_limits(params: QuadParams, u_limits=None):
    """Checked rotor-speed bounds ``(lo, hi)``, each (n,), rad/s.

    Args:
        params: the vehicle; its motor limits bound any ``u_limits``.
        u_limits: ``(low, high)``, scalars or (n,) arrays, rad/s; default the motor limits.

    Raises:
        ValueError: not finite, low >= high, outside the motor limits, or excluding hover.
    """
    n = params.num_rotors
    lo_m = np.broadcast_to(np.asarray(params.omega_min, np.float64), (n,))
    hi_m = np.broadcast_to(np.asarray(params.omega_max, np.float64), (n,))
    if u_limits is None:
        lo, hi = lo_m, hi_m
    else:
        if len(u_limits) != 2:
            raise ValueError("u_limits: expected (low, high), scalars or (n,) arrays, rad/s")
        lo = np.broadcast_to(np.asarray(u_limits[0], np.float64), (n,))
        hi = np.broadcast_to(np.asarray(u_limits[1], np.float64), (n,))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("u_limits: must be finite")
    if np.any(lo >= hi):
        raise ValueError(f"u_limits: infeasible, low {lo} must be below high {hi}")
    if np.any(lo < lo_m - 1e-6) or np.any(hi > hi_m + 1e-6):
        raise ValueError(
            f"u_limits: must lie within the motor limits [{lo_m.min()}, {hi_m.max()}] rad/s"
        )
    u_h = np.asarray(hover_omega(params), np.float64)
    if np.any(u_h <= lo) or np.any(u_h >= hi):
        raise ValueError(
            f"u_limits: infeasible, hover needs {u_h.max():.1f} rad/s, limits are [{lo}, {hi}]"
        )
    dtype = params.mass.dtype
    return jnp.asarray(lo, dtype), jnp.asarray(hi, dtype)


def squash(w, lo, hi):
    """Rotor speeds for unconstrained variables ``w``: strictly inside ``(lo, hi)``."""
    return lo + (hi - lo) * 0.5 * (1.0 + jnp.tanh(w))


def squash_derivative(w, lo, hi):
    """du/dw of :func:`squash` (elementwise)."""
    t = jnp.tanh(w)
    return (hi - lo) * 0.5 * (1.0 - t * t)


def unsquash(u, lo, hi):
    """The ``w`` that :func:`squash` maps to ``u`` (clipped just inside the limits)."""
    r = jnp.clip((u - lo) / (hi - lo), 1e-4, 1.0 - 1e-4)
    return jnp.arctanh(2.0 * r - 1.0)
