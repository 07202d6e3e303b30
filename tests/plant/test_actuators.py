"""Latency, action history, motor noise, powertrain and battery of the environments."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.dynamics import hover_omega, hover_state
from quadjax.envs import QuadEnv
from quadjax.plant.actions import omega_to_command
from quadjax.plant.actuators import (
    CRAZYFLIE_THRUST_STAND,
    BatteryConfig,
    battery_current,
    crazyflie_power_fit,
    crazyflie_thrust_curve,
    hover_endurance,
    motor_thrust,
    open_circuit_voltage,
)
from quadjax.schema import ConfigError


def _fly(env, actions, state=None, key=0):
    """Step one drone through ``actions`` (T, n): the states after each step."""
    if state is None:
        _, state = env.reset(jax.random.PRNGKey(key))
        state = state._replace(x=hover_state(state.params, state.ref))

    def body(s, inp):
        k, a = inp
        out = env.step(k, s, a)
        return out.state, out.state

    keys = jax.random.split(jax.random.PRNGKey(key + 1), actions.shape[0])
    return jax.lax.scan(body, state, (keys, actions))[1]


def _pulse(n_act, steps=12, at=2):
    return jnp.zeros((steps, n_act)).at[at:].set(0.4)


def test_whole_step_latency_is_the_same_flight_with_the_actions_shifted():
    base = QuadEnv("hover", max_pos_error=10.0)
    late = QuadEnv("hover", max_pos_error=10.0, actuator={"latency": [0.02, 0.02]})
    a = _pulse(base.action_size)
    shifted = jnp.concatenate([jnp.zeros((2, a.shape[1])), a[:-2]])
    x_late = _fly(late, a).x
    np.testing.assert_allclose(x_late, _fly(base, shifted).x, rtol=1e-6, atol=1e-7)
    # and differs from the undelayed flight
    assert not np.allclose(x_late, _fly(base, a).x, atol=1e-5)


def test_fractional_latency_acts_at_the_sub_step():
    """Latency 15 ms at 100 Hz, 2 sub-steps: the new action reaches the second half-step."""
    env = QuadEnv("hover", max_pos_error=10.0, actuator={"latency": [0.015, 0.015]})
    a = _pulse(env.action_size, steps=4, at=0)
    omegas = _fly(env, a).plant.last_omega  # the last sub-step's command of each period
    hover = hover_omega(env.params)
    # step 0: old (hover) in both halves; step 1: t = 10 ms, the half at 15 ms gets it
    np.testing.assert_allclose(omegas[0], hover, rtol=1e-6)
    assert np.all(omegas[1] > hover * 1.1)
    base = QuadEnv("hover", max_pos_error=10.0, substeps=2)
    x_frac = _fly(env, a).x
    x_0 = _fly(base, a).x
    x_1 = _fly(QuadEnv("hover", max_pos_error=10.0, actuator={"latency": [0.01, 0.01]}), a).x
    x_2 = _fly(QuadEnv("hover", max_pos_error=10.0, actuator={"latency": [0.02, 0.02]}), a).x
    z = [float(v[-1, 2]) for v in (x_0, x_1, x_frac, x_2)]
    assert z[0] > z[1] > z[2] > z[3]  # the later the thrust, the lower after 40 ms


def test_latency_is_drawn_per_episode_within_its_range():
    env = QuadEnv("hover", actuator={"latency": [0.0, 0.03]})
    _, states = env.reset_batch(jax.random.PRNGKey(0), 2000)
    lat = np.asarray(states.plant.actuator.latency)
    assert lat.min() >= 0 and lat.max() <= 0.03
    assert abs(lat.mean() - 0.015) < 0.001 and lat.std() > 0.008
    assert states.plant.actuator.queue.shape == (2000, 4, 4)  # 3 steps of 10 ms + the newest


def test_action_history_observes_the_actions_before_the_last():
    env = QuadEnv("hover", actuator={"action_history": 3})
    assert env.observation_size == 22 + 3 * 4
    obs, state = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(obs[22:], 0.0)
    for i in range(4):
        out = env.step(jax.random.PRNGKey(i), state, jnp.full(4, 0.1 * (i + 1)))
        state = out.state
    # last action 0.4 in the main part, then 0.3, 0.2, 0.1 (newest first)
    np.testing.assert_allclose(out.obs[18:22], 0.4, rtol=1e-6)
    np.testing.assert_allclose(out.obs[22:].reshape(3, 4)[:, 0], [0.3, 0.2, 0.1], rtol=1e-6)


def test_motor_noise_has_the_configured_spread():
    sigma = 30.0
    env = QuadEnv("hover", actuator={"motor_noise": sigma})
    _, states = env.reset_batch(jax.random.PRNGKey(0), 4000)
    out = jax.vmap(env.step)(
        jax.random.split(jax.random.PRNGKey(1), 4000), states, jnp.zeros((4000, 4))
    )
    dev = np.asarray(out.state.plant.last_omega - states.plant.u_hover)
    assert abs(dev.std() / sigma - 1) < 0.03 and abs(dev.mean()) < 1.5
    # independent per rotor
    assert abs(np.corrcoef(dev[:, 0], dev[:, 1])[0, 1]) < 0.05
    # with motor dynamics the noise perturbs the rotor-speed state (as RotorPy)
    lag = QuadEnv("hover", params="crazyflie_x_lag", actuator={"motor_noise": sigma})
    _, s = lag.reset_batch(jax.random.PRNGKey(0), 4000)
    s = s._replace(x=jax.vmap(lambda p, r: hover_state(p, r))(s.params, s.ref))
    o = jax.vmap(lag.step)(jax.random.split(jax.random.PRNGKey(1), 4000), s, jnp.zeros((4000, 4)))
    dev = np.asarray(o.state.x[:, 13:] - s.x[:, 13:])
    assert abs(dev.std() / sigma - 1) < 0.05


def test_motor_noise_range_is_drawn_per_episode():
    env = QuadEnv("hover", actuator={"motor_noise": [10.0, 30.0]})
    _, states = env.reset_batch(jax.random.PRNGKey(0), 4000)
    level = np.asarray(states.plant.actuator.noise)
    assert level.min() >= 10.0 and level.max() <= 30.0 and abs(level.mean() - 20.0) < 0.5
    out = jax.vmap(env.step)(
        jax.random.split(jax.random.PRNGKey(1), 4000), states, jnp.zeros((4000, 4))
    )
    dev = np.asarray(out.state.plant.last_omega - states.plant.u_hover)
    # each drone's spread is its own episode's level: normalised, unit variance
    assert abs((dev / level[:, None]).std() - 1) < 0.03
    assert QuadEnv("hover", actuator={"motor_noise": 5.0}).config.plant.actuator.motor_noise == (
        5,
        5,
    )


def test_thrust_curve_and_power_fit_reproduce_the_thrust_stand():
    t = CRAZYFLIE_THRUST_STAND
    volts = t[:, 3] / 100 * t[:, 2]
    model_g = 4 * np.asarray(motor_thrust(jnp.asarray(volts), crazyflie_thrust_curve())) / 9.81e-3
    assert np.max(np.abs(model_g - t[:, 1])) < 2.0  # grams, of up to 57.9 g
    assert np.all(
        np.diff(np.asarray(motor_thrust(jnp.linspace(0.3, 4.2, 50), crazyflie_thrust_curve()))) > 0
    )
    idle, slope = crazyflie_power_fit()
    power = idle + slope * t[:, 1] * 9.81e-3
    measured = t[:, 0] * t[:, 2]
    assert np.max(np.abs(power - measured)[4:] / measured[4:]) < 0.05  # flight range


def test_battery_current_solves_the_power_balance():
    ocv, r = 3.9, 0.163
    current, volts = battery_current(jnp.asarray(8.0), jnp.asarray(ocv), r)
    np.testing.assert_allclose(volts * current, 8.0, rtol=1e-6)
    np.testing.assert_allclose(volts, ocv - current * r, rtol=1e-6)
    np.testing.assert_allclose(open_circuit_voltage(jnp.asarray([0.0, 1.0])), [3.0, 4.2])


def test_hover_endurance_matches_the_crazyflie_2_1():
    """Bitcraze: Crazyflie 2.1, 27 g, 250 mA h stock battery, flight time 7 min.

    The model's stated error: +-15 % (the power line fitted to a power-box measurement,
    a generic LiPo curve, the battery's usable capacity).
    """
    seconds = hover_endurance(0.027 * 9.81, BatteryConfig())
    assert abs(seconds / 420.0 - 1) < 0.15, seconds
    # heavier flies shorter, a half-charged... smaller battery shorter
    assert hover_endurance(0.033 * 9.81, BatteryConfig()) < seconds
    assert hover_endurance(0.027 * 9.81, BatteryConfig(capacity_ah=0.125)) < 0.55 * seconds


def test_battery_discharges_and_the_thrust_limit_falls():
    env = QuadEnv(
        "hover",
        max_pos_error=10.0,
        episode_seconds=100.0,
        powertrain={"battery": {"charge": [0.15, 0.15]}},
    )
    assert env.observation_size == 23  # + the state of charge
    steps = 400
    full = jnp.ones((steps, 4))  # full thrust: the highest current
    states = _fly(env, full)
    charge = np.asarray(states.plant.actuator.charge)
    volts = np.asarray(states.plant.actuator.voltage)
    assert np.all(np.diff(charge) < 0) and np.all(np.diff(volts) < 1e-6)
    # the charge drawn is the integral of the current
    ocv = np.asarray(open_circuit_voltage(jnp.asarray(charge)))
    current = (ocv - volts) / BatteryConfig().resistance
    drawn = np.sum(current[1:]) * 0.01 / 3600 / 0.25
    np.testing.assert_allclose(charge[0] - charge[-1], drawn, rtol=0.02)
    # the rotor speed at full command follows the sagging voltage
    omega = np.asarray(states.plant.last_omega[:, 0])
    assert omega[-1] < omega[0] and np.all(np.diff(omega) <= 1e-3)


def test_pwm_actions_hover_at_the_duty_the_curve_gives():
    env = QuadEnv("hover", action_mode="pwm", powertrain={}, max_pos_error=10.0)
    p = env.params
    a_hover = omega_to_command(hover_omega(p), p, env.config.plant)
    assert np.all(np.abs(a_hover) < 1)
    states = _fly(env, jnp.tile(a_hover, (100, 1)))
    assert float(jnp.max(jnp.abs(states.x[:, 0:3] - states.ref))) < 1e-3
    # a lower bus voltage needs a larger duty for the same thrust
    low = QuadEnv("hover", action_mode="pwm", powertrain={"voltage": 3.4})
    assert np.all(omega_to_command(hover_omega(p), p, low.config.plant) > a_hover)


def test_off_by_default_and_bad_input_is_named():
    env = QuadEnv("hover")
    _, state = env.reset(jax.random.PRNGKey(0))
    assert state.plant.actuator is None and state.plant.controller is None
    for options, name in [
        ({"actuator": {"latency": [-0.01, 0.01]}}, "actuator.latency"),
        ({"actuator": {"latency": [0.0, 0.05], "buffer_steps": 3}}, "actuator.buffer_steps"),
        ({"actuator": {"motor_noise": -1.0}}, "actuator.motor_noise"),
        ({"powertrain": {"battery": {"capacity_ah": 0.0}}}, "powertrain.battery.capacity_ah"),
        ({"action_mode": "pwm"}, "action_mode"),
        ({"powertrain": {"thrust_curve": [float("nan"), 0, 0, 0]}}, r"thrust_curve\[0\]"),
        ({"powertrain": {"thrust_curve": [0, 0, 0, 0]}}, "thrust_curve: no thrust"),
        ({"powertrain": {"thrust_curve": [-1, 0.01, 0, 0]}}, "thrust_curve: -0.962 N"),
        ({"powertrain": {"battery": {"cutoff_voltage": 4.5}}}, "cutoff_voltage: 4.5 V"),
        ({"actuator": {"motor_noise": 1e300}}, r"motor_noise\[0\]: must be within the float32"),
        ({"wind": {"speed": [0.0, 1e300]}}, r"wind.speed\[1\]: must be within the float32"),
        ({"max_pos_error": 1e-300}, "max_pos_error: must be at least 1.2e-38"),
    ]:
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            QuadEnv("hover", **options)
    with pytest.raises(ConfigError, match="motor_tau_down"):
        QuadEnv("hover", params="crazyflie_x_lag").params.replace(
            motor_tau_down=jnp.asarray(-1.0)
        ).validate()


@pytest.mark.parametrize(
    "options, match",
    [
        ({"actuator": {"action_history": 10**7}}, r"actuator: 10,000,00\d queued actions"),
        ({"actuator": {"buffer_steps": 10**7}}, r"MiB per drone"),
        ({"sensors": {"mocap": {"latency": [0.0, 1e4]}}}, r"sensors.mocap.latency: 1,000,001"),
        ({"actuator": {"latency": [0.0, 6.0]}}, "not shorter than the episode"),
        ({"episode_seconds": 0.001}, "shorter than one control step"),
    ],
)
def test_sizes_and_times_that_allocate_are_bounded(options, match):
    with pytest.raises(ValueError, match=match):
        QuadEnv("hover", **options)
