"""Unit quaternions and rotation matrices.

Convention (the only one in quadjax): q = (w, x, y, z) = (q0, q1, q2, q3), Hamilton product,
and q rotates vectors from the body frame B1 to the world frame B0:
``v_world = R(q) @ v_body`` with R(q) as in the spec (source 1.2.1.2). q and -q are the
same rotation; integration never flips the sign (so trajectories stay continuous), and
constructors here return q0 >= 0. Euler angles are roll-pitch-yaw (ZYX, intrinsic):
R = Rz(yaw) @ Ry(pitch) @ Rx(roll).

Functions take arrays with the component on the last axis and any leading batch shape.
The ``*_components`` forms take and return tuples of same-shaped arrays; the dynamics
uses them to keep a structure-of-arrays layout.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = [
    "quat_mul",
    "unstack",
    "quat_conjugate",
    "quat_normalize",
    "quat_canonical",
    "quat_to_rotmat",
    "rotmat_to_quat",
    "quat_rotate",
    "quat_from_axis_angle",
    "quat_from_euler",
    "euler_from_quat",
    "rotmat_components",
    "quat_mul_components",
]


def rotmat_components(q0, q1, q2, q3):
    """Entries (R00, R01, ..., R22) of R(q), row-major, for a unit quaternion."""
    return (
        1 - 2 * (q2 * q2 + q3 * q3),
        2 * (q1 * q2 - q0 * q3),
        2 * (q0 * q2 + q1 * q3),
        2 * (q0 * q3 + q1 * q2),
        1 - 2 * (q1 * q1 + q3 * q3),
        2 * (q2 * q3 - q0 * q1),
        2 * (q1 * q3 - q0 * q2),
        2 * (q0 * q1 + q2 * q3),
        1 - 2 * (q1 * q1 + q2 * q2),
    )


def quat_mul_components(a, b):
    """Hamilton product a ⊗ b of quaternions given as 4-tuples of arrays."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


def unstack(x) -> tuple:
    """Split the last axis of an array into a tuple of components (x[..., 0], ...)."""
    return tuple(x[..., i] for i in range(x.shape[-1]))


def quat_mul(a, b):
    """Hamilton product a ⊗ b, shapes (..., 4)."""
    return jnp.stack(quat_mul_components(unstack(a), unstack(b)), axis=-1)


def quat_conjugate(q):
    """Conjugate (inverse for unit q): (w, -x, -y, -z)."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_normalize(q):
    """Scale q to unit norm."""
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def quat_canonical(q):
    """The representative of ±q with q0 >= 0."""
    return jnp.where(q[..., :1] < 0, -q, q)


def quat_to_rotmat(q):
    """Rotation matrix R(q) (body -> world), shape (..., 3, 3)."""
    r = rotmat_components(*unstack(q))
    return jnp.stack(r, axis=-1).reshape(q.shape[:-1] + (3, 3))


def quat_rotate(q, v):
    """Rotate body-frame vectors v (..., 3) into the world frame: R(q) v."""
    return jnp.einsum("...ij,...j->...i", quat_to_rotmat(q), v)


def rotmat_to_quat(R):
    """Unit quaternion (q0 >= 0) of a rotation matrix (..., 3, 3), branch-free."""
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Magnitudes from the diagonal, signs from the off-diagonal (robust for all angles).
    w = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 + m00 + m11 + m22))
    x = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 + m00 - m11 - m22))
    y = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 - m00 + m11 - m22))
    z = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 - m00 - m11 + m22))
    x = jnp.copysign(x, R[..., 2, 1] - R[..., 1, 2])
    y = jnp.copysign(y, R[..., 0, 2] - R[..., 2, 0])
    z = jnp.copysign(z, R[..., 1, 0] - R[..., 0, 1])
    return quat_normalize(jnp.stack([w, x, y, z], axis=-1))


def quat_from_axis_angle(axis, angle):
    """Quaternion of a rotation by ``angle`` (rad) about ``axis`` (..., 3), q0 >= 0."""
    axis = jnp.asarray(axis)
    angle = jnp.asarray(angle)
    n = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * angle[..., None]
    q = jnp.concatenate([jnp.cos(half), jnp.sin(half) * n], axis=-1)
    return quat_canonical(q)


def quat_from_euler(roll, pitch, yaw):
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll); angles in rad."""
    cr, sr = jnp.cos(roll / 2), jnp.sin(roll / 2)
    cp, sp = jnp.cos(pitch / 2), jnp.sin(pitch / 2)
    cy, sy = jnp.cos(yaw / 2), jnp.sin(yaw / 2)
    q = jnp.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )
    return quat_canonical(q)


def euler_from_quat(q):
    """(roll, pitch, yaw) in rad, shape (..., 3), for plotting (ZYX convention)."""
    q0, q1, q2, q3 = unstack(q)
    roll = jnp.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    pitch = jnp.arcsin(jnp.clip(2 * (q0 * q2 - q1 * q3), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return jnp.stack([roll, pitch, yaw], axis=-1)
