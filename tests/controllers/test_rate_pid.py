"""The Crazyflie firmware's rate and attitude loops, and the CTBR / attitude / velocity modes."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.controllers.rate_pid import (
    CRAZYFLIE_FIRMWARE,
    RateGains,
    euler_rpy,
    firmware_rate_gains,
    new_pid_state,
    rate_pid,
)
from quadjax.dynamics import hover_state
from quadjax.envs import QuadEnv
from quadjax.plant.actions import inner_loop_scales, omega_to_command, velocity_setpoint
from quadjax.plant.config import PlantConfig
from quadjax.rotations import quat_from_axis_angle, quat_rotate


def _at_hover(env, key=0):
    """An episode's state moved to rest at its target (the loops' memory with it)."""
    _, state = env.reset(jax.random.PRNGKey(key))
    x = hover_state(state.params, state.ref)
    return state._replace(
        x=x,
        plant=state.plant._replace(controller=inner_loop_scales(x, env.params, env.config.plant)),
    )


def test_firmware_gains_convert_through_the_crazyflie_geometry():
    g = firmware_rate_gains()
    # one PWM count: 60 g / 4 motors / 65536 per motor; a roll command c moves each motor
    # by c/2 at arm/sqrt(2) from the axis -> sqrt(2) * 0.046 m * newton_per_count N m
    per_count = 60 * 9.81e-3 / 4 / 65536 * math.sqrt(2) * 0.046
    np.testing.assert_allclose(g.kp[0], 250 * 180 / math.pi * per_count / 1.43e-5, rtol=1e-9)
    np.testing.assert_allclose(g.kp[0], 146.3, rtol=1e-3)
    yaw = 60 * 9.81e-3 / 65536 * 0.005964552
    np.testing.assert_allclose(g.kp[2], 120 * 180 / math.pi * yaw / 2.89e-5, rtol=1e-9)
    np.testing.assert_allclose(g.integral_limit[0], math.radians(33.3))
    assert CRAZYFLIE_FIRMWARE["rate_kd"][2] == 0.0 and g.kd[2] == 0.0


def _regulate(gains, steps=400, dt=0.002):
    """The rate loop on a pure inertia with an instantaneous torque: rates after it."""
    w = jnp.array([1.0, -1.0, 0.5])
    s = new_pid_state(w, jnp.float32)
    for _ in range(steps):
        s, acc = rate_pid(s, jnp.zeros(3), w, gains, dt)
        w = w + acc * dt
    return np.asarray(w)


def test_the_derivative_filter_keeps_the_500_hz_loop_stable():
    g = firmware_rate_gains()
    assert np.all(np.abs(_regulate(g)) < 0.01)  # from rates of up to 1 rad/s in 0.8 s
    # unfiltered, the firmware's derivative gain on an instantaneous torque diverges
    raw = RateGains(*g[:-1], d_cutoff_hz=0.0)
    assert not np.all(np.abs(_regulate(raw, steps=60)) < 1.0)


@pytest.mark.parametrize("params", ["crazyflie_x", "quad450_x", "crazyflie_x_lag"])
def test_ctbr_tracks_a_body_rate_step(params):
    env = QuadEnv("hover", params=params, action_mode="ctbr", substeps=5, max_pos_error=50.0)
    state = _at_hover(env)
    a = jnp.array([0.0, 0.5, -0.25, 0.3])  # 3, -1.5, 0.9 rad/s
    target = np.array([3.0, -1.5, 0.9])

    def body(s, k):
        out = env.step(k, s, a)
        return out.state, out.state.x[10:13]

    keys = jax.random.split(jax.random.PRNGKey(1), 60)
    rates = np.asarray(jax.lax.scan(body, state, keys)[1])
    # within 0.15 rad/s after 0.1 s; the 450 overshoots 5 %; motor lag (0.136 s) rings
    settle = {"crazyflie_x": 10, "quad450_x": 20, "crazyflie_x_lag": 40}[params]
    np.testing.assert_allclose(
        rates[settle:, :2], np.tile(target[:2], (60 - settle, 1)), atol=0.15
    )
    assert abs(rates[-1, 2] - target[2]) < 0.25  # yaw: the firmware's softer loop


def test_attitude_mode_holds_a_commanded_tilt():
    env = QuadEnv("hover", action_mode="attitude", substeps=5, max_pos_error=50.0)
    state = _at_hover(env)
    a = jnp.array([0.0, 0.5, -0.3, 0.0])  # roll 15 deg, pitch -9 deg

    def body(s, k):
        out = env.step(k, s, a)
        return out.state, euler_rpy(out.state.x[3:7])

    rpy = np.rad2deg(
        np.asarray(jax.lax.scan(body, state, jax.random.split(jax.random.PRNGKey(1), 80))[1])
    )
    np.testing.assert_allclose(rpy[-20:, 0], 15.0, atol=1.0)
    np.testing.assert_allclose(rpy[-20:, 1], -9.0, atol=1.0)


def test_velocity_mode_reaches_the_commanded_world_velocity():
    env = QuadEnv("hover", action_mode="velocity", max_pos_error=50.0)
    assert env.action_size == 4
    state = _at_hover(env)
    a = jnp.array([0.5, -0.3, 0.2, 0.0])  # (0.5, -0.3, 0.2) m/s at max_velocity 1

    def body(s, k):
        out = env.step(k, s, a)
        return out.state, quat_rotate(out.state.x[3:7], out.state.x[7:10])

    v = np.asarray(jax.lax.scan(body, state, jax.random.split(jax.random.PRNGKey(1), 300))[1])
    np.testing.assert_allclose(v[-50:], np.tile([0.5, -0.3, 0.2], (50, 1)), atol=0.02)
    assert np.all(np.abs(v[:5]) < 0.2)  # a first-order response, not a jump


def test_velocity_setpoint_tilts_toward_the_commanded_acceleration():
    cfg = PlantConfig(action_mode="velocity", velocity_gain=2.0, max_velocity=1.0)
    g = 9.81
    yaw = 0.7  # heading: the setpoints are in the yaw frame
    x = jnp.zeros(13).at[3:7].set(quat_from_axis_angle(jnp.array([0.0, 0.0, 1.0]), yaw))
    collective, (roll, pitch) = velocity_setpoint(jnp.array([0.5, 0.0, 0.0]), x, g, cfg)
    ax, ay = 2.0 * 0.5 * math.cos(yaw), -2.0 * 0.5 * math.sin(yaw)  # world +x, yaw frame
    np.testing.assert_allclose(pitch, math.atan2(ax, g), rtol=1e-5)
    np.testing.assert_allclose(roll, math.atan2(-ay, math.hypot(ax, g)), rtol=1e-5)
    np.testing.assert_allclose(collective, math.sqrt(1.0 + g**2) / g - 1.0, rtol=1e-5)
    stiff = PlantConfig(action_mode="velocity", velocity_gain=20.0)  # 20 m/s^2 sideways
    level = jnp.zeros(13).at[3].set(1.0)
    _, angles = velocity_setpoint(jnp.array([0.0, 5.0, 0.0]), level, g, stiff)  # clipped to 1
    np.testing.assert_allclose(angles, [-math.radians(stiff.max_tilt_cmd_deg), 0.0], atol=1e-6)


def test_ctbr_zero_command_hovers_and_out_of_range_commands_clip():
    env = QuadEnv("hover", action_mode="ctbr", substeps=5, max_pos_error=50.0)
    assert env.action_size == 4
    state = _at_hover(env)
    out = env.step(jax.random.PRNGKey(1), state, jnp.zeros(4))
    np.testing.assert_allclose(out.state.x[0:13], state.x[0:13], atol=1e-6)
    big = env.step(jax.random.PRNGKey(1), state, jnp.array([3.0, 7.0, -9.0, 2.0]))
    one = env.step(jax.random.PRNGKey(1), state, jnp.array([1.0, 1.0, -1.0, 1.0]))
    np.testing.assert_array_equal(big.state.x, one.state.x)
    with pytest.raises(ValueError, match="onboard PID loop"):
        omega_to_command(state.plant.u_hover, env.params, env.config.plant)
