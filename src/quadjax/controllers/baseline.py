"""Classical baseline controllers: pure JAX, batched by broadcasting or vmap, differentiable.

- ``geometric_control``: the SE(3) tracking controller of Lee, Leok & McClamroch (2010),
  "Geometric tracking control of a quadrotor UAV on SE(3)", acting through the vehicle's
  allocation matrix (:func:`quadjax.wrench_to_omega`), so it flies any rotor layout.
- ``lqr_hover`` / ``lqr_control``: infinite-horizon LQR about hover on a 12-dimensional
  tangent-space error state (position, rotation vector, body velocity, body rates).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from quadjax.controllers.tangent import quat_log
from quadjax.dynamics import QUAT, RATE, VEL, wrench_to_omega
from quadjax.params import QuadParams
from quadjax.rotations import quat_to_rotmat

__all__ = [
    "GeometricGains",
    "LQRGains",
    "error_state",
    "geometric_control",
    "geometric_wrench",
    "lqr_control",
    "lqr_hover",
    "tangent_linearization",
    "solve_dare",
]


class GeometricGains(NamedTuple):
    """Gains as natural frequencies (rad/s) and damping ratios, scaled by m and J."""

    pos_freq: float = 2.5
    pos_damping: float = 0.9
    att_freq: float = 20.0
    att_damping: float = 0.8
    yaw_share: float = 0.3
    """Largest yaw moment as a share of k_drag / k_thrust * thrust (all rotors' budget)."""


def _vee(M):
    return jnp.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], axis=-1)


