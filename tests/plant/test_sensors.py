"""IMU, motion capture and the complementary filter of the environments."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.dynamics import hover_omega, hover_state
from quadjax.envs import QuadEnv
from quadjax.params import load_params
from quadjax.plant.sensors import (
    BMI088,
    ImuConfig,
    SensorConfig,
    new_sensor_state,
    read_imu,
    step_sensors,
)
from quadjax.schema import ConfigError
from quadjax.training.evaluation import baseline_action, evaluate

DT = 0.01
P = load_params("crazyflie_x")


def _allan_deviation(y, m):
    """Overlapping Allan deviation of samples ``y`` (T, ...) at cluster size ``m``."""
    c = np.cumsum(np.concatenate([np.zeros((1,) + y.shape[1:]), y]), axis=0)
    avg = (c[m:] - c[:-m]) / m
    d = avg[m:] - avg[:-m]
    return np.sqrt(0.5 * np.mean(d * d))


def _readings(imu, n, x=None, omega=None):
    x = hover_state(P) if x is None else x
    omega = hover_omega(P) if omega is None else omega
    z = jnp.zeros(3)
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    return jax.vmap(lambda k: read_imu(k, x, omega, P, imu, z, z, DT))(keys)


def test_imu_white_noise_matches_the_densities():
    imu = ImuConfig()  # the BMI088's
    gyro, accel = (np.asarray(v) for v in _readings(imu, 40000))
    sigma_g = BMI088["gyro_noise_density"] / math.sqrt(DT)
    sigma_a = BMI088["accel_noise_density"] / math.sqrt(DT)
    assert abs(gyro.std(axis=0) / sigma_g - 1).max() < 0.03
    assert abs((accel - [0, 0, P.gravity]).std(axis=0) / sigma_a - 1).max() < 0.03
    np.testing.assert_allclose(accel.mean(axis=0), [0, 0, P.gravity], atol=4 * sigma_a / 200)
    # the Allan deviation of white noise falls as N / sqrt(tau): slope -1/2
    for m in (1, 10, 100):
        adev = _allan_deviation(gyro, m)
        assert abs(adev / (BMI088["gyro_noise_density"] / math.sqrt(m * DT)) - 1) < 0.1


def _bias_run(imu, steps, drones):
    env = QuadEnv("hover", sensors={"imu": imu})
    x, u = hover_state(P), hover_omega(P)

    def one(key):
        s = new_sensor_state(jax.random.fold_in(key, 1), x, u, P, env.config.plant)

        def body(s, k):
            s = step_sensors(k, s, x, u, P, env.config.plant)
            return s, (s.gyro, s.gyro_bias)

        return jax.lax.scan(body, s, jax.random.split(key, steps))[1]

    return jax.vmap(one)(jax.random.split(jax.random.PRNGKey(3), drones))


def test_gyro_bias_random_walk_grows_as_its_density():
    walk = 0.01  # rad/s per sqrt(s)
    imu = {"gyro_noise_density": 0.0, "gyro_bias_walk": walk}
    gyro, bias = (np.asarray(v) for v in _bias_run(imu, 400, 2000))
    np.testing.assert_allclose(gyro, bias, atol=1e-7)  # no white noise: the bias itself
    t = DT * np.arange(1, 401)
    var = bias.var(axis=0).mean(axis=-1)  # over drones, then axes
    assert abs(var[-1] / (walk**2 * t[-1]) - 1) < 0.06
    assert abs(var[99] / (walk**2 * t[99]) - 1) < 0.06
    # Allan deviation of a random walk rises as K sqrt(tau / 3) (one drone's axes)
    adev = _allan_deviation(np.moveaxis(gyro, 1, 0).reshape(400, -1), 40)
    assert abs(adev / (walk * math.sqrt(40 * DT / 3)) - 1) < 0.1


def test_mounting_offset_reads_the_lever_arm_and_the_rotation():
    w = 8.0  # rad/s of yaw
    x = hover_state(P).at[12].set(w)
    quiet = {"gyro_noise_density": 0.0, "accel_noise_density": 0.0}
    imu = ImuConfig(**quiet, position=(0.05, 0.0, 0.0))
    gyro, accel = (np.asarray(v[0]) for v in _readings(imu, 1, x=x))
    # the yaw moment of hover speeds is zero and the rate is about a principal axis: w' = 0
    np.testing.assert_allclose(accel, [-(w**2) * 0.05, 0.0, P.gravity], atol=1e-4)
    np.testing.assert_allclose(gyro, [0, 0, w], atol=1e-6)
    turned = ImuConfig(**quiet, orientation_deg=(0.0, 0.0, 90.0))
    gyro, accel = (np.asarray(v[0]) for v in _readings(turned, 1, x=hover_state(P).at[10].set(1)))
    np.testing.assert_allclose(gyro, [0.0, -1.0, 0.0], atol=1e-6)  # body x is the IMU's -y
    np.testing.assert_allclose(accel, [0.0, 0.0, P.gravity], atol=1e-5)


def test_mocap_noise_latency_and_dropouts():
    env = QuadEnv(
        "hover",
        max_pos_error=100.0,
        sensors={"mocap": {"position_noise": 0.0, "attitude_noise": 0.0, "latency": [0.03, 0.03]}},
    )
    _, state = env.reset(jax.random.PRNGKey(0))
    xs, readings = [], []
    for i in range(6):
        state = env.step(jax.random.PRNGKey(i), state, jnp.full(4, 0.3)).state
        xs.append(np.asarray(state.x[0:7]))
        readings.append(np.asarray(state.plant.sensors.mocap))
    np.testing.assert_allclose(readings[5], xs[2], atol=1e-7)  # 3 periods old
    np.testing.assert_allclose(readings[4], xs[1], atol=1e-7)

    noisy = QuadEnv("hover", sensors={"mocap": {"position_noise": 0.002, "dropout": 0.25}})
    _, states = noisy.reset_batch(jax.random.PRNGKey(0), 2000)
    out = jax.vmap(noisy.step)(
        jax.random.split(jax.random.PRNGKey(1), 2000), states, jnp.zeros((2000, 4))
    )
    s = out.state.plant.sensors
    fresh = np.asarray(s.fresh)
    assert abs(fresh.mean() - 0.75) < 0.03
    err = np.asarray(s.mocap[:, 0:3] - out.state.x[:, 0:3])[fresh]
    assert abs(err.std() / 0.002 - 1) < 0.03
    np.testing.assert_array_equal(  # a dropped frame keeps the reading before it
        np.asarray(s.mocap)[~fresh], np.asarray(states.plant.sensors.mocap)[~fresh]
    )


@pytest.mark.slow
def test_the_estimator_tracks_the_state_and_learns_the_gyro_bias():
    bias = 0.0175  # rad/s: the BMI088's largest zero-rate offset
    env = QuadEnv("hover", sensors={"imu": {"gyro_bias": bias}})
    out = evaluate(env, baseline_action(env), 100, 0)
    truth = evaluate(QuadEnv("hover"), baseline_action(QuadEnv("hover")), 100, 0)
    # the geometric controller flying on the estimate hovers as on the true state
    assert abs(out["success"].mean() - truth["success"].mean()) <= 0.02
    ok = out["success"]
    assert np.median(out["final_pos_error"][ok]) < 0.005

    # the bias estimate converges (3 s of hover)
    env = QuadEnv("hover", p_at_target=1.0, sensors={"imu": {"gyro_bias": bias}})
    _, states = env.reset_batch(jax.random.PRNGKey(5), 128)
    act = jax.vmap(baseline_action(env), in_axes=(None, 0))

    def body(states, key):
        keys = jax.random.split(key, 128)
        return jax.vmap(env.step)(keys, states, act(None, states)).state, None

    states = jax.jit(
        lambda s: jax.lax.scan(body, s, jax.random.split(jax.random.PRNGKey(1), 300))
    )(states)[0]
    s = states.plant.sensors
    err = np.asarray(s.bias_estimate - s.gyro_bias)
    assert np.sqrt(np.mean(err**2)) < 0.1 * bias
    pos_err = np.asarray(s.position - states.x[:, 0:3])
    assert np.sqrt(np.mean(pos_err**2)) < 0.002


def test_sensor_observation_replaces_the_true_state():
    base = QuadEnv("hover", accel_obs=True)
    env = QuadEnv("hover", accel_obs=True, sensors={})
    assert env.observation_size == base.observation_size
    key = jax.random.PRNGKey(2)
    _, state = env.reset(key)
    out = env.step(key, state, jnp.zeros(4))
    true_obs = base.task.step(
        key,
        out.state._replace(plant=out.state.plant._replace(sensors=None)),
        jnp.zeros(4),
        base.config,
    )
    s = out.state.plant.sensors
    # position error from the estimate, accelerometer from the IMU
    np.testing.assert_allclose(out.obs[0:3], s.position - out.state.ref, atol=1e-6)
    np.testing.assert_allclose(out.obs[-3:], s.accel, atol=1e-6)
    assert not np.allclose(out.obs, true_obs.obs, atol=1e-6)
    np.testing.assert_allclose(out.obs, true_obs.obs, atol=0.2)  # close, not equal


@pytest.mark.parametrize(
    "options, name",
    [
        ({"imu": {"gyro_noise_density": -1.0}}, "sensors.imu.gyro_noise_density"),
        ({"imu": {"accel_bias_walk": -0.1}}, "sensors.imu.accel_bias_walk"),
        ({"mocap": {"latency": [0.02, 0.01]}}, "sensors.mocap.latency"),
        ({"mocap": {"dropout": 1.5}}, "sensors.mocap.dropout"),
        ({"imu": None}, "sensors"),
    ],
)
def test_bad_sensor_options_name_the_option(options, name):
    with pytest.raises((ConfigError, ValueError), match=name.replace(".", r"\.")):
        QuadEnv("hover", sensors=options)


def test_sensor_config_defaults_are_the_bmi088():
    cfg = SensorConfig()
    assert cfg.imu.gyro_noise_density == pytest.approx(0.014 * math.pi / 180)
    assert cfg.imu.accel_noise_density == pytest.approx(175e-6 * 9.80665)


@pytest.mark.parametrize("bandwidth", [15.0, 300.0, 1e4])
def test_the_estimator_is_stable_at_any_bandwidth_and_period(bandwidth):
    # The forward-Euler filter diverged once bandwidth x control_dt passed about 1 (the
    # default 15 rad/s at 0.1 s reached 5e26 in 100 steps); the exact gains do not.
    env = QuadEnv(
        "hover", control_dt=0.1, p_at_target=1.0, episode_seconds=10.0,
        sensors={"estimator": {"position_bandwidth": bandwidth}},
    )  # fmt: skip
    _, s = env.reset(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    worst = 0.0
    for i in range(100):
        out = step(jax.random.PRNGKey(i), s, jnp.zeros(4))
        s = out.state
        assert not bool(out.terminated), i
        worst = max(worst, float(jnp.max(jnp.abs(out.obs[:3]))))
    assert worst < 0.5  # bounded: the observed position error of a drone held still


def test_gains_reduce_to_the_continuous_ones_and_unstable_bias_gains_are_refused():
    from quadjax.plant.sensors import EstimatorConfig, estimator_gains

    est = EstimatorConfig()
    l_pos, l_vel, g = estimator_gains(est, 1e-4)
    w = est.position_bandwidth
    np.testing.assert_allclose([l_pos, l_vel, g], [2 * w * 1e-4, w * w * 1e-4, 4e-4], rtol=3e-3)
    with pytest.raises(ValueError, match=r"bias_gain: 100.0 is unstable at control_dt 0.1 s"):
        QuadEnv("hover", control_dt=0.1, sensors={"estimator": {"bias_gain": 100.0}})


def test_a_non_finite_estimate_ends_the_episode_and_never_reaches_the_policy():
    env = QuadEnv("hover", sensors={})
    _, s = env.reset(jax.random.PRNGKey(0))
    sensors = s.plant.sensors._replace(velocity=s.plant.sensors.velocity.at[0].set(jnp.inf))
    bad = s._replace(plant=s.plant._replace(sensors=sensors))
    out = env.step(jax.random.PRNGKey(1), bad, jnp.zeros(4))
    assert bool(out.terminated) and bool(out.metrics["nonfinite"])
    assert bool(jnp.all(jnp.isfinite(out.obs))) and bool(jnp.isfinite(out.reward))
    ok = env.step(jax.random.PRNGKey(1), s, jnp.zeros(4))
    assert not bool(ok.metrics["nonfinite"])
