"""The Crazyflie firmware's attitude and rate PID loops, as pure JAX, in SI units.

Structure and gains follow ``crazyflie-firmware`` (``src/modules/src/controller/
attitude_pid_controller.c``, ``pid.c``; gains in ``src/platform/interface/
platform_defaults_cf2.h``): per axis ``u = kp e + ki integral(e) + kd de/dt`` on the
error ``e`` (derivative of the error, integral clipped), the attitude loop producing rate
setpoints for the rate loop, and the rate loop's outputs added to the collective thrust
by the power distribution.

The firmware's rate-loop outputs are PWM counts (65536 counts = 60 g of thrust, total,
``motors.c``) and its errors are in degrees. :func:`firmware_rate_gains` converts them
into angular-acceleration gains through the Crazyflie 2.x's geometry (arm 0.046 m,
``THRUST2TORQUE`` 0.005964552 m, the legacy X power distribution ``m_i = T -+ roll/2 -+
pitch/2 +- yaw``) and its inertia, so the same loop flies any vehicle with the torque
``J_nominal (kp e + ki int e + kd de/dt)``: on the Crazyflie this is the firmware's loop.

The derivative passes a first-order low-pass (30 Hz by default): without the motors' lag
that filters it on the real vehicle, the firmware's derivative gain on an instantaneous
torque would make the 500 Hz loop unstable (a root at z = -1.6).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from quadjax.rotations import quat_to_rotmat

__all__ = [
    "CRAZYFLIE_FIRMWARE",
    "PIDState",
    "RateGains",
    "attitude_rate_setpoint",
    "firmware_rate_gains",
    "new_pid_state",
    "rate_pid",
]

CRAZYFLIE_FIRMWARE = {
    "rate_kp": (250.0, 250.0, 120.0),  # PWM counts per deg/s
    "rate_ki": (500.0, 500.0, 16.7),
    "rate_kd": (2.5, 2.5, 0.0),
    "rate_integration_limit": (33.3, 33.3, 166.7),  # deg
    "attitude_kp": (6.0, 6.0, 6.0),  # (deg/s) per deg
    "attitude_ki": (3.0, 3.0, 1.0),
    "attitude_integration_limit": (20.0, 20.0, 360.0),  # deg s
    "arm_length": 0.046,  # m (ARM_LENGTH)
    "thrust2torque": 0.005964552,  # m (THRUST2TORQUE)
    "full_thrust_g": 60.0,  # g of all four motors at 65536 counts (motors.c)
}
"""The Crazyflie 2.x firmware's PID gains and the constants that convert them to SI (the
inertia comes from the ``crazyflie_x`` preset, see :func:`firmware_rate_gains`)."""


class RateGains(NamedTuple):
    """Per-axis (x, y, z body) gains of the rate and attitude loops, SI units."""

    kp: tuple
    """Rate loop, angular acceleration per rate error, 1/s."""
    ki: tuple
    """Rate loop, per integrated rate error, 1/s^2."""
    kd: tuple
    """Rate loop, per rate-error derivative (dimensionless)."""
    integral_limit: tuple
    """Clip of the integrated rate error, rad."""
    attitude_kp: tuple
    """Attitude loop, rate setpoint per angle error, 1/s."""
    attitude_ki: tuple
    """Attitude loop, per integrated angle error, 1/s^2."""
    attitude_integral_limit: tuple
    """Clip of the integrated angle error, rad s."""
    d_cutoff_hz: float = 30.0
    """Cut-off of the derivative's first-order low-pass, Hz (0: unfiltered)."""


@functools.cache
def _crazyflie_inertia() -> tuple[float, ...]:
    """The ``crazyflie_x`` preset file's principal inertia, kg m^2, read once.

    The onboard loop asks for it at every physics sub-step it traces; plain floats, so it
    is callable while tracing.
    """
    from quadjax.resources import read_config

    return tuple(float(v) for v in read_config("params", "crazyflie_x")[0]["inertia"])