def geometric_wrench(
    x,
    params: QuadParams,
    pos_ref=(0.0, 0.0, 0.0),
    vel_ref=(0.0, 0.0, 0.0),
    acc_ref=(0.0, 0.0, 0.0),
    yaw_ref=0.0,
    gains: GeometricGains | None = None,
):
    """Body wrench (thrust N, tau_x, tau_y, tau_z N m), (..., 4), of the SE(3) controller.

    Args:
        x: state (..., 13) (extra rotor-speed entries are ignored).
        params: vehicle parameters (one set or a batch broadcasting with x).
        pos_ref: world-frame reference position, m, shape (..., 3).
        vel_ref: world-frame reference velocity, m/s, shape (..., 3).
        acc_ref: world-frame reference acceleration, m/s^2, shape (..., 3).
        yaw_ref: reference heading, rad.
        gains: :class:`GeometricGains`.

    Returns:
        The commanded wrench; :func:`geometric_control` turns it into rotor speeds.
    """
    g = GeometricGains() if gains is None else gains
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
    return jnp.concatenate([thrust[..., None], moment], axis=-1)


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

    Arguments as :func:`geometric_wrench`; the wrench goes through the allocation
    inverse, clipped to the motor limits.
    """
    wrench = geometric_wrench(x, params, pos_ref, vel_ref, acc_ref, yaw_ref, gains)
    return wrench_to_omega(wrench, params)


# ----------------------------------------------------------------------------------- LQR


def error_state(x, pos_ref=(0.0, 0.0, 0.0)):
    """12-dimensional tangent-space error of a 13-state about level hover at ``pos_ref``.

    ``[p - p_ref (3), theta (3), v (3), w (3)]`` where theta is the rotation vector of q
    (log map; q and -q give the same theta), so the unit-norm constraint never enters the
    linear model. Shapes (..., 13+) -> (..., 12). See :mod:`quadjax.controllers.tangent`.
    """
    theta = quat_log(x[..., QUAT])
    dp = x[..., 0:3] - jnp.asarray(pos_ref, dtype=x.dtype)
    return jnp.concatenate([dp, theta, x[..., VEL], x[..., RATE]], axis=-1)


def tangent_linearization(params: QuadParams):
    """Continuous-time ``(A, B, u_hover)`` of the 12-dimensional tangent error state about hover.

    The error state is (position, attitude as a rotation vector, velocity, body rates);
    LQR designs its gains on it.
    """
    from quadjax.dynamics import dynamics, hover_omega, hover_state

    x0 = hover_state(params.replace(motor_dynamics=False) if params.motor_dynamics else params)
    u0 = hover_omega(params)
    if params.motor_dynamics:
        params = params.replace(motor_dynamics=False)
    E = jnp.zeros((13, 12), dtype=x0.dtype)
    E = E.at[0:3, 0:3].set(jnp.eye(3)).at[4:7, 3:6].set(0.5 * jnp.eye(3))
    E = E.at[7:13, 6:12].set(jnp.eye(6))
    L = E.T.at[3:6, 4:7].set(2.0 * jnp.eye(3))  # theta_dot = 2 q_vec_dot at identity
    A13 = jax.jacfwd(dynamics, 0)(x0, u0, params)
    B13 = jax.jacfwd(dynamics, 1)(x0, u0, params)
    return L @ A13 @ E, L @ B13, u0


def solve_dare(A, B, Q, R, iters: int = 40):
    """Stabilising solution P of the discrete algebraic Riccati equation (doubling method).

    Structure-preserving doubling converges quadratically; 40 doublings cover horizons of
    2^40 steps. Pure JAX, so it jit-compiles and differentiates.
    """
    G = B @ jnp.linalg.solve(R, B.T)
    eye = jnp.eye(A.shape[0], dtype=A.dtype)

    def body(_, carry):
        Ak, Gk, Hk = carry
        W = eye + Gk @ Hk
        WinvA = jnp.linalg.solve(W, Ak)
        WinvG = jnp.linalg.solve(W, Gk)
        return Ak @ WinvA, Gk + Ak @ WinvG @ Ak.T, Hk + Ak.T @ Hk @ WinvA

    _, _, P = jax.lax.fori_loop(0, iters, body, (A, G, Q))
    return 0.5 * (P + P.T)


class LQRGains(NamedTuple):
    """Discrete-time LQR about hover: ``u = u_hover - K @ error_state(x)``."""

    K: jax.Array
    """Feedback gain (n, 12), rad/s per unit of error."""
    u_hover: jax.Array
    """Hover rotor speeds (n,), rad/s."""
    dt: float
    """Control period the gain was designed for, s."""


def lqr_hover(params: QuadParams, Q=None, R=None, dt: float = 0.01) -> LQRGains:
    """Infinite-horizon discrete LQR gain about hover on the 12-dimensional error state.

    Args:
        params: one vehicle.
        Q: (12, 12) state weight, symmetric positive semi-definite (default: position 10,
            attitude 1, velocity 1, rates 0.1).
        R: (n, n) input weight on rotor-speed deviations, positive definite (default:
            identity / omega_hover^2, i.e. relative deviations).
        dt: control period, s (zero-order hold discretisation by the matrix exponential).

    Raises:
        ValueError: wrong shapes, or Q not PSD / R not PD.
    """
    if params.batch_shape:
        raise ValueError("params: lqr_hover takes one vehicle; vmap it for a batch")
    A, B, u0 = tangent_linearization(params)
    n = B.shape[1]
    dtype = A.dtype
    if Q is None:
        Q = jnp.diag(jnp.array([10.0] * 3 + [1.0] * 3 + [1.0] * 3 + [0.1] * 3, dtype))
    if R is None:
        R = jnp.eye(n, dtype=dtype) / (u0[0] ** 2)
    Q = jnp.asarray(Q, dtype)
    R = jnp.asarray(R, dtype)
    if Q.shape != (12, 12):
        raise ValueError(f"Q: expected shape (12, 12), got {Q.shape}")
    if R.shape != (n, n):
        raise ValueError(f"R: expected shape ({n}, {n}), got {R.shape}")
    if not isinstance(Q, jax.core.Tracer):
        if not (jnp.allclose(Q, Q.T) and jnp.linalg.eigvalsh(Q).min() >= -1e-9 * jnp.abs(Q).max()):
            raise ValueError("Q: must be symmetric positive semi-definite")
        if not (jnp.allclose(R, R.T) and jnp.linalg.eigvalsh(R).min() > 0):
            raise ValueError("R: must be symmetric positive definite")
    # Zero-order-hold discretisation.
    M = jnp.zeros((12 + n, 12 + n), dtype).at[:12, :12].set(A).at[:12, 12:].set(B)
    Md = jax.scipy.linalg.expm(M * dt)
    Ad, Bd = Md[:12, :12], Md[:12, 12:]
    P = solve_dare(Ad, Bd, Q, R)
    K = jnp.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return LQRGains(K=K, u_hover=u0, dt=dt)


def lqr_control(x, params: QuadParams, pos_ref=(0.0, 0.0, 0.0), *, gains: LQRGains):
    """Rotor speeds of the LQR hover controller, clipped to the motor limits."""
    u = gains.u_hover - error_state(x, pos_ref) @ gains.K.T
    return jnp.clip(u, params.omega_min[..., None], params.omega_max[..., None])
