import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.controllers import geometric_control
from quadjax.envs import QuadEnv, command_to_omega, hover, omega_to_command
from quadjax.plant.state import action_hover, estimate_hover_scale
from quadjax.rotations import quat_from_axis_angle, quat_to_rotmat

P = qj.load_params("crazyflie_x")
CFG = hover.HoverConfig()


def _batch_reset(n, seed=0, params=P, config=CFG):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    return jax.vmap(hover.reset, in_axes=(0, None, None))(keys, params, config)


def test_reset_distribution_matches_the_spec():
    obs, s = _batch_reset(4000)
    assert obs.shape == (4000, 18 + 4) and np.all(np.isfinite(obs))
    err = s.x[:, 0:3]
    at_target = np.all(np.asarray(s.x[:, 0:3]) == 0, axis=1)
    assert 0.07 < at_target.mean() < 0.13  # p_at_target = 0.1
    assert np.max(np.abs(err)) <= 0.2 + 1e-6
    tilt = np.degrees(np.arccos(np.clip(np.asarray(quat_to_rotmat(s.x[:, 3:7]))[:, 2, 2], -1, 1)))
    assert tilt.max() <= 90.0 + 1e-3 and tilt[~at_target].mean() > 30.0
    v_world = np.asarray(jax.vmap(qj.world_velocity)(s.x))
    assert np.max(np.abs(v_world)) <= 1.0 + 1e-5 and np.max(np.abs(s.x[:, 10:13])) <= 1.0
    assert np.all(s.t == 0)


def test_action_mapping_centres_on_hover():
    np.testing.assert_allclose(hover.action_to_omega(jnp.zeros(4), P), qj.hover_omega(P))
    w = hover.action_to_omega(jnp.array([0.9, -1.0, 0.5, jnp.nan]), P)
    thrust = P.k_thrust * w**2 / (P.mass * P.gravity / 4)
    np.testing.assert_allclose(thrust, [1.9, 0.0, 1.5, 1.0], rtol=1e-5, atol=1e-6)
    # The Crazyflie's motors top out below 2x hover thrust: a = 1 saturates at omega_max.
    np.testing.assert_allclose(hover.action_to_omega(jnp.ones(4), P), P.omega_max)
    a = jnp.array([0.3, -0.2, 0.9, -0.7])
    np.testing.assert_allclose(hover.omega_to_action(hover.action_to_omega(a, P), P), a, atol=1e-5)


def test_holding_hover_at_target_is_rewarded_and_stable():
    cfg = hover.HoverConfig(p_at_target=1.0)
    obs, s = hover.reset(jax.random.PRNGKey(0), P, cfg)
    np.testing.assert_allclose(s.x, qj.hover_state(P))
    step = jax.jit(lambda s: hover.step(jax.random.PRNGKey(1), s, jnp.zeros(4), cfg))
    for _ in range(50):
        obs, s, r, term, trunc, *_ = step(s)
    assert not term and not trunc and float(r) > 0.99 and np.allclose(obs[:3], 0, atol=1e-4)


def test_termination_truncation_and_autoreset_draw_new_states():
    env = QuadEnv("hover", episode_seconds=0.05)  # 5 control steps
    obs, s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 8))
    step = jax.jit(jax.vmap(env.step_autoreset))
    start = s.x
    for i in range(5):
        keys = jax.random.split(jax.random.PRNGKey(100 + i), 8)
        obs, s, r, term, trunc, final, _ = step(keys, s, jnp.zeros((8, 4)))
    assert np.all(term | trunc) and np.all(s.t == 0)
    assert not np.allclose(s.x, start)  # fresh initial states, not the first ones again
    assert not np.allclose(final, obs)


def test_crash_terminates_with_penalty():
    s = hover.reset(jax.random.PRNGKey(0), P, hover.HoverConfig(p_at_target=1.0))[1]
    s = s._replace(x=s.x.at[0].set(0.59))
    _, _, r, term, *_ = hover.step(jax.random.PRNGKey(0), s, jnp.ones(4), CFG)
    assert not bool(term) and float(r) > -CFG.reward.crash_penalty  # 0.59 m: still inside 0.6 m
    s2 = s._replace(x=s.x.at[7].set(3.0))
    _, _, r2, term2, *_ = hover.step(jax.random.PRNGKey(0), s2, jnp.zeros(4), CFG)
    assert bool(term2) and float(r2) == -CFG.reward.crash_penalty