def firmware_rate_gains(fw: dict = CRAZYFLIE_FIRMWARE, inertia=None) -> RateGains:
    """The firmware's gains as angular-acceleration gains (see the module docstring).

    Args:
        fw: the firmware's gains and constants (:data:`CRAZYFLIE_FIRMWARE`).
        inertia: principal inertia (3,), kg m^2, that the gains are divided by; default
            the ``crazyflie_x`` preset's (the vehicle the firmware's gains were tuned on).
    """
    if inertia is None:
        inertia = _crazyflie_inertia()
    newton_per_count = fw["full_thrust_g"] * 9.81e-3 / 4.0 / 65536.0  # per motor
    # roll/pitch command c: each motor +-c/2 at +-arm/sqrt(2) -> torque sqrt(2) arm c N
    arm_torque = math.sqrt(2.0) * fw["arm_length"] * newton_per_count
    yaw_torque = 4.0 * fw["thrust2torque"] * newton_per_count
    per_count = np.array([arm_torque, arm_torque, yaw_torque]) / np.asarray(inertia, float)
    deg = 180.0 / math.pi
    kp = np.asarray(fw["rate_kp"]) * deg * per_count
    ki = np.asarray(fw["rate_ki"]) * deg * per_count
    kd = np.asarray(fw["rate_kd"]) * deg * per_count
    as_tuple = lambda a: tuple(float(v) for v in a)  # noqa: E731
    return RateGains(
        kp=as_tuple(kp),
        ki=as_tuple(ki),
        kd=as_tuple(kd),
        integral_limit=as_tuple(np.deg2rad(fw["rate_integration_limit"])),
        attitude_kp=as_tuple(fw["attitude_kp"]),
        attitude_ki=as_tuple(fw["attitude_ki"]),
        attitude_integral_limit=as_tuple(np.deg2rad(fw["attitude_integration_limit"])),
    )


class PIDState(NamedTuple):
    """The loops' memory for one drone."""

    integral: jnp.ndarray
    """Integrated rate error (3,), rad."""
    error: jnp.ndarray
    """Previous rate error (3,), rad/s."""
    derivative: jnp.ndarray
    """Filtered derivative of the rate error (3,), rad/s^2."""
    attitude_integral: jnp.ndarray
    """Integrated roll/pitch/yaw angle error (3,), rad s."""


def new_pid_state(rates, dtype) -> PIDState:
    """Loop memory at an episode's start (the first derivative sees no jump)."""
    z = jnp.zeros(3, dtype)
    return PIDState(z, -jnp.asarray(rates, dtype), z, z)


def rate_pid(state: PIDState, rate_cmd, rates, gains: RateGains, dt: float):
    """One tick of the rate loop: ``(new_state, angular acceleration (3,), rad/s^2)``."""
    kp, ki, kd = (jnp.asarray(g, rates.dtype) for g in (gains.kp, gains.ki, gains.kd))
    limit = jnp.asarray(gains.integral_limit, rates.dtype)
    e = rate_cmd - rates
    integral = jnp.clip(state.integral + e * dt, -limit, limit)
    raw = (e - state.error) / dt
    if gains.d_cutoff_hz > 0:
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * gains.d_cutoff_hz))
        derivative = state.derivative + alpha * (raw - state.derivative)
    else:
        derivative = raw
    accel = kp * e + ki * integral + kd * derivative
    return state._replace(integral=integral, error=e, derivative=derivative), accel


def euler_rpy(q):
    """Roll, pitch, yaw (ZYX Euler angles, rad) of a unit quaternion (w, x, y, z)."""
    R = quat_to_rotmat(q)
    roll = jnp.arctan2(R[2, 1], R[2, 2])
    pitch = jnp.arcsin(jnp.clip(-R[2, 0], -1.0, 1.0))
    yaw = jnp.arctan2(R[1, 0], R[0, 0])
    return jnp.stack([roll, pitch, yaw])


def attitude_rate_setpoint(state: PIDState, angles_cmd, yaw_rate_cmd, q, gains, dt):
    """The attitude loop: roll/pitch angle setpoints -> body-rate setpoints.

    As the firmware's rate mode for yaw, the yaw rate is commanded directly; roll and
    pitch errors pass a PI loop. Returns ``(new_state, rate setpoint (3,), rad/s)``.
    """
    rpy = euler_rpy(q)
    e = angles_cmd - rpy[:2]
    limit = jnp.asarray(gains.attitude_integral_limit[:2], q.dtype)
    integral = jnp.clip(state.attitude_integral[:2] + e * dt, -limit, limit)
    kp = jnp.asarray(gains.attitude_kp[:2], q.dtype)
    ki = jnp.asarray(gains.attitude_ki[:2], q.dtype)
    rates = jnp.concatenate([kp * e + ki * integral, yaw_rate_cmd[None]])
    full = state.attitude_integral.at[:2].set(integral)
    return state._replace(attitude_integral=full), rates
