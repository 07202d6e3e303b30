"""Wind (mean, gusts, Dryden turbulence) and pushes of the environments."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.envs import QuadEnv
from quadjax.plant.surroundings import (
    DisturbanceConfig,
    WindConfig,
    _step_push,
    _step_wind,
    dryden_scales,
    new_surroundings,
    new_wind,
    turbulence_velocity,
    wind_velocity,
)


def _turbulence_series(cfg, dt, drones, steps, speed):
    cfg = WindConfig(speed=(speed, speed), turbulence=cfg.turbulence, altitude=cfg.altitude)
    keys = jax.random.split(jax.random.PRNGKey(0), drones)
    w0 = jax.vmap(lambda k: new_wind(k, cfg, dt, jnp.float32))(keys)

    def body(w, k):
        w = jax.vmap(lambda ww, kk: _step_wind(kk, ww, cfg))(w, jax.random.split(k, drones))
        vel = jax.vmap(lambda ww: turbulence_velocity(ww, cfg))(w)
        # components along-wind, cross-wind, vertical
        cross = jnp.stack([-w.along[:, 1], w.along[:, 0], jnp.zeros(drones)], axis=-1)
        comps = jnp.stack(
            [jnp.sum(vel * w.along, -1), jnp.sum(vel * cross, -1), vel[:, 2]], axis=-1
        )
        return w, comps

    _, series = jax.jit(
        lambda w: jax.lax.scan(body, w, jax.random.split(jax.random.PRNGKey(1), steps))
    )(w0)
    return np.asarray(series)  # (steps, drones, 3)


def test_dryden_variance_and_correlation_match_the_standard():
    """Sample variance = the configured intensities; autocorrelation = the Dryden forms
    (along-wind exp(-V tau / L_u), cross-wind and vertical (1 - V tau / 2L) exp(-V tau / L)),
    hence the correlation times L_u / V and L / (2 V)."""
    cfg = WindConfig(turbulence=0.5, altitude=2.0)
    dt, V = 0.02, 3.0
    series = _turbulence_series(cfg, dt, drones=2048, steps=1500, speed=V)
    L_u, L_w, ratio = dryden_scales(cfg.altitude)
    assert (
        L_w == 2.0
        and L_u == pytest.approx(15.4, rel=0.01)
        and ratio == pytest.approx(1.98, rel=0.01)
    )
    sigmas = np.array([ratio, ratio, 1.0]) * cfg.turbulence
    np.testing.assert_allclose(series.std(axis=(0, 1)), sigmas, rtol=0.05)
    for comp, L, along in [(0, L_u, True), (1, L_u, False), (2, L_w, False)]:
        x = series[:, :, comp] / sigmas[comp]
        for tau in (0.25 * L / V, L / V):
            lag = int(round(tau / dt))
            rho = np.mean(x[lag:] * x[:-lag])
            s = V * lag * dt / L
            expected = math.exp(-s) if along else (1 - s / 2) * math.exp(-s)
            assert rho == pytest.approx(expected, abs=0.05), (comp, tau, rho, expected)
    # the integral time scale of the vertical component: L_w / (2 V)
    x = series[:, :, 2] / sigmas[2]
    lags = np.arange(0, int(6 * L_w / V / dt))
    rho = np.array([np.mean(x[k:] * x[: len(x) - k]) for k in lags])
    assert np.sum(rho) * dt == pytest.approx(L_w / (2 * V), rel=0.15)


def test_mean_wind_and_gusts():
    cfg = WindConfig(speed=(2.0, 4.0), gust_amplitude=(1.0, 1.0), gust_period=(2.0, 2.0))
    keys = jax.random.split(jax.random.PRNGKey(3), 256)
    w = jax.vmap(lambda k: new_wind(k, cfg, 0.01, jnp.float32))(keys)
    speeds = np.linalg.norm(np.asarray(w.mean), axis=-1)
    assert speeds.min() >= 2.0 - 1e-5 and speeds.max() <= 4.0 + 1e-5
    assert np.all(np.asarray(w.mean)[:, 2] == 0)  # horizontal
    angles = np.arctan2(np.asarray(w.mean)[:, 1], np.asarray(w.mean)[:, 0])
    assert np.histogram(angles, bins=4, range=(-np.pi, np.pi))[0].min() > 40  # all directions
    t = np.linspace(0, 2.0, 201)
    one = jax.tree_util.tree_map(lambda a: a[0], w)
    vel = np.asarray(jax.vmap(lambda tt: wind_velocity(one, cfg, tt))(t))
    gust = vel - np.asarray(one.mean)
    np.testing.assert_allclose(np.max(np.linalg.norm(gust, axis=-1)), 1.0, rtol=1e-3)
    np.testing.assert_allclose(vel[0], vel[-1], atol=1e-5)  # period 2 s
    # the gust is along the mean wind
    np.testing.assert_allclose(np.cross(gust, np.asarray(one.mean)), 0.0, atol=1e-5)


def test_pushes_arrive_at_the_rate_and_hold_their_magnitude():
    cfg = DisturbanceConfig(rate=2.0, force=(0.3, 0.3), torque=(1e-3, 2e-3), duration=0.05)
    dt, weight, drones, steps = 0.01, 0.3, 256, 500
    from quadjax.plant.surroundings import _no_push

    p0 = jax.vmap(lambda _: _no_push(jnp.float32))(jnp.arange(drones))

    def body(p, k):
        p = jax.vmap(lambda pp, kk: _step_push(kk, pp, cfg, weight, dt, jnp.float32))(
            p, jax.random.split(k, drones)
        )
        return p, p

    _, hist = jax.jit(
        lambda p: jax.lax.scan(body, p, jax.random.split(jax.random.PRNGKey(0), steps))
    )(p0)
    f = np.linalg.norm(np.asarray(hist.force), axis=-1)
    on = f > 0
    np.testing.assert_allclose(f[on], 0.3 * weight, rtol=1e-5)
    tq = np.linalg.norm(np.asarray(hist.torque), axis=-1)[on]
    assert tq.min() >= 1e-3 - 1e-8 and tq.max() <= 2e-3 + 1e-8
    starts = np.sum(np.asarray(hist.steps_left) == 5)  # a push starts with 5 steps to hold
    # Poisson at 2 / s, each push 5 steps during which none arrives
    expected = drones * steps * dt * 2.0 / (1 + 2.0 * 0.05)
    assert starts == pytest.approx(expected, rel=0.1)
    # every push holds exactly duration / dt steps
    lengths = []
    for d in range(8):
        run = 0
        for v in on[:, d]:
            if v:
                run += 1
            elif run:
                lengths.append(run)
                run = 0
    assert lengths and all(n % 5 == 0 for n in lengths)  # 10: one right after another


def test_off_by_default_carries_nothing():
    env = QuadEnv("hover")
    _, s = env.reset(jax.random.PRNGKey(0))
    assert s.plant.surroundings is None
    quiet = env.config.replace(wind=WindConfig()).plant  # all ranges at 0
    assert new_surroundings(jax.random.PRNGKey(0), quiet, env.params, jnp.float32) is None


def test_wind_pushes_the_drone_downwind_and_the_push_accelerates_it():
    """Zero actions at the target: a 4 m/s wind carries the drone downwind (calm air
    leaves it in place); a push of 30 % of the weight accelerates it at 0.3 g."""

    def fly(steps, **options):
        env = QuadEnv(
            "hover", params="crazyflie_x_aero", p_at_target=1.0, episode_seconds=1.0, **options
        )
        _, s0 = env.reset(jax.random.PRNGKey(0))

        def body(s, k):
            return env.step(k, s, jnp.zeros(4)).state, None

        keys = jax.random.split(jax.random.PRNGKey(1), steps)
        return s0, jax.jit(lambda s: jax.lax.scan(body, s, keys)[0])(s0)

    s0, s = fly(30, wind={"speed": [4.0, 4.0]})
    mean = np.asarray(s0.plant.surroundings.wind.mean)
    drift = np.asarray(s.x[0:3])
    assert np.dot(drift[:2], mean[:2]) > 0.0 and np.linalg.norm(drift[:2]) > 0.002
    _, c = fly(30)
    assert np.linalg.norm(np.asarray(c.x[0:2])) < 1e-5
    # a push that arrives at once (rate x dt >= 1) and holds for the first step
    s0, s = fly(1, disturbance={"rate": 1000.0, "force": [0.3, 0.3], "duration": 0.01})
    force = np.asarray(s0.plant.surroundings.push.force)
    weight = float(s0.params.mass * s0.params.gravity)
    np.testing.assert_allclose(np.linalg.norm(force), 0.3 * weight, rtol=1e-5)
    v_world = np.asarray(qj.world_velocity(s.x))
    np.testing.assert_allclose(v_world, force / float(s0.params.mass) * 0.01, rtol=0.05, atol=2e-4)


def test_bad_wind_and_disturbance_options_are_named():
    with pytest.raises(ValueError, match="wind: the vehicle has no drag"):
        QuadEnv("hover", wind={"speed": [1.0, 2.0]})
    with pytest.raises(ValueError, match="wind.speed"):
        QuadEnv("hover", params="crazyflie_x_aero", wind={"speed": [2.0, 1.0]})
    with pytest.raises(ValueError, match="disturbance.force"):
        QuadEnv("hover", disturbance={"rate": 1.0, "force": [-0.1, 0.2]})
    with pytest.raises(ValueError, match="wind.gusts"):
        QuadEnv("hover", params="crazyflie_x_aero", wind={"gusts": 1.0})
    with pytest.raises(ValueError, match="wind: set both"):
        QuadEnv(
            "hover",
            params="crazyflie_x_aero",
            wind={"speed": [1.0, 1.0]},
            randomization={"wind": {"speed": [0.0, 1.0]}},
        )


def test_randomization_file_carries_wind_and_pushes():
    env = QuadEnv(
        "track",
        params="crazyflie_x_aero",
        randomization={
            "mass": [0.9, 1.1],
            "wind": {"speed": [0.0, 2.0]},
            "disturbance": {"rate": 1.0, "force": [0.1, 0.2]},
        },
    )
    assert env.config.plant.wind.speed == (0.0, 2.0) and env.config.plant.disturbance.rate == 1.0
    out = jax.jit(env.step_autoreset)(
        jax.random.PRNGKey(0), env.reset(jax.random.PRNGKey(1))[1], jnp.zeros(4)
    )
    assert (
        out.state.plant.surroundings.wind is not None
        and out.state.plant.surroundings.push is not None
    )


def test_gymnax_adapter_carries_the_wind_as_a_static_option():
    """The gymnax adapter's traced options are numbers; wind and pushes stay static."""
    from quadjax.envs.gymnax_env import QuadjaxGymnaxEnv, numeric_options

    env = QuadjaxGymnaxEnv(
        "hover",
        params="crazyflie_x_aero",
        wind={"speed": [2.0, 2.0], "turbulence": 0.2},
        disturbance={"rate": 1.0, "force": [0.1, 0.2]},
    )
    assert "wind" not in numeric_options(env.quad_env.config)
    p = env.default_params
    _, s = env.reset(jax.random.PRNGKey(0), p)
    assert s.plant.surroundings.wind is not None
    out = jax.jit(env.step)(jax.random.PRNGKey(1), s, jnp.zeros(4), p)
    assert np.isfinite(float(out[2]))


def test_dryden_altitude_outside_the_low_altitude_model_is_refused():
    from quadjax.envs import QuadEnv

    for altitude, match in ((1e-20, "wind.altitude: must be >= 0.1"), (1e4, "<= 304.8")):
        with pytest.raises(ValueError, match=match):
            QuadEnv("hover", wind={"turbulence": 0.3, "altitude": altitude})


def test_a_push_longer_than_an_hour_is_refused():
    from quadjax.envs import QuadEnv

    with pytest.raises(ValueError, match="disturbance.duration: must be <= 3600"):
        QuadEnv("hover", disturbance={"rate": 1.0, "duration": 1e30, "force": [0.0, 0.01]})
