"""Continuous-time multicopter model of docs/model.md (source eqs. 1.36-1.40).

State x = [p (3), q (4, w-x-y-z), v (3), w (3)] (+ rotor speeds (n) with motor dynamics):
p is the centre-of-mass position in the world frame B0 (m), q rotates body -> world, v
is the velocity of the centre of mass in the BODY frame B1 (m/s), w the body rates in B1
(rad/s). Input u: rotor speeds (rad/s), or commanded rotor speeds with motor dynamics.

    dp/dt = R(q) v                                                          (1.36)
    m (dv/dt + w x v) = R(q)^T (0, 0, -m g) + (0, 0, sum F_i) - C v          (1.37)
    dq/dt = 1/2 q ⊗ (0, w)                                                  (1.38)
    J dw/dt + w x (J w) + (w x e_z) I_M sum s_i w_i = tau - e_z I_M sum s_i dw_i/dt
    tau_m dw_i/dt = w_cmd,i - w_i         (motor dynamics only; otherwise w_i = u_i;
                                           tau_m = motor_tau rising, motor_tau_down falling)

with F_i = k_T w_i^2, tau = sum_i r_i x (0, 0, F_i) + (0, 0, -sum s_i k_drag w_i^2),
r_i = d (cos a_i, sin a_i, 0), and C = diag(body_drag). Rotor speeds are clipped to
[omega_min, omega_max] (actuator saturation). The rotor-acceleration reaction (source
error 5) is included when motor dynamics is on and vanishes otherwise (w_i constant over
a step).

Beyond the seed (docs/model.md, "Beyond the seed"), each behind a static switch of
the parameters or a keyword, so that when off the equations above run unchanged, bit for
bit and at the same cost: wind (world frame, m/s; it enters through the body airspeed
v_a = v - R^T w_wind, on which the linear body drag then acts), the aerodynamic terms
of RotorPy 3.0 (``aero``: parasitic drag, rotor drag, blade flapping, translational lift,
from each hub's airspeed v_i = v_a + w x r_i), products of inertia (``full_inertia``),
ground effect (``ground_effect``, :func:`ground_effect_ratio`) and an external wrench (a
world-frame force at the centre of mass, a body-frame torque).

The physics is written once, on tuples of same-shaped arrays (structure of arrays), so the
same code serves a single drone, NumPy-style broadcasting over a batch, ``jax.vmap``, and
the batch-last layout of :func:`quadjax.rollout`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from quadjax.params import ModelTerms, QuadParams
from quadjax.rotations import quat_mul_components, quat_to_rotmat, rotmat_components, unstack

__all__ = [
    "Coefficients",
    "Forcing",
    "GROUND_EFFECT_MIN_HEIGHT",
    "Model",
    "ground_effect_ratio",
    "coefficients",
    "dynamics",
    "allocation_matrix",
    "wrench_to_omega",
    "hover_omega",
    "hover_state",
    "world_velocity",
    "specific_force",
    "check_inputs",
    "POS",
    "QUAT",
    "VEL_BODY",
    "RATE",
    "MOTOR",
    "STATE_SIZE",
]

# The state vector's layout, x[..., 0:13] (docs/model.md): read it through these.
POS = slice(0, 3)
"""Position of the centre of mass in the world frame (z up), m."""
QUAT = slice(3, 7)
"""Attitude, the unit quaternion (w, x, y, z) turning body vectors into world vectors."""
VEL_BODY = slice(7, 10)
"""Velocity of the centre of mass **in the body frame**, m/s; world frame:
:func:`world_velocity`."""
VEL = VEL_BODY
"""The same slice as :data:`VEL_BODY` (its earlier name)."""
RATE = slice(10, 13)
"""Angular rate in the body frame, rad/s."""
MOTOR = slice(13, None)
"""Rotor speeds, rad/s: present only with motor dynamics (a 13 + n state)."""
STATE_SIZE = 13
"""Entries of the rigid-body state (without rotor speeds)."""


GROUND_EFFECT_MIN_HEIGHT = 0.5
"""Clip of the rotor height in :func:`ground_effect_ratio`, in rotor radii: below it the
ratio stays at its value there, 4/3 (the Cheeseman-Bennett form diverges at 1/4 radius
and was fitted for heights above about half a radius)."""


Model = ModelTerms
"""Which terms the equations of motion carry (:attr:`QuadParams.model_terms`)."""


class Forcing(NamedTuple):
    """Inputs from the surroundings, held over a step: each a 3-tuple of components or None.

    ``wind``: air velocity in the world frame, m/s. ``ext_force``: force at the centre of
    mass in the world frame, N. ``ext_torque``: torque in the body frame, N m.
    """

    wind: tuple | None = None
    ext_force: tuple | None = None
    ext_torque: tuple | None = None


NO_FORCING = Forcing()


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
    inv_motor_tau_down: jax.Array | None
    omega_min: jax.Array
    omega_max: jax.Array
    rotor_x: tuple | None = None  # per rotor: hub position d cos a_i, m (aero, ground)
    rotor_y: tuple | None = None  # per rotor: hub position d sin a_i, m
    hub_rows: tuple | None = None  # per moment: (1, x, y, xx, xy, yy) of each hub
    hub_sums: tuple | None = None  # sums over hubs: (x, y, xx, xy, yy, x r^2, y r^2)
    products: tuple | None = None  # (Ixy, Ixz, Iyz) (full inertia)
    inv_inertia_full: tuple | None = None  # J^-1 entries (00, 01, 02, 11, 12, 22)
    parasitic: tuple | None = None  # (c_Dx, c_Dy, c_Dz), N/(m/s)^2 (aero)
    k_d: jax.Array | None = None  # rotor drag, in-plane, kg/rad
    k_z: jax.Array | None = None  # rotor drag, axial (induced inflow), kg/rad
    k_flap: jax.Array | None = None
    k_lift: jax.Array | None = None
    rotor_radius: jax.Array | None = None  # m (ground effect)
    ground_height: jax.Array | None = None  # m


def _symmetric_inverse(J: tuple, P: tuple) -> tuple:
    """Entries (00, 01, 02, 11, 12, 22) of the inverse of a symmetric 3x3 matrix."""
    Ixx, Iyy, Izz = J
    Ixy, Ixz, Iyz = P
    c00 = Iyy * Izz - Iyz * Iyz
    c01 = Ixz * Iyz - Ixy * Izz
    c02 = Ixy * Iyz - Ixz * Iyy
    c11 = Ixx * Izz - Ixz * Ixz
    c12 = Ixy * Ixz - Ixx * Iyz
    c22 = Ixx * Iyy - Ixy * Ixy
    inv_det = 1.0 / (Ixx * c00 + Ixy * c01 + Ixz * c02)
    return tuple(cij * inv_det for cij in (c00, c01, c02, c11, c12, c22))


def coefficients(params: QuadParams) -> Coefficients:
    """Derive the coefficients of the equations of motion from physical parameters."""
    n = params.num_rotors
    d = params.arm_length
    cos_a = jnp.cos(params.rotor_angles)
    sin_a = jnp.sin(params.rotor_angles)
    inv_m = 1.0 / params.mass
    J = tuple(params.inertia[..., k] for k in range(3))
    extra = {}
    if params.aero or params.ground_effect:
        rx = tuple(d * cos_a[..., i] for i in range(n))
        ry = tuple(d * sin_a[..., i] for i in range(n))
        extra["rotor_x"], extra["rotor_y"] = rx, ry
    if params.aero:  # the closed form of :func:`_aero`
        one = tuple(jnp.ones_like(a) for a in rx)
        xx = tuple(a * a for a in rx)
        xy = tuple(a * b for a, b in zip(rx, ry, strict=True))
        yy = tuple(b * b for b in ry)
        extra["hub_rows"] = (one, rx, ry, xx, xy, yy)
        r2 = tuple(a + b for a, b in zip(xx, yy, strict=True))
        extra["hub_sums"] = tuple(
            sum(row)
            for row in (
                rx,
                ry,
                xx,
                xy,
                yy,
                tuple(a * b for a, b in zip(rx, r2, strict=True)),
                tuple(b * q for b, q in zip(ry, r2, strict=True)),
            )
        )
    if params.full_inertia:
        P = tuple(params.products_of_inertia[..., k] for k in range(3))
        extra["products"] = P
        extra["inv_inertia_full"] = _symmetric_inverse(J, P)
    if params.aero:
        extra["parasitic"] = tuple(params.parasitic_drag[..., k] for k in range(3))
        extra["k_d"] = params.rotor_drag[..., 0]
        extra["k_z"] = params.rotor_drag[..., 1]
        extra["k_flap"] = params.k_flap
        extra["k_lift"] = params.k_lift
    if params.ground_effect:
        extra["rotor_radius"] = params.rotor_radius
        extra["ground_height"] = params.ground_height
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
        inv_motor_tau_down=None if params.motor_tau_down is None else 1.0 / params.motor_tau_down,
        omega_min=params.omega_min,
        omega_max=params.omega_max,
        **extra,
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


def rotor_wrench(speeds, c: Coefficients, hub_moments: bool = False):
    """Thrust acceleration, torques and rotor angular momentum from rotor speeds.

    Args:
        speeds: rotor speeds (..., n), rad/s, rotor axis last.
        c: coefficients from :func:`coefficients`.
        hub_moments: also return the speed-weighted hub moments sum_i w_i (1, x_i, y_i,
            x_i^2, x_i y_i, y_i^2) (the aerodynamic terms' closed form, :func:`_aero`).

    Returns:
        ``(F/m, tau_x, tau_y, tau_z, h)``, each of the batch shape, with
        h = I_M sum s_i w_i the rotors' angular momentum along body z; then the six hub
        moments if asked.

    With one parameter set for the whole batch this is one small matrix product: XLA
    keeps its (5, batch) result in memory instead of re-deriving it inside every fused
    state-component kernel, which is what makes large batches fast on a CPU.
    """
    n = speeds.shape[-1]
    sq = speeds * speeds
    kt = (c.k_thrust * c.inv_mass,) * n
    rows = (kt, c.moment_x, c.moment_y, c.moment_z)
    linear = (c.spin_inertia, *(c.hub_rows if hub_moments else ()))
    if all(jnp.ndim(k) == 0 for row in (*rows, *linear) for k in row):
        zeros = (jnp.zeros((), dtype=speeds.dtype),) * n
        mixer = jnp.stack(
            [jnp.stack(row + zeros) for row in rows] + [jnp.stack(zeros + r) for r in linear]
        ).astype(speeds.dtype)
        feats = jnp.concatenate([sq, speeds], axis=-1)
        w = jnp.einsum("kj,...j->k...", mixer, feats)
        return tuple(w[k] for k in range(len(rows) + len(linear)))
    # Per-vehicle coefficients (a batch of parameter sets): plain elementwise sums.
    out = [sum(k * sq[..., i] for i, k in enumerate(row)) for row in rows]
    out += [sum(k * speeds[..., i] for i, k in enumerate(row)) for row in linear]
    return tuple(out)


def ground_effect_ratio(height, rotor_radius):
    """Thrust in ground effect over thrust out of it (Cheeseman & Bennett 1955).

    ``1 / (1 - (R_p / (4 z))^2)`` for a rotor of radius ``R_p`` at height ``z`` above the
    ground plane, with ``z`` clipped below at :data:`GROUND_EFFECT_MIN_HEIGHT` radii (the
    ratio there: 4/3). Tends to 1 far from the ground (1.0006 at 10 radii).
    """
    z = jnp.maximum(height, GROUND_EFFECT_MIN_HEIGHT * rotor_radius)
    s = rotor_radius / (4.0 * z)
    return 1.0 / (1.0 - s * s)


def to_body(r, vec):
    """R^T vec for a world-frame 3-tuple, with ``r`` the 9 components of R (row-major)."""
    x, y, z = vec
    return (
        r[0] * x + r[3] * y + r[6] * z,
        r[1] * x + r[4] * y + r[7] * z,
        r[2] * x + r[5] * y + r[8] * z,
    )


def _safe_norm(x, y, z):
    """|(x, y, z)| with a zero (not NaN) gradient at the origin."""
    sq = x * x + y * y + z * z
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def airspeed(r, v, forcing: Forcing):
    """Body-frame airspeed v_a = v - R^T w_wind (``v`` itself without wind)."""
    if forcing.wind is None:
        return v
    return tuple(a - b for a, b in zip(v, to_body(r, forcing.wind), strict=True))


def _aero(va, w, hub, c: Coefficients):
    """The rotors' aerodynamic force and moment in closed form (ground effect apart).

    Each hub's airspeed v_i = v_a + w x r_i is linear in the hub position r_i = (x_i,
    y_i, 0), so the sums over rotors of the H-force, flapping and translational lift and
    their moments r_i x F_i need only the speed-weighted hub moments ``hub`` = sum_i w_i
    (1, x_i, y_i, x_i^2, x_i y_i, y_i^2) (one matrix product with the mixer) and the
    fixed sums of the hub positions: O(1) work per drone for any rotor count.
    """
    vx, vy, vz = va
    wx, wy, wz = w
    s0, sx, sy, sxx, sxy, syy = hub
    kd, kz, kf = c.k_d, c.k_z, c.k_flap
    # H-force -w_i diag(kd, kd, kz) v_i, summed, and its moment sum r_i x H_i
    fx = -kd * (vx * s0 - wz * sy)
    fy = -kd * (vy * s0 + wz * sx)
    fz = -kz * (vz * s0 + wx * sy - wy * sx)
    mx = -kz * (vz * sy + wx * syy - wy * sxy)
    my = kz * (vz * sx + wx * sxy - wy * sxx)
    mz = kd * (vx * sy - wz * syy) - kd * (vy * sx + wz * sxx)
    # flapping -k_flap w_i (v_i,y, -v_i,x, 0)
    mx = mx - kf * (vy * s0 + wz * sx)
    my = my + kf * (vx * s0 - wz * sy)
    # translational lift k_lift |v_i,xy|^2 = k_lift (a + b y_i + e x_i + g r_i^2)
    cx, cy, cxx, cxy, cyy, cxr, cyr = c.hub_sums
    n = len(c.rotor_x)
    a = vx * vx + vy * vy
    b = -2.0 * vx * wz
    e = 2.0 * vy * wz
    g = wz * wz
    kl = c.k_lift
    fz = fz + kl * (n * a + b * cy + e * cx + g * (cxx + cyy))
    mx = mx + kl * (a * cy + b * cyy + e * cxy + g * cyr)
    my = my - kl * (a * cx + b * cxy + e * cxx + g * cxr)
    return [fx, fy, fz], [mx, my, mz]


def _ground_effect(p, r, va, w, speeds, c: Coefficients, aero: bool):
    """The ground effect's extra thrust and its moments: ``(f_z, m_x, m_y)``, body frame.

    Each rotor's thrust (with translational lift when ``aero``) grows by its own factor
    :func:`ground_effect_ratio` of its hub's height over the plane, p_z + (R r_i)_z. The
    rotors are an axis of (..., n) arrays, and with one parameter set the three sums over
    them are one small matrix product, as in :func:`rotor_wrench`: XLA keeps the result
    in memory instead of re-deriving it inside every fused state-component kernel.
    """
    rx, ry = jnp.stack(c.rotor_x, axis=-1), jnp.stack(c.rotor_y, axis=-1)

    def per_rotor(a):  # a batch quantity against the rotor axis
        return jnp.asarray(a)[..., None]

    z = per_rotor(p[2]) + per_rotor(r[6]) * rx + per_rotor(r[7]) * ry
    ratio = ground_effect_ratio(z - per_rotor(c.ground_height), per_rotor(c.rotor_radius))
    load = per_rotor(c.k_thrust) * speeds * speeds
    if aero:  # translational lift k_lift |v_i,xy|^2 of the hub airspeed v_a + w x r_i
        vix = per_rotor(va[0]) - per_rotor(w[2]) * ry
        viy = per_rotor(va[1]) + per_rotor(w[2]) * rx
        load = load + per_rotor(c.k_lift) * (vix * vix + viy * viy)
    extra = (ratio - 1.0) * load
    if rx.ndim == 1:  # one parameter set: sum_i (1, y_i, -x_i) extra_i as a product
        rows = jnp.stack([jnp.ones_like(rx), ry, -rx]).astype(extra.dtype)
        fz, mx, my = jnp.einsum("kj,...j->k...", rows, extra)
        return fz, mx, my
    return extra.sum(-1), (extra * ry).sum(-1), -(extra * rx).sum(-1)


def extra_wrench(p, r, va, w, speeds, c: Coefficients, model: Model, forcing: Forcing, hub=None):
    """Body force and torque beyond the seed's rotor thrust and drag torque.

    Aerodynamics (RotorPy 3.0's ``compute_body_wrench``, aero on), ground effect and the
    external wrench, as 3-tuples in the body frame (N, N m); ``None`` when all are off.

    Args:
        p: position components (world, m); r: the 9 components of R(q); va: body
            airspeed; w: body rates; speeds: rotor speeds (..., n), rad/s; hub: the
            hub moments of :func:`rotor_wrench` (aero without ground effect).
    """
    rotors = model.aero or model.ground_effect
    if not (rotors or forcing.ext_force is not None or forcing.ext_torque is not None):
        return None
    zero = jnp.zeros_like(va[0])
    f = [zero, zero, zero]
    m = [zero, zero, zero]
    if model.aero:
        if hub is None:
            hub = rotor_wrench(speeds, c, hub_moments=True)[5:]
        f, m = _aero(va, w, hub, c)
    if model.ground_effect:
        fz, mx, my = _ground_effect(p, r, va, w, speeds, c, model.aero)
        f[2], m[0], m[1] = f[2] + fz, m[0] + mx, m[1] + my
    if model.aero:
        speed = _safe_norm(*va)
        f = [fk - speed * cd * vk for fk, cd, vk in zip(f, c.parasitic, va, strict=True)]
    if forcing.ext_force is not None:
        f = [a + b for a, b in zip(f, to_body(r, forcing.ext_force), strict=True)]
    if forcing.ext_torque is not None:
        m = [a + b for a, b in zip(m, forcing.ext_torque, strict=True)]
    return tuple(f), tuple(m)


def rotor_speeds(rotor, command, c: Coefficients, motor_dynamics: bool):
    """Rotor speeds (..., n) acting now and their accelerations (a tuple, or empty).

    Commands are clipped to the motor limits; with motor dynamics the speeds are the
    state's and follow the commands with the first-order lag: time constant
    ``motor_tau`` while a rotor spins up, ``motor_tau_down`` while it spins down.
    """
    lo = jnp.asarray(c.omega_min)[..., None]
    hi = jnp.asarray(c.omega_max)[..., None]
    cmd = jnp.clip(command, lo, hi)
    if motor_dynamics and c.inv_motor_tau_down is None:
        domega = tuple((cmd[..., i] - wi) * c.inv_motor_tau for i, wi in enumerate(rotor))
        return jnp.stack(rotor, axis=-1), domega
    if motor_dynamics:
        up, down = c.inv_motor_tau, c.inv_motor_tau_down
        domega = tuple(
            (cmd[..., i] - wi) * jnp.where(cmd[..., i] > wi, up, down)
            for i, wi in enumerate(rotor)
        )
        return jnp.stack(rotor, axis=-1), domega
    return cmd, ()


def _angular_acceleration(w, tau, h_rot, c: Coefficients, full_inertia: bool):
    """J dw = tau - w x (J w) - (w x e_z) h_rot, solved for dw (w x e_z = (wy, -wx, 0))."""
    wx, wy, wz = w
    tau_x, tau_y, tau_z = tau
    Ixx, Iyy, Izz = c.inertia
    if not full_inertia:
        iIxx, iIyy, iIzz = c.inv_inertia
        return (
            (tau_x - (Izz - Iyy) * wy * wz - wy * h_rot) * iIxx,
            (tau_y - (Ixx - Izz) * wz * wx + wx * h_rot) * iIyy,
            (tau_z - (Iyy - Ixx) * wx * wy) * iIzz,
        )
    Ixy, Ixz, Iyz = c.products
    jx = Ixx * wx + Ixy * wy + Ixz * wz
    jy = Ixy * wx + Iyy * wy + Iyz * wz
    jz = Ixz * wx + Iyz * wy + Izz * wz
    r0 = tau_x - (wy * jz - wz * jy) - wy * h_rot
    r1 = tau_y - (wz * jx - wx * jz) + wx * h_rot
    r2 = tau_z - (wx * jy - wy * jx)
    a00, a01, a02, a11, a12, a22 = c.inv_inertia_full
    return (
        a00 * r0 + a01 * r1 + a02 * r2,
        a01 * r0 + a11 * r1 + a12 * r2,
        a02 * r0 + a12 * r1 + a22 * r2,
    )


def kinetics(p, q, v, w, rotor, command, c: Coefficients, model: Model, forcing=NO_FORCING):
    """Body-frame accelerations (1.37, 1.39) and rotor accelerations.

    Args:
        p: position components (tuple of arrays), m (used by the ground effect only).
        q: quaternion components (tuple of arrays).
        v: body velocity components (tuple of arrays), m/s.
        w: body rate components (tuple of arrays), rad/s.
        rotor: tuple of rotor speeds in the state (motor dynamics) or ``None``.
        command: rotor speed inputs (..., n), rad/s, clipped to the motor limits here.
        c: coefficients from :func:`coefficients`.
        model: the static switches (:class:`Model`).
        forcing: wind and external wrench (:class:`Forcing`), held over the step.

    Returns:
        (dv, dw, domega): 3-tuple, 3-tuple, and a tuple of rotor accelerations (empty
        without motor dynamics).
    """
    speeds, domega = rotor_speeds(rotor, command, c, model.motor_dynamics)
    thrust_acc, tau_x, tau_y, tau_z, h_rot, *hub = rotor_wrench(speeds, c, model.aero)
    if model.motor_dynamics:
        tau_z = tau_z - sum(k * a for k, a in zip(c.spin_inertia, domega, strict=True))

    r = rotmat_components(*q)
    va = airspeed(r, v, forcing)
    vx, vy, vz = v
    wx, wy, wz = w
    # Gravity in the body frame: R^T (0, 0, -g) = -g * (third row of R).
    r20, r21, r22 = r[6:9]
    g = c.gravity
    cx, cy, cz = c.drag_over_mass
    dv = (
        -(wy * vz - wz * vy) - g * r20 - cx * va[0],
        -(wz * vx - wx * vz) - g * r21 - cy * va[1],
        -(wx * vy - wy * vx) - g * r22 - cz * va[2] + thrust_acc,
    )
    tau = (tau_x, tau_y, tau_z)
    extra = extra_wrench(p, r, va, w, speeds, c, model, forcing, tuple(hub) or None)
    if extra is not None:
        f, m = extra
        dv = tuple(a + fk * c.inv_mass for a, fk in zip(dv, f, strict=True))
        tau = tuple(a + mk for a, mk in zip(tau, m, strict=True))
    dw = _angular_acceleration(w, tau, h_rot, c, model.full_inertia)
    return dv, dw, domega


def split_state(xs: tuple, n_rotor_states: int):
    """Split a state tuple into (p, q, v, w, rotor) tuples."""
    rotor = tuple(xs[13 : 13 + n_rotor_states]) if n_rotor_states else None
    return xs[0:3], xs[3:7], xs[7:10], xs[10:13], rotor


def rhs_components(xs: tuple, us, c: Coefficients, model: Model, forcing=NO_FORCING) -> tuple:
    """Time derivative of a state tuple (structure-of-arrays form of :func:`dynamics`).

    ``xs`` is a tuple of state components, ``us`` the input array (..., n).
    """
    p, q, v, w, rotor = split_state(xs, us.shape[-1] if model.motor_dynamics else 0)
    dp, dq = kinematics(q, v, w)
    dv, dw, domega = kinetics(p, q, v, w, rotor, us, c, model, forcing)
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


FORCING_FRAMES = {"wind": "world, m/s", "ext_force": "world, N", "ext_torque": "body, N m"}


def check_forcing(batch: tuple, **fields) -> None:
    """Raise ``ValueError`` naming a wind or wrench whose shape does not fit ``batch``.

    Each must be (..., 3) with a batch part that broadcasts into ``batch`` (it may not
    enlarge it).
    """
    for name, value in fields.items():
        if value is None:
            continue
        shape = jnp.shape(value)
        ok = len(shape) >= 1 and shape[-1] == 3
        if ok:
            try:
                ok = jnp.broadcast_shapes(shape[:-1], batch) == tuple(batch)
            except ValueError:
                ok = False
        if not ok:
            raise ValueError(
                f"{name}: expected shape (..., 3) ({FORCING_FRAMES[name]}) broadcasting with"
                f" the batch {tuple(batch)}, got {shape}"
            )


def forcing_components(wind=None, ext_force=None, ext_torque=None, dtype=None) -> Forcing:
    """A :class:`Forcing` of component tuples from (..., 3) arrays (or None)."""

    def comps(a):
        return None if a is None else unstack(jnp.asarray(a, dtype))

    return Forcing(comps(wind), comps(ext_force), comps(ext_torque))


def pack(xs: tuple):
    """Inverse of :func:`~quadjax.rotations.unstack` (components broadcast to one shape)."""
    shape = jnp.broadcast_shapes(*(jnp.shape(c) for c in xs))
    return jnp.stack([jnp.broadcast_to(c, shape) for c in xs], axis=-1)


def batch_of(x, u, params: QuadParams) -> tuple:
    """The broadcast batch shape of a state, an input and parameters."""
    return jnp.broadcast_shapes(jnp.shape(x)[:-1], jnp.shape(u)[:-1], params.batch_shape)


def dynamics(x, u, params: QuadParams, wind=None, ext_force=None, ext_torque=None):
    """Continuous-time state derivative xdot = f(x, u; params).

    Args:
        x: state (..., 13), or (..., 13 + n) with motor dynamics.
        u: rotor speeds (..., n) in rad/s (commands with motor dynamics).
        params: :class:`QuadParams` (batch shape broadcasting with x and u).
        wind: air velocity (..., 3), world frame, m/s (None: still air).
        ext_force: external force (..., 3) at the centre of mass, world frame, N.
        ext_torque: external torque (..., 3), body frame, N m.

    Returns:
        xdot with the broadcast batch shape and the state's last axis.
    """
    x = jnp.asarray(x)
    u = jnp.asarray(u)
    check_inputs(x, u, params)
    check_forcing(batch_of(x, u, params), wind=wind, ext_force=ext_force, ext_torque=ext_torque)
    c = coefficients(params)
    forcing = forcing_components(wind, ext_force, ext_torque, x.dtype)
    return pack(rhs_components(unstack(x), u, c, params.model_terms, forcing))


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


def specific_force(x, u, params: QuadParams, wind=None, ext_force=None):
    """What an accelerometer at the centre of mass reads: contact forces / m, body frame.

    The non-gravitational acceleration (..., 3) in m/s^2, in B1: ``dv/dt + w x v - R^T g``
    with g = (0, 0, -g): rotor thrust, drag, the aerodynamic terms and an external
    (contact) force. Level hover reads (0, 0, g); free fall reads 0. The rotor speeds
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
    model = params.model_terms
    forcing = forcing_components(wind, ext_force, None, x.dtype)
    vel = x[..., VEL]
    if forcing.wind is None and not (model.aero or model.ground_effect) and ext_force is None:
        drag = -params.body_drag * vel * inv_m
        return drag.at[..., 2].add(thrust_acc * inv_m[..., 0])
    xs = unstack(x)
    r = rotmat_components(*xs[QUAT])
    va = airspeed(r, xs[VEL], forcing)
    f, _ = extra_wrench(xs[0:3], r, va, xs[RATE], speeds, coefficients(params), model, forcing)
    acc = -params.body_drag * pack(va) * inv_m + pack(f) * inv_m
    return acc.at[..., 2].add(thrust_acc * inv_m[..., 0])
