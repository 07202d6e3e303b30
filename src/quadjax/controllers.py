"""Baseline controllers: pure JAX, batched by broadcasting or vmap, differentiable.

``geometric_control`` is the SE(3) tracking controller of Lee, Leok & McClamroch (2010),
"Geometric tracking control of a quadrotor UAV on SE(3)", acting through the vehicle's
allocation matrix (:func:`quadjax.wrench_to_omega`), so it flies any rotor layout.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from quadjax.dynamics import QUAT, RATE, VEL, wrench_to_omega
from quadjax.params import QuadParams
from quadjax.rotations import quat_to_rotmat

__all__ = ["GeometricGains", "default_gains", "geometric_control"]


class GeometricGains(NamedTuple):
    """Gains as natural frequencies (rad/s) and damping ratios, scaled by m and J."""

    pos_freq: float = 2.5
    pos_damping: float = 0.9
    att_freq: float = 20.0
    att_damping: float = 0.8
    yaw_share: float = 0.3
    """Largest yaw moment as a share of k_drag / k_thrust * thrust (all rotors' budget)."""


def default_gains() -> GeometricGains:
    """Gains that fly every shipped preset well (about 2.5 rad/s position bandwidth)."""
    return GeometricGains()


def _vee(M):
    return jnp.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], axis=-1)


def geometric_control(
    x,
    params: QuadParams,
    pos_ref=(0.0, 0.0, 0.0),
    vel_ref=(0.0, 0.0, 0.0),
    acc_ref=(0.0, 0.0, 0.0),
    yaw_ref=0.0,
    gains: GeometricGains | None = None,
):
    """Rotor speeds (..., n) that steer state x towards a reference on SE(3).

    Args:
        x: state (..., 13) (extra rotor-speed entries are ignored).
        params: vehicle parameters (one set or a batch broadcasting with x).
        pos_ref, vel_ref, acc_ref: world-frame reference position (m), velocity (m/s),
            acceleration (m/s^2), shape (..., 3).
        yaw_ref: reference heading, rad.
        gains: :class:`GeometricGains`.

    Returns:
        Rotor speed commands (rad/s), within the motor limits.
    """
    g = default_gains() if gains is None else gains
    m = params.mass[..., None]
    J = params.inertia
    kp = m * g.pos_freq**2
    kv = m * 2.0 * g.pos_damping * g.pos_freq
    kR = J * g.att_freq**2
    kw = J * 2.0 * g.att_damping * g.att_freq

    R = quat_to_rotmat(x[..., QUAT])
    v_world = jnp.einsum("...ij,...j->...i", R, x[..., VEL])
    w = x[..., RATE]
    e3 = jnp.array([0.0, 0.0, 1.0], dtype=x.dtype)
    e_p = x[..., 0:3] - jnp.asarray(pos_ref, dtype=x.dtype)
    e_v = v_world - jnp.asarray(vel_ref, dtype=x.dtype)
    f_des = -kp * e_p - kv * e_v + m * (params.gravity[..., None] * e3 + jnp.asarray(acc_ref))
    # Desired attitude: thrust axis along f_des, heading from yaw_ref.
    b3 = f_des / jnp.linalg.norm(f_des, axis=-1, keepdims=True)
    yaw = jnp.asarray(yaw_ref, dtype=x.dtype)
    b1c = jnp.stack([jnp.cos(yaw), jnp.sin(yaw), jnp.zeros_like(yaw)], axis=-1)
    b2 = jnp.cross(b3, b1c)
    b2 = b2 / jnp.linalg.norm(b2, axis=-1, keepdims=True)
    b1 = jnp.cross(b2, b3)
    Rd = jnp.stack([b1, b2, b3], axis=-1)
    thrust = jnp.sum(f_des * R[..., :, 2], axis=-1)
    e_R = 0.5 * _vee(jnp.swapaxes(Rd, -1, -2) @ R - jnp.swapaxes(R, -1, -2) @ Rd)
    moment = -kR * e_R - kw * w + jnp.cross(w, J * w)
    # Yaw has little authority (k_drag << k_thrust * d): cap the yaw moment at a share of
    # what the current thrust can give, so saturating rotors never costs roll and pitch.
    yaw_cap = g.yaw_share * params.k_drag / params.k_thrust * jnp.maximum(thrust, 0.0)
    moment = moment.at[..., 2].set(jnp.clip(moment[..., 2], -yaw_cap, yaw_cap))
    wrench = jnp.concatenate([thrust[..., None], moment], axis=-1)
    return wrench_to_omega(wrench, params)
