"""Continuous-time multicopter model of ``shared/model-spec.md`` (source eqs. 1.36-1.40).

State x = [p (3), q (4, w-x-y-z), v (3), w (3)] (+ rotor speeds (n) with motor dynamics):
p is the centre-of-mass position in the world frame B0 (m), q rotates body -> world, v
is the velocity of the centre of mass in the BODY frame B1 (m/s), w the body rates in B1
(rad/s). Input u: rotor speeds (rad/s), or commanded rotor speeds with motor dynamics.

    dp/dt = R(q) v                                                          (1.36)
    m (dv/dt + w x v) = R(q)^T (0, 0, -m g) + (0, 0, sum F_i) - C v          (1.37)
    dq/dt = 1/2 q ⊗ (0, w)                                                  (1.38)
    J dw/dt + w x (J w) + (w x e_z) I_M sum s_i w_i = tau - e_z I_M sum s_i dw_i/dt
    tau_m dw_i/dt = w_cmd,i - w_i         (motor dynamics only; otherwise w_i = u_i)

with F_i = k_T w_i^2, tau = sum_i r_i x (0, 0, F_i) + (0, 0, -sum s_i k_drag w_i^2),
r_i = d (cos a_i, sin a_i, 0), and C = diag(body_drag). Rotor speeds are clipped to
[omega_min, omega_max] (actuator saturation). The rotor-acceleration reaction (source
error 5) is included when motor dynamics is on and vanishes otherwise (w_i constant over
a step).

The physics is written once, on tuples of same-shaped arrays (structure of arrays), so the
same code serves a single drone, NumPy-style broadcasting over a batch, ``jax.vmap``, and
the batch-last layout of :func:`quadjax.rollout`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from quadjax.params import QuadParams
from quadjax.rotations import quat_mul_components, quat_to_rotmat, rotmat_components, unstack

__all__ = [
    "Coefficients",
    "coefficients",
    "dynamics",
    "allocation_matrix",
    "wrench_to_omega",
    "hover_omega",
    "hover_state",
    "world_velocity",
    "specific_force",
    "check_inputs",
]

# Index layout of the state vector.
QUAT = slice(3, 7)
VEL = slice(7, 10)
RATE = slice(10, 13)


class Coefficients(NamedTuple):
    """Per-vehicle coefficients derived from :class:`QuadParams` for the equations of motion.

    Computed from the parameters every time the dynamics runs (or once per rollout), never
    stored beside them. Every entry has the parameters' batch shape; per-rotor entries
    are tuples over rotors.
    """

    inv_mass: jax.Array
    gravity: jax.Array
    drag_over_mass: tuple  # (cx/m, cy/m, cz/m), 1/s
    inertia: tuple  # (Ixx, Iyy, Izz)
    inv_inertia: tuple  # (1/Ixx, 1/Iyy, 1/Izz)
    k_thrust: jax.Array
    moment_x: tuple  # per rotor: tau_x = moment_x_i * w_i^2  (k_T d sin a_i)
    moment_y: tuple  # per rotor: tau_y = moment_y_i * w_i^2  (-k_T d cos a_i)
    moment_z: tuple  # per rotor: tau_z = moment_z_i * w_i^2  (-s_i k_drag)
    spin_inertia: tuple  # per rotor: s_i I_M
    inv_motor_tau: jax.Array
    omega_min: jax.Array
    omega_max: jax.Array


def coefficients(params: QuadParams) -> Coefficients:
    """Derive the coefficients of the equations of motion from physical parameters."""
    n = params.num_rotors
    d = params.arm_length
    cos_a = jnp.cos(params.rotor_angles)
    sin_a = jnp.sin(params.rotor_angles)
    inv_m = 1.0 / params.mass
    J = tuple(params.inertia[..., k] for k in range(3))
    return Coefficients(
        inv_mass=inv_m,
        gravity=params.gravity,
        drag_over_mass=tuple(params.body_drag[..., k] * inv_m for k in range(3)),
        inertia=J,
        inv_inertia=tuple(1.0 / j for j in J),
        k_thrust=params.k_thrust,
        moment_x=tuple(params.k_thrust * d * sin_a[..., i] for i in range(n)),
        moment_y=tuple(-params.k_thrust * d * cos_a[..., i] for i in range(n)),
        moment_z=tuple(-params.rotor_spins[..., i] * params.k_drag for i in range(n)),
        spin_inertia=tuple(params.rotor_spins[..., i] * params.rotor_inertia for i in range(n)),
        inv_motor_tau=1.0 / params.motor_tau,
        omega_min=params.omega_min,
        omega_max=params.omega_max,
    )


def kinematics(q, v, w):
    """Position and attitude rates (1.36, 1.38) from body velocity and body rates.

    Args:
        q: 4-tuple of quaternion components; v, w: 3-tuples (body frame).

    Returns:
        (dp, dq): 3-tuple world-frame velocity and 4-tuple quaternion rate.
    """
    r = rotmat_components(*q)
    vx, vy, vz = v
    dp = (
        r[0] * vx + r[1] * vy + r[2] * vz,
        r[3] * vx + r[4] * vy + r[5] * vz,
        r[6] * vx + r[7] * vy + r[8] * vz,
    )
    zero = jnp.zeros_like(w[0])
    dq = tuple(0.5 * c for c in quat_mul_components(q, (zero, *w)))
    return dp, dq


def rotor_wrench(speeds, c: Coefficients):
    """Thrust acceleration, torques and rotor angular momentum from rotor speeds.

    Args:
        speeds: rotor speeds (..., n), rad/s, rotor axis last.
        c: coefficients from :func:`coefficients`.

    Returns:
        ``(F/m, tau_x, tau_y, tau_z, h)``, each of the batch shape, with
        h = I_M sum s_i w_i the rotors' angular momentum along body z.

    With one parameter set for the whole batch this is one small matrix product: XLA
    keeps its (5, batch) result in memory instead of re-deriving it inside every fused
    state-component kernel, which is what makes large batches fast on a CPU.
    """
    n = speeds.shape[-1]
    sq = speeds * speeds
    kt = (c.k_thrust * c.inv_mass,) * n
    rows = (kt, c.moment_x, c.moment_y, c.moment_z)
    if all(jnp.ndim(k) == 0 for row in (*rows, c.spin_inertia) for k in row):
        zeros = (jnp.zeros((), dtype=speeds.dtype),) * n
        mixer = jnp.stack(
            [jnp.stack(row + zeros) for row in rows] + [jnp.stack(zeros + c.spin_inertia)]
        ).astype(speeds.dtype)
        feats = jnp.concatenate([sq, speeds], axis=-1)
        w = jnp.einsum("kj,...j->k...", mixer, feats)
        return tuple(w[k] for k in range(5))
    # Per-vehicle coefficients (a batch of parameter sets): plain elementwise sums.
    out = [sum(k * sq[..., i] for i, k in enumerate(row)) for row in rows]
    out.append(sum(k * speeds[..., i] for i, k in enumerate(c.spin_inertia)))
    return tuple(out)


def kinetics(q, v, w, rotor, command, c: Coefficients, motor_dynamics: bool):
    """Body-frame accelerations (1.37, 1.39) and rotor accelerations.

    Args:
        q: quaternion components (tuple of arrays).
        v: body velocity components (tuple of arrays), m/s.
        w: body rate components (tuple of arrays), rad/s.
        rotor: tuple of rotor speeds in the state (motor dynamics) or ``None``.
        command: rotor speed inputs (..., n), rad/s, clipped to the motor limits here.
        c: coefficients from :func:`coefficients`.
        motor_dynamics: whether ``rotor`` is state.

    Returns:
        (dv, dw, domega): 3-tuple, 3-tuple, and a tuple of rotor accelerations (empty
        without motor dynamics).
    """
    lo = jnp.asarray(c.omega_min)[..., None]
    hi = jnp.asarray(c.omega_max)[..., None]
    cmd = jnp.clip(command, lo, hi)
    if motor_dynamics:
        speeds = jnp.stack(rotor, axis=-1)
        domega = tuple((cmd[..., i] - wi) * c.inv_motor_tau for i, wi in enumerate(rotor))
    else:
        speeds, domega = cmd, ()
    thrust_acc, tau_x, tau_y, tau_z, h_rot = rotor_wrench(speeds, c)
    if motor_dynamics:
        tau_z = tau_z - sum(k * a for k, a in zip(c.spin_inertia, domega, strict=True))

    vx, vy, vz = v
    wx, wy, wz = w
    # Gravity in the body frame: R^T (0, 0, -g) = -g * (third row of R).
    r20, r21, r22 = rotmat_components(*q)[6:9]
    g = c.gravity
    cx, cy, cz = c.drag_over_mass
    dv = (
        -(wy * vz - wz * vy) - g * r20 - cx * vx,
        -(wz * vx - wx * vz) - g * r21 - cy * vy,
        -(wx * vy - wy * vx) - g * r22 - cz * vz + thrust_acc,
    )
    Ixx, Iyy, Izz = c.inertia
    iIxx, iIyy, iIzz = c.inv_inertia
    # J dw = tau - w x (J w) - (w x e_z) h_rot, with w x e_z = (wy, -wx, 0).
    dw = (
        (tau_x - (Izz - Iyy) * wy * wz - wy * h_rot) * iIxx,
        (tau_y - (Ixx - Izz) * wz * wx + wx * h_rot) * iIyy,
        (tau_z - (Iyy - Ixx) * wx * wy) * iIzz,
    )
    return dv, dw, domega


def split_state(xs: tuple, n_rotor_states: int):
    """Split a state tuple into (p, q, v, w, rotor) tuples."""
    rotor = tuple(xs[13 : 13 + n_rotor_states]) if n_rotor_states else None
    return xs[0:3], xs[3:7], xs[7:10], xs[10:13], rotor


def rhs_components(xs: tuple, us: tuple, c: Coefficients, motor_dynamics: bool) -> tuple:
    """Time derivative of a state tuple (structure-of-arrays form of :func:`dynamics`).

    ``xs`` is a tuple of state components, ``us`` the input array (..., n).
    """
    p, q, v, w, rotor = split_state(xs, us.shape[-1] if motor_dynamics else 0)
    dp, dq = kinematics(q, v, w)
    dv, dw, domega = kinetics(q, v, w, rotor, us, c, motor_dynamics)
    return (*dp, *dq, *dv, *dw, *domega)


def check_inputs(x, u, params: QuadParams) -> None:
    """Raise ``ValueError`` if ``x`` or ``u`` do not fit ``params`` (checked at trace time)."""
    if not isinstance(params, QuadParams):
        raise ValueError(f"params: expected QuadParams, got {type(params).__name__}")
    nx = params.state_dim
    n = params.num_rotors
    if jnp.ndim(x) < 1 or jnp.shape(x)[-1] != nx:
        extra = " (motor dynamics on: 13 + n)" if params.motor_dynamics else ""
        raise ValueError(f"x: expected shape (..., {nx}){extra}, got {jnp.shape(x)}")
    if jnp.ndim(u) < 1 or jnp.shape(u)[-1] != n:
        raise ValueError(f"u: expected shape (..., {n}) for {n} rotors, got {jnp.shape(u)}")
    try:
        jnp.broadcast_shapes(jnp.shape(x)[:-1], jnp.shape(u)[:-1], params.batch_shape)
    except ValueError as err:
        raise ValueError(
            f"x, u, params: batch shapes {jnp.shape(x)[:-1]}, {jnp.shape(u)[:-1]} and"
            f" {params.batch_shape} do not broadcast"
        ) from err


def pack(xs: tuple):
    """Inverse of :func:`~quadjax.rotations.unstack` (components broadcast to one shape)."""
    shape = jnp.broadcast_shapes(*(jnp.shape(c) for c in xs))
    return jnp.stack([jnp.broadcast_to(c, shape) for c in xs], axis=-1)


def dynamics(x, u, params: QuadParams):
    """Continuous-time state derivative xdot = f(x, u; params).

    Args:
        x: state (..., 13), or (..., 13 + n) with motor dynamics.
        u: rotor speeds (..., n) in rad/s (commands with motor dynamics).
        params: :class:`QuadParams` (batch shape broadcasting with x and u).

    Returns:
        xdot with the broadcast batch shape and the state's last axis.
    """
    x = jnp.asarray(x)
    u = jnp.asarray(u)
    check_inputs(x, u, params)
    c = coefficients(params)
    return pack(rhs_components(unstack(x), u, c, params.motor_dynamics))


# ------------------------------------------------------------------------------ helpers


def allocation_matrix(params: QuadParams):
    """Allocation (mixer) matrix M: (thrust, tau_x, tau_y, tau_z) = M @ (w_i^2).

    Shape (..., 4, n). For the "+" frame this is the source's (1.30) with a thrust row.
    """
    c = coefficients(params)
    kt = jnp.broadcast_to(c.k_thrust, jnp.shape(c.moment_x[0]))
    rows = [
        jnp.stack([kt] * params.num_rotors, axis=-1),
        jnp.stack(c.moment_x, axis=-1),
        jnp.stack(c.moment_y, axis=-1),
        jnp.stack(c.moment_z, axis=-1),
    ]
    return jnp.stack(rows, axis=-2)


def wrench_to_omega(wrench, params: QuadParams):
    """Rotor speeds that produce a body wrench (thrust N, tau_x, tau_y, tau_z N m).

    Uses the (pseudo-)inverse of the allocation matrix; squared speeds are clipped to
    [omega_min^2, omega_max^2] before the square root, so the result is always feasible.
    """
    wrench = jnp.asarray(wrench)
    M = allocation_matrix(params)
    # Rows differ by orders of magnitude (N vs N m); normalise them before the
    # pseudo-inverse so float32 keeps its precision: M = D Mn  =>  M+ = Mn+ D^-1.
    scale = jnp.linalg.norm(M, axis=-1, keepdims=True)
    scale = jnp.where(scale > 0, scale, 1.0)
    w2 = jnp.einsum("...ij,...j->...i", jnp.linalg.pinv(M / scale), wrench / scale[..., 0])
    lo = jnp.asarray(params.omega_min)[..., None] ** 2
    hi = jnp.asarray(params.omega_max)[..., None] ** 2
    return jnp.sqrt(jnp.clip(w2, lo, hi))


def hover_omega(params: QuadParams):
    """Rotor speeds (..., n) that hold the vehicle level and still: thrust = m g."""
    zero = jnp.zeros_like(params.mass)
    wrench = jnp.stack([params.mass * params.gravity, zero, zero, zero], axis=-1)
    return wrench_to_omega(wrench, params)


def hover_state(params: QuadParams, position=(0.0, 0.0, 0.0)):
    """Level, motionless state at ``position`` (with hover rotor speeds if motor dynamics)."""
    pos = jnp.broadcast_to(jnp.asarray(position, dtype=params.mass.dtype), (3,))
    pos = jnp.broadcast_to(pos, params.batch_shape + (3,))
    quat = jnp.broadcast_to(jnp.array([1.0, 0, 0, 0], dtype=pos.dtype), pos.shape[:-1] + (4,))
    parts = [pos, quat, jnp.zeros_like(pos), jnp.zeros_like(pos)]
    if params.motor_dynamics:
        parts.append(hover_omega(params))
    return jnp.concatenate(parts, axis=-1)


def world_velocity(x):
    """Velocity of the centre of mass in the world frame, R(q) v, shape (..., 3)."""
    return jnp.einsum("...ij,...j->...i", quat_to_rotmat(x[..., QUAT]), x[..., VEL])


def specific_force(x, u, params: QuadParams):
    """What an accelerometer at the centre of mass reads: (F_rotors - C v) / m, body frame.

    The non-gravitational acceleration (..., 3) in m/s^2, in B1: ``dv/dt + w x v - R^T g``
    with g = (0, 0, -g). Level hover reads (0, 0, g); free fall reads 0. The rotor speeds
    are the state's with motor dynamics, else the commands ``u`` (clipped to the limits).
    It tells a controller the thrust it actually gets per unit mass, which a policy
    sees no other way than through the motion when mass or k_thrust differ from nominal.
    """
    x = jnp.asarray(x)
    if params.motor_dynamics:
        speeds = x[..., 13 : 13 + params.num_rotors]
    else:
        lo = jnp.asarray(params.omega_min)[..., None]
        hi = jnp.asarray(params.omega_max)[..., None]
        speeds = jnp.clip(jnp.asarray(u, x.dtype), lo, hi)
    inv_m = 1.0 / jnp.asarray(params.mass)[..., None]
    thrust_acc = jnp.asarray(params.k_thrust) * jnp.sum(speeds * speeds, axis=-1)
    drag = -params.body_drag * x[..., VEL] * inv_m
    return drag.at[..., 2].add(thrust_acc * inv_m[..., 0])
