"""Between the vehicle and the observation: an IMU, motion capture and a state estimator.

All of it is off by default (the task option ``sensors`` is None); then the episode state
carries nothing and a policy observes the true state, as before.

- **IMU** (:class:`ImuConfig`): gyroscope and accelerometer read once per control period,
  each with white noise of a given density (the discrete standard deviation is
  ``density / sqrt(control_dt)``), a bias that starts at a random turn-on value and
  drifts as a random walk of a given density (``bias += walk * sqrt(control_dt) * n``),
  and an optional mounting offset: the IMU at ``position`` in the body frame (it then
  reads the lever-arm terms ``dw/dt x r + w x (w x r)`` too) and rotated by
  ``orientation_deg``. The defaults are the Crazyflie 2.1's Bosch BMI088 (datasheet
  BST-BMI088-DS001, typical output noise density: gyroscope 0.014 deg/s/sqrt(Hz),
  accelerometer 175 ug/sqrt(Hz)); the datasheet gives no bias random walk, so it is 0
  unless set, and the turn-on biases are 0 (the Crazyflie calibrates its gyroscope
  before take-off).
- **Motion capture** (:class:`MocapConfig`): position and attitude of the body frame,
  with Gaussian noise (the attitude's as a small rotation), a latency drawn per episode
  (whole control periods) and dropouts (a lost frame keeps the last reading, and the
  estimator skips its correction).
- **Estimator** (:class:`EstimatorConfig`): a complementary filter in pure JAX.
  It predicts with the IMU (the gyroscope less its estimated bias turns the attitude,
  the accelerometer rotated to the world plus gravity moves position and velocity) and
  corrects with each fresh motion-capture frame: a second-order observer on position
  (natural frequency ``position_bandwidth``, critically damped) and a first-order pull of
  the attitude toward the measured one (rate ``attitude_gain``), whose integral is the
  gyroscope-bias estimate (rate ``bias_gain``), as Mahony's filter.

With ``sensors`` set, every task observes the estimate instead of the true state:
position, attitude, velocity and body rates (the gyroscope less its bias estimate), and
``accel_obs`` shows the accelerometer reading. Reward and termination still use the
true state (what the simulator knows).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from quadjax.controllers.tangent import quat_exp
from quadjax.dynamics import dynamics, specific_force
from quadjax.rotations import (
    quat_conjugate,
    quat_from_euler,
    quat_mul,
    quat_normalize,
    quat_to_rotmat,
)
from quadjax.schema import (
    Finite,
    NonNegative,
    Point,
    Positive,
    Probability,
    config_dataclass,
    section,
    triple,
    value_range,
)

__all__ = [
    "BMI088",
    "EstimatorConfig",
    "ImuConfig",
    "MocapConfig",
    "SensorConfig",
    "SensorState",
    "new_sensor_state",
    "observed_state",
    "read_imu",
    "step_sensors",
]

_DEG = math.pi / 180.0
_G0 = 9.80665

BMI088 = {
    "gyro_noise_density": 0.014 * _DEG,  # rad/s/sqrt(Hz) (0.014 deg/s/sqrt(Hz))
    "accel_noise_density": 175e-6 * _G0,  # m/s^2/sqrt(Hz) (175 ug/sqrt(Hz))
    "gyro_offset": 1.0 * _DEG,  # rad/s, zero-rate offset (+-1 deg/s)
    "accel_offset": 20e-3 * _G0,  # m/s^2, zero-g offset (+-20 mg)
}
"""The Bosch BMI088's typical noise densities and offsets (datasheet BST-BMI088-DS001),
in SI units: the IMU of the Crazyflie 2.1."""


@config_dataclass
class ImuConfig:
    """A 6-axis IMU read once per control period (defaults: the BMI088's noise)."""

    gyro_noise_density: NonNegative = BMI088["gyro_noise_density"]
    """Gyroscope white-noise density, rad/s/sqrt(Hz)."""
    gyro_bias_walk: NonNegative = 0.0
    """Gyroscope bias random walk, rad/s^2/sqrt(Hz) (rad/s per sqrt(s))."""
    gyro_bias: NonNegative = 0.0
    """Standard deviation of the gyroscope's turn-on bias per axis, rad/s (the BMI088's
    uncalibrated zero-rate offset is up to 1 deg/s = 0.0175 rad/s)."""
    accel_noise_density: NonNegative = BMI088["accel_noise_density"]
    """Accelerometer white-noise density, m/s^2/sqrt(Hz)."""
    accel_bias_walk: NonNegative = 0.0
    """Accelerometer bias random walk, m/s^3/sqrt(Hz) (m/s^2 per sqrt(s))."""
    accel_bias: NonNegative = 0.0
    """Standard deviation of the accelerometer's turn-on bias per axis, m/s^2 (the
    BMI088's zero-g offset is up to 20 mg = 0.196 m/s^2)."""
    position: Point = (0.0, 0.0, 0.0)
    """Where the IMU sits in the body frame, m (0: at the centre of mass)."""
    orientation_deg: triple(Finite) = (0.0, 0.0, 0.0)
    """Roll, pitch, yaw of the IMU's axes in the body frame, degrees (ZYX)."""


@config_dataclass
class MocapConfig:
    """A motion-capture system's pose of the body frame, one frame per control period."""

    position_noise: NonNegative = 5e-4
    """Standard deviation of the position noise per axis, m (sub-millimetre, as a
    well-calibrated Vicon or OptiTrack volume)."""
    attitude_noise: NonNegative = 0.005
    """Standard deviation of the attitude noise per axis, rad (a small rotation)."""
    latency: value_range(NonNegative) = (0.0, 0.0)
    """Age of the frame delivered, s, drawn uniformly per episode and rounded to whole
    control periods."""
    dropout: Probability = 0.0
    """Probability that a frame is lost (the last reading is kept)."""


@config_dataclass
class EstimatorConfig:
    """Gains of the complementary filter (IMU prediction, motion-capture correction)."""

    position_bandwidth: Positive = 15.0
    """Natural frequency of the position/velocity observer, rad/s (critically damped)."""
    attitude_gain: Positive = 4.0
    """Rate at which the attitude is pulled toward the motion capture's, 1/s."""
    bias_gain: NonNegative = 4.0
    """Integral gain of the gyroscope-bias estimate, 1/s^2 (0: no bias estimate); with
    the default attitude gain the attitude-bias loop is critically damped at 2 rad/s."""


ImuSection = section(ImuConfig)
MocapSection = section(MocapConfig)
EstimatorSection = section(EstimatorConfig)


@config_dataclass
class SensorConfig:
    """The sensors a policy observes through, and the estimator that fuses them."""

    imu: ImuSection = ImuConfig()
    """The IMU (:class:`ImuConfig`, default the BMI088)."""
    mocap: MocapSection = MocapConfig()
    """The motion capture (:class:`MocapConfig`)."""
    estimator: EstimatorSection = EstimatorConfig()
    """The complementary filter's gains (:class:`EstimatorConfig`)."""

    def __post_init__(self):
        if self.imu is None or self.mocap is None or self.estimator is None:
            raise ValueError(
                "sensors: the estimator needs an imu, a mocap and estimator gains (leave "
                "them out for the defaults); for the true state, drop the sensors option"
            )

    def mocap_steps(self, control_dt: float) -> int:
        """The longest motion-capture latency in control periods."""
        return int(round(self.mocap.latency[1] / control_dt))


SensorSection = section(SensorConfig)


class SensorState(NamedTuple):
    """One drone's sensors and estimate (all in SI units; frames as named)."""

    gyro: jax.Array
    """Last gyroscope reading (3, IMU frame, rad/s)."""
    accel: jax.Array
    """Last accelerometer reading (3, IMU frame, m/s^2)."""
    gyro_bias: jax.Array
    """The gyroscope's true bias now (3, IMU frame, rad/s)."""
    accel_bias: jax.Array
    """The accelerometer's true bias now (3, IMU frame, m/s^2)."""
    poses: jax.Array
    """True poses (position, quaternion) of the last K + 1 periods (K + 1, 7), newest
    first: the motion capture's latency reads from it."""
    mocap_delay: jax.Array
    """This episode's motion-capture latency in control periods (int32)."""
    mocap: jax.Array
    """Last motion-capture reading (7: position m, quaternion w, x, y, z)."""
    fresh: jax.Array
    """Whether the last frame arrived (False: dropped, ``mocap`` is an older one)."""
    position: jax.Array
    """Estimated position (3, world, m)."""
    velocity: jax.Array
    """Estimated velocity (3, world, m/s)."""
    quat: jax.Array
    """Estimated attitude (4, w, x, y, z; body to world)."""
    bias_estimate: jax.Array
    """Estimated gyroscope bias (3, body frame, rad/s)."""


def _mount_rotation(imu: ImuConfig, dtype):
    """R (3, 3) of the IMU frame in the body frame: v_body = R v_imu."""
    r, p, y = (a * _DEG for a in imu.orientation_deg)
    return quat_to_rotmat(quat_from_euler(*(jnp.asarray(a, dtype) for a in (r, p, y))))


def read_imu(key, x, omega, params, imu: ImuConfig, gyro_bias, accel_bias, dt):
    """One IMU reading ``(gyro, accel)`` in the IMU frame under rotor commands ``omega``.

    The gyroscope reads the body rates, the accelerometer the specific force at the IMU's
    position (:func:`~quadjax.dynamics.specific_force` at the centre of mass plus the
    lever-arm terms), both rotated into the IMU frame, plus bias and white noise of
    standard deviation ``density / sqrt(dt)``.
    """
    k_g, k_a = jax.random.split(key)
    dtype = x.dtype
    w = x[10:13]
    f = specific_force(x, omega, params)
    if any(imu.position):
        r = jnp.asarray(imu.position, dtype)
        w_dot = dynamics(x, omega, params)[10:13]
        f = f + jnp.cross(w_dot, r) + jnp.cross(w, jnp.cross(w, r))
    if any(imu.orientation_deg):
        m = _mount_rotation(imu, dtype)
        w, f = m.T @ w, m.T @ f
    root = 1.0 / math.sqrt(dt)
    gyro = w + gyro_bias + imu.gyro_noise_density * root * jax.random.normal(k_g, (3,), dtype)
    accel = f + accel_bias + imu.accel_noise_density * root * jax.random.normal(k_a, (3,), dtype)
    return gyro, accel


def _pose(x):
    return x[0:7]


def _read_mocap(key, poses, delay, mocap: MocapConfig):
    """A noisy pose ``delay`` periods old: position + N(0, s_p), attitude x exp(N(0, s_a))."""
    k_p, k_q = jax.random.split(key)
    pose = poses[delay]
    dtype = poses.dtype
    pos = pose[0:3] + mocap.position_noise * jax.random.normal(k_p, (3,), dtype)
    turn = quat_exp(mocap.attitude_noise * jax.random.normal(k_q, (3,), dtype))
    return jnp.concatenate([pos, quat_normalize(quat_mul(pose[3:7], turn))])


def new_sensor_state(key, x, omega, params, config) -> SensorState | None:
    """Sensors and estimate at an episode's start (None when ``config.sensors`` is None).

    The turn-on biases are drawn, the pose history is the start pose, and the estimator
    starts at the true pose and velocity (as after a motion-capture lock before take-off)
    with a zero bias estimate.
    """
    cfg = config.sensors
    if cfg is None:
        return None
    dtype = x.dtype
    k_gb, k_ab, k_imu, k_delay, k_mocap = jax.random.split(key, 5)
    imu = cfg.imu
    gyro_bias = imu.gyro_bias * jax.random.normal(k_gb, (3,), dtype)
    accel_bias = imu.accel_bias * jax.random.normal(k_ab, (3,), dtype)
    gyro, accel = read_imu(k_imu, x, omega, params, imu, gyro_bias, accel_bias, config.control_dt)
    steps = cfg.mocap_steps(config.control_dt)
    poses = jnp.broadcast_to(_pose(x), (steps + 1, 7))
    lo, hi = cfg.mocap.latency
    delay = jnp.round(jax.random.uniform(k_delay, (), dtype, lo, hi) / config.control_dt)
    delay = jnp.clip(delay.astype(jnp.int32), 0, steps)
    quat = x[3:7]
    return SensorState(
        gyro=gyro,
        accel=accel,
        gyro_bias=gyro_bias,
        accel_bias=accel_bias,
        poses=poses,
        mocap_delay=delay,
        mocap=_read_mocap(k_mocap, poses, delay, cfg.mocap),
        fresh=jnp.ones((), bool),
        position=x[0:3],
        velocity=quat_to_rotmat(quat) @ x[7:10],
        quat=quat,
        bias_estimate=jnp.zeros(3, dtype),
    )


def _body_readings(s: SensorState, imu: ImuConfig):
    """Gyroscope and accelerometer readings rotated into the body frame."""
    if any(imu.orientation_deg):
        m = _mount_rotation(imu, s.gyro.dtype)
        return m @ s.gyro, m @ s.accel
    return s.gyro, s.accel


def estimator_gains(est: EstimatorConfig, dt: float) -> tuple[float, float, float]:
    """The filter's per-update gains for a period ``dt``: stable for any bandwidth.

    Position and velocity: the discrete observer whose error has a double pole at
    ``r = exp(-position_bandwidth dt)``, the exact image of the critically damped
    continuous one (``l_pos = 1 - r^2``, ``l_vel = (1 - r)^2 / dt``; for small ``dt``
    these are the continuous gains ``2 w dt`` and ``w^2 dt``). Attitude: the exact
    first-order pull, ``1 - exp(-attitude_gain dt)``.
    """
    r = math.exp(-est.position_bandwidth * dt)
    return 1.0 - r * r, (1.0 - r) ** 2 / dt, 1.0 - math.exp(-est.attitude_gain * dt)


def check_estimator(est: EstimatorConfig, dt: float, where: str = "sensors.estimator"):
    """Refuse gains whose attitude-bias loop is unstable at the period ``dt``.

    The bias estimate integrates the attitude error; with the attitude gain ``g`` of
    :func:`estimator_gains` the loop is stable while ``bias_gain dt^2 < g``.

    Raises:
        ValueError: naming the bound.
    """
    g = estimator_gains(est, dt)[2]
    if est.bias_gain * dt * dt >= g:
        raise ValueError(
            f"{where}.bias_gain: {est.bias_gain} is unstable at control_dt {dt} s; it "
            f"must be below (1 - exp(-attitude_gain dt)) / dt^2 = {g / dt**2:.4g}"
        )


def _estimate(s: SensorState, cfg: SensorConfig, gravity, dt) -> SensorState:
    """One complementary-filter update from this period's IMU and motion-capture readings."""
    est = cfg.estimator
    gyro, accel = _body_readings(s, cfg.imu)
    rate = gyro - s.bias_estimate
    q = quat_normalize(quat_mul(s.quat, quat_exp(rate * dt)))
    acc = quat_to_rotmat(q) @ accel - jnp.asarray([0.0, 0.0, 1.0], accel.dtype) * gravity
    pos = s.position + s.velocity * dt + 0.5 * acc * dt * dt
    vel = s.velocity + acc * dt
    # Corrections from a fresh frame (a dropped frame corrects nothing).
    l_pos, l_vel, g_att = estimator_gains(est, dt)
    err = jnp.where(s.fresh, s.mocap[0:3] - pos, 0.0)
    pos = pos + l_pos * err
    vel = vel + l_vel * err
    q_err = quat_mul(quat_conjugate(q), s.mocap[3:7])
    # small-angle rotation vector of the error (Mahony's vector part, sign-safe)
    theta = jnp.where(s.fresh, 2.0 * jnp.sign(q_err[0] + 1e-12) * q_err[1:], 0.0)
    q = quat_normalize(quat_mul(q, quat_exp(g_att * theta)))
    bias = s.bias_estimate - est.bias_gain * dt * theta
    return s._replace(position=pos, velocity=vel, quat=q, bias_estimate=bias)


def step_sensors(key, s: SensorState, x, omega, params, config) -> SensorState:
    """The sensors' readings after a control period, and the estimator's update.

    ``x`` is the state at the period's end and ``omega`` the rotor commands flown over
    it. The biases drift first, then the IMU reads, the pose joins the history and the
    motion capture delivers (or drops) a frame; then the estimator updates.
    """
    cfg = config.sensors
    imu = cfg.imu
    dt = config.control_dt
    k_gw, k_aw, k_imu, k_drop, k_mocap = jax.random.split(key, 5)
    dtype = x.dtype
    root = math.sqrt(dt)
    gyro_bias = s.gyro_bias
    if imu.gyro_bias_walk > 0:
        gyro_bias = gyro_bias + imu.gyro_bias_walk * root * jax.random.normal(k_gw, (3,), dtype)
    accel_bias = s.accel_bias
    if imu.accel_bias_walk > 0:
        accel_bias = accel_bias + imu.accel_bias_walk * root * jax.random.normal(k_aw, (3,), dtype)
    gyro, accel = read_imu(k_imu, x, omega, params, imu, gyro_bias, accel_bias, dt)
    poses = jnp.concatenate([_pose(x)[None], s.poses[:-1]], axis=0)
    fresh = jax.random.uniform(k_drop, ()) >= cfg.mocap.dropout
    reading = _read_mocap(k_mocap, poses, s.mocap_delay, cfg.mocap)
    s = s._replace(
        gyro=gyro,
        accel=accel,
        gyro_bias=gyro_bias,
        accel_bias=accel_bias,
        poses=poses,
        mocap=jnp.where(fresh, reading, s.mocap),
        fresh=fresh,
    )
    return _estimate(s, cfg, params.gravity, dt)


def observed_state(plant, x, config):
    """The state a policy observes: the true ``x``, or the estimate with sensors.

    With sensors (``plant.sensors``): (estimated position, attitude, body-frame velocity,
    gyroscope less the bias estimate) in the layout of the simulator state (13,); rotor
    speeds, if the state has them, stay as they are.
    """
    s = plant.sensors
    if s is None:
        return x
    gyro, _ = _body_readings(s, config.sensors.imu)
    v_body = quat_to_rotmat(s.quat).T @ s.velocity
    head = jnp.concatenate([s.position, s.quat, v_body, gyro - s.bias_estimate])
    return jnp.concatenate([head, x[13:]])


def observed_accel(plant, x, params, config):
    """The accelerometer a policy observes (body frame, m/s^2).

    The IMU's reading with sensors, else the true specific force under the last rotor
    command.
    """
    if plant.sensors is None:
        return specific_force(x, plant.last_omega, params)
    return _body_readings(plant.sensors, config.sensors.imu)[1]