def test_nan_state_is_isolated_and_reset():
    obs, s = _batch_reset(4)
    s = s._replace(x=s.x.at[2, 7].set(jnp.nan))
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    obs, s2, r, term, trunc, final, _ = jax.vmap(QuadEnv("hover").step_autoreset)(
        keys, s, jnp.zeros((4, 4))
    )
    assert bool(term[2]) and np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
    assert np.all(np.isfinite(s2.x)) and np.all(np.isfinite(final))
    k_step = jax.vmap(lambda k: jax.random.split(k)[0])(keys)
    ref = jax.vmap(hover.step, in_axes=(0, 0, 0, None))(k_step, s, jnp.zeros((4, 4)), CFG)
    keep = np.array([0, 1, 3])
    np.testing.assert_allclose(s2.x[keep], ref[1].x[keep], rtol=1e-5, atol=1e-6)


def test_random_actions_stay_finite_for_many_steps():
    env = QuadEnv("hover", randomization="default")
    obs, s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 64))

    def body(s, key):
        ka, ks = jax.random.split(key)
        a = jax.random.uniform(ka, (64, 4), minval=-1, maxval=1)
        out = jax.vmap(env.step_autoreset)(jax.random.split(ks, 64), s, a)
        return out[1], (out[0], out[2])

    _, (obs, rew) = jax.lax.scan(body, s, jax.random.split(jax.random.PRNGKey(5), 600))
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


def test_geometric_controller_settles_from_default_distribution():
    obs, s = _batch_reset(64, seed=7)

    def body(s, key):
        a = hover.omega_to_action(jax.vmap(geometric_control, in_axes=(0, None))(s.x, P), P)
        keys = jax.random.split(key, 64)
        _, s2, r, term, *_ = jax.vmap(hover.step, in_axes=(0, 0, 0, None))(keys, s, a, CFG)
        return s2, (term, s2.x)

    _, (term, xs) = jax.lax.scan(
        body, s, jax.random.split(jax.random.PRNGKey(0), CFG.episode_steps)
    )
    last_second = xs[-100:]
    pos_err = np.linalg.norm(np.asarray(last_second[..., 0:3]), axis=-1)
    speed = np.linalg.norm(np.asarray(last_second[..., 7:10]), axis=-1)
    success = (~np.asarray(term).any(0)) & (pos_err.max(0) < 0.05) & (speed.max(0) < 0.1)
    assert success.mean() >= 0.95


@pytest.mark.parametrize("task", ["hover", "track"])
def test_the_fine_error_view_is_the_squashed_position_error_last(task):
    env = QuadEnv(task, fine_error_scale=0.05, integral_obs=True)
    plain = QuadEnv(task, integral_obs=True)
    obs, s = env.reset(jax.random.PRNGKey(3))
    ref, _ = plain.reset(jax.random.PRNGKey(3))
    assert obs.shape == (env.observation_size,) == (plain.observation_size + 3,)
    np.testing.assert_array_equal(obs[:-3], ref)
    np.testing.assert_allclose(obs[-3:], np.tanh(np.asarray(obs[0:3]) / 0.05), rtol=1e-6)
    obs, *_ = jax.jit(env.step)(jax.random.PRNGKey(4), s, jnp.zeros(env.action_size))
    np.testing.assert_allclose(obs[-3:], np.tanh(np.asarray(obs[0:3]) / 0.05), rtol=1e-5)


def test_integral_and_accelerometer_observations():
    """integral_obs: sum of e dt (clipped); accel_obs: thrust per mass the rotors give."""
    heavy = {"mass": [1.2, 1.2]}  # a vehicle 20 % heavier than the action mapping assumes
    env = QuadEnv("hover", randomization=heavy, p_at_target=1.0, integral_obs=True, accel_obs=True)
    assert env.observation_size == 18 + 4 + 3 + 3
    step = jax.jit(env.step)
    obs, s = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(obs[22:25], 0.0)
    # Action 0 is the NOMINAL hover thrust: the heavier drone reads g / 1.2 and sinks.
    np.testing.assert_allclose(obs[25:28], [0.0, 0.0, 9.81 / 1.2], rtol=1e-5, atol=1e-6)
    errs = []
    for i in range(20):
        obs, s, *_ = step(jax.random.PRNGKey(i), s, jnp.zeros(4))
        errs.append(np.asarray(s.x[0:3]))
    assert s.x[2] < -1e-3  # sinking
    np.testing.assert_allclose(obs[22:25], np.sum(errs, axis=0) * 0.01, rtol=1e-4, atol=1e-9)
    # Full throttle reads the motor limit's thrust per unit (true) mass.
    obs, s, *_ = step(jax.random.PRNGKey(99), s, jnp.ones(4))
    f = 4 * env.params.k_thrust * env.params.omega_max**2 / (1.2 * env.params.mass)
    np.testing.assert_allclose(obs[27], f, rtol=1e-5)
    # The tracking task appends the same tail, after the look-ahead points.
    track = QuadEnv("track", accel_obs=True)
    obs, s = track.reset(jax.random.PRNGKey(0))
    assert obs.shape == (track.observation_size,) == (18 + 4 + 3 * 3 + 3,)
    u = hover.action_to_omega(jnp.zeros(4), P)
    np.testing.assert_allclose(obs[-3:], qj.specific_force(s.x, u, s.params), rtol=1e-6)
    # The integral is clipped (anti-windup).
    env = QuadEnv("hover", integral_obs=True, integral_limit=0.05, p_at_target=1.0)
    obs, s = env.reset(jax.random.PRNGKey(0))
    s = s._replace(x=s.x.at[0].set(0.5))
    step = jax.jit(env.step)
    for i in range(20):
        obs, s, *_ = step(jax.random.PRNGKey(i), s, jnp.zeros(4))
    np.testing.assert_allclose(obs[22], 0.05, rtol=1e-6)


