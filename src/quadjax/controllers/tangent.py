"""Tangent-space (error-state) coordinates of the multicopter state, for LQR and iLQR.

The attitude lives on the unit quaternions, a 3-dimensional manifold embedded in R^4, so
linear models and quadratic costs are written in a 12-dimensional tangent space (plus the
n rotor speeds with motor dynamics) instead of the 13 state coordinates:

    dx = [dp (3, world), dtheta (3, body rotation vector), dv (3), dw (3), (domega (n))]

with the retraction ``x = retract(xbar, dx)``: ``p = pbar + dp``, ``q = qbar (x) exp(dtheta)``
(a body-frame rotation applied after qbar), ``v = vbar + dv``, ``w = wbar + dw``; and its
inverse ``dx = difference(xbar, x)`` with ``dtheta = log(qbar^* (x) q)``. Every ``q``
produced by ``retract`` is a unit quaternion, so the unit-norm constraint holds exactly and
never enters a Jacobian. q and -q give the same ``dtheta`` (the log takes the short way).
Quaternions are (w, x, y, z), as everywhere in quadjax.
"""

from __future__ import annotations

import jax.numpy as jnp

from quadjax.rotations import quat_conjugate, quat_mul

__all__ = ["difference", "quat_exp", "quat_log", "retract"]


def quat_exp(theta):
    """Unit quaternion (..., 4) of the rotation vector ``theta`` (..., 3), rad."""
    a2 = jnp.sum(theta * theta, axis=-1, keepdims=True)
    small = a2 < 1e-12
    # Both branches stay finite (with finite gradients) at theta = 0: the norm's
    # derivative is undefined there, so it is only taken away from zero.
    angle = jnp.sqrt(jnp.where(small, 1.0, a2))
    k = jnp.where(small, 0.5 - a2 / 48.0, jnp.sin(0.5 * angle) / angle)
    c = jnp.where(small, 1.0 - a2 / 8.0, jnp.cos(0.5 * angle))
    return jnp.concatenate([c, k * theta], axis=-1)


def quat_log(q):
    """Rotation vector (..., 3) of a unit quaternion (..., 4), angle in [0, pi]."""
    q = jnp.where(q[..., :1] < 0, -q, q)
    w, vec = q[..., :1], q[..., 1:4]
    s2 = jnp.sum(vec * vec, axis=-1, keepdims=True)
    small = s2 < 1e-12
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    # angle / s -> 2 / w (1 - s^2 / (3 w^2)) as s -> 0; safe branches keep the gradient
    # finite at the identity, where it matters most (linearisation about hover).
    scale = jnp.where(small, 2.0 / w * (1.0 - s2 / (3.0 * w * w)), 2.0 * jnp.arctan2(s, w) / s)
    return scale * vec


def retract(xbar, dx):
    """State ``xbar (+) dx``: (..., 13+) and (..., 12+) -> (..., 13+)."""
    q = quat_mul(xbar[..., 3:7], quat_exp(dx[..., 3:6]))
    return jnp.concatenate(
        [xbar[..., 0:3] + dx[..., 0:3], q, xbar[..., 7:] + dx[..., 6:]], axis=-1
    )


def difference(xbar, x):
    """Tangent vector ``dx`` with ``retract(xbar, dx) == x``: (..., 13+) -> (..., 12+)."""
    dq = quat_mul(quat_conjugate(xbar[..., 3:7]), x[..., 3:7])
    return jnp.concatenate(
        [x[..., 0:3] - xbar[..., 0:3], quat_log(dq), x[..., 7:] - xbar[..., 7:]], axis=-1
    )