def _fly_action_zero(env, state, steps):
    """``steps`` env steps of action 0 in one compiled scan: final state, vertical speeds."""

    def body(s, key):
        _, s, *_ = env.step(key, s, jnp.zeros(4))
        return s, s.x[9]

    keys = jax.random.split(jax.random.PRNGKey(1), steps)
    state, vz = jax.jit(lambda s: jax.lax.scan(body, s, keys))(state)
    return state, [float(v) for v in vz]


def test_hover_estimator_recentres_action_zero_on_the_true_hover_thrust():
    """hover_estimator_tau: the accelerometer's estimate converges to (m / m0) / (k / k0)."""
    corner = {"mass": [1.2, 1.2], "k_thrust": [0.8, 0.8]}  # hover needs 1.5x nominal thrust
    env = QuadEnv("hover", randomization=corner, p_at_target=1.0, hover_estimator_tau=0.1)
    obs, s = env.reset(jax.random.PRNGKey(0))
    assert float(s.plant.hover_scale) == 1.0  # it starts from the nominal vehicle
    s, vz = _fly_action_zero(env, s, 200)  # 2 s: 20 time constants
    assert float(s.plant.hover_scale) == pytest.approx(1.5, rel=1e-3)
    # Action 0 now holds the heavy, weak vehicle's weight: the fall that began while the
    # estimate converged no longer speeds up, and the accelerometer reads g.
    assert vz[100] < -0.05 and abs(vz[-1] - vz[-11]) < 1e-3 * abs(vz[100])
    np.testing.assert_allclose(
        qj.specific_force(s.x, s.plant.last_omega, s.params)[2], 9.81, rtol=1e-3
    )
    # One update with gain 1 (tau = control_dt) lands on the estimate from any attitude and
    # at full throttle: the prediction uses the clipped command the rotors really get.
    one = env.config.replace(hover_estimator_tau=env.config.control_dt).plant
    tilted = quat_from_axis_angle(jnp.array([1.0, 1.0, 0.0]) / jnp.sqrt(2.0), jnp.deg2rad(70.0))
    full = jnp.full(4, float(env.params.omega_max))
    p1 = s.plant._replace(last_omega=full, hover_scale=jnp.float32(1.0))
    x1 = s.x.at[3:7].set(tilted)
    assert float(estimate_hover_scale(p1, x1, s.params, one)) == pytest.approx(1.5, rel=1e-5)
    # A non-finite state leaves the estimate where it was (the env resets it next).
    p_nan = p1._replace(hover_scale=jnp.float32(1.2))
    x_nan = x1.at[9].set(jnp.nan)
    assert float(estimate_hover_scale(p_nan, x_nan, s.params, one)) == pytest.approx(1.2)
    # Off (the default), the mapping stays on the nominal hover and the drone sinks.
    plain = QuadEnv("hover", randomization=corner, p_at_target=1.0)
    s, _ = _fly_action_zero(plain, plain.reset(jax.random.PRNGKey(0))[1], 50)
    assert float(s.plant.hover_scale) == 1.0 and float(s.x[9]) < -0.5
    # The classical baseline commands the same rotor speeds through the moving mapping.
    w = qj.hover_omega(P) * jnp.array([1.05, 0.95, 1.02, 0.98])
    p2 = s.plant._replace(hover_scale=jnp.float32(1.3))
    a = omega_to_command(w, P, env.config.plant, action_hover(p2))
    np.testing.assert_allclose(
        command_to_omega(a, P, env.config.plant, action_hover(p2)), w, rtol=1e-5
    )


def test_tilt_cost_is_one_minus_cos_tilt():
    tilted = quat_from_axis_angle(jnp.array([1.0, 0.0, 0.0]), jnp.deg2rad(60.0))
    rewards = {}
    for w in (0.0, 2.0):
        cfg = hover.HoverConfig.from_dict({"p_at_target": 1.0, "w_tilt": w})
        _, s = hover.reset(jax.random.PRNGKey(0), P, cfg)
        s = s._replace(x=s.x.at[3:7].set(tilted))
        _, s1, rewards[w], *_ = hover.step(jax.random.PRNGKey(1), s, jnp.zeros(4), cfg)
    cos_tilt = np.asarray(quat_to_rotmat(s1.x[3:7]))[2, 2]
    assert cos_tilt == pytest.approx(0.5, abs=0.01)  # one 10 ms step barely turns it
    np.testing.assert_allclose(rewards[0.0] - rewards[2.0], 2.0 * (1 - cos_tilt), rtol=1e-4)


def test_vertical_position_weight_costs_only_the_altitude_error():
    below, aside = (0.0, 0.0, -0.3), (0.3, 0.0, 0.0)
    rewards = {}
    for offset in (below, aside):
        for w in (0.0, 4.0):
            cfg = hover.HoverConfig.from_dict({"p_at_target": 1.0, "w_pos_z": w})
            _, s = hover.reset(jax.random.PRNGKey(0), P, cfg)
            s = s._replace(x=s.x.at[0:3].set(jnp.array(offset)))
            _, s1, rewards[offset, w], *_ = hover.step(jax.random.PRNGKey(1), s, jnp.zeros(4), cfg)
    # 0.3 m below the target costs 4 x 0.3 more per step; 0.3 m aside costs nothing more.
    assert float(rewards[below, 0.0] - rewards[below, 4.0]) == pytest.approx(1.2, rel=1e-3)
    assert float(rewards[aside, 0.0] - rewards[aside, 4.0]) == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"w_tilt": -1.0}, "w_tilt"),
        ({"w_pos_z": -1.0}, "w_pos_z"),
        ({"w_vel": -0.1}, "w_vel"),
        ({"hover_estimator_tau": 0.005}, "hover_estimator_tau: expected 0 .off. or >= control"),
        ({"hover_estimator_tau": -1.0}, "hover_estimator_tau"),
        ({"accel_obs": 1}, "accel_obs"),
        ({"integral_obs": "yes"}, "integral_obs"),
        ({"control_dt": 0.0}, "control_dt"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": 1.5}, "substeps"),
        ({"p_at_target": 1.5}, "p_at_target"),
        ({"thrust_range": 0.0}, "thrust_range"),
        ({"target": (0.0, 1.0)}, "target"),
        ({"w_pos": -1.0}, "w_pos"),
    ],
)
def test_bad_config(kw, field):
    with pytest.raises(ValueError, match=field):
        hover.HoverConfig.from_dict(kw)


def test_unknown_option_and_wrong_action_shape():
    with pytest.raises(ValueError, match="hover_height: unknown key"):
        hover.HoverConfig.from_dict({"hover_height": 1.0})
    with pytest.raises(ValueError, match="hover_height: unknown key"):
        QuadEnv("hover", hover_height=1.0)
    with pytest.raises(ValueError, match="task: unknown task"):
        QuadEnv("loop")
    _, s = hover.reset(jax.random.PRNGKey(0), P, CFG)
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        hover.step(jax.random.PRNGKey(0), s, jnp.zeros(6), CFG)


def test_lqr_hover_controller_settles_from_default_distribution():
    from quadjax.controllers import lqr_control, lqr_hover

    env = QuadEnv("hover")
    gains = lqr_hover(env.params)
    obs, s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(11), 64))

    def body(s, key):
        w = jax.vmap(lambda x: lqr_control(x, env.params, gains=gains))(s.x)
        a = hover.omega_to_action(w, env.params, 1.0, s.plant.u_hover)
        _, s2, r, term, *_ = jax.vmap(env.step)(jax.random.split(key, 64), s, a)
        return s2, (term, s2.x)

    keys = jax.random.split(jax.random.PRNGKey(2), env.episode_steps)
    _, (term, xs) = jax.jit(lambda s: jax.lax.scan(body, s, keys))(s)
    pos_err = np.linalg.norm(np.asarray(xs[-100:, :, 0:3]), axis=-1)
    speed = np.linalg.norm(np.asarray(xs[-100:, :, 7:10]), axis=-1)
    success = (~np.asarray(term).any(0)) & (pos_err.max(0) < 0.05) & (speed.max(0) < 0.1)
    assert success.mean() >= 0.95
