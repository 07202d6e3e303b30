import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.controllers import geometric_control
from quadjax.envs import QuadEnv, omega_to_action, track


def test_reference_derivatives_are_consistent(x64):
    ref = track.random_reference(jax.random.PRNGKey(0), dtype=jnp.float64)
    for t in (0.0, 0.7, 3.1):
        pos, vel, acc = track.reference(ref, t)
        vel_fd = jax.jacfwd(lambda t: track.reference(ref, t)[0])(t)
        acc_fd = jax.jacfwd(lambda t: track.reference(ref, t)[1])(t)
        np.testing.assert_allclose(vel, vel_fd, atol=1e-12)
        np.testing.assert_allclose(acc, acc_fd, atol=1e-12)


def test_figure_eight_and_circle_shapes(x64):
    fig = track.figure_eight(scale=1.0, period=6.0, dtype=jnp.float64)
    ts = jnp.linspace(0, 6.0, 601)
    pos = jax.vmap(lambda t: track.reference(fig, t)[0])(ts)
    np.testing.assert_allclose(pos[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(pos[:, 0].max(), 1.0, atol=1e-3)
    np.testing.assert_allclose(pos[:, 1].max(), 0.5, atol=1e-3)
    np.testing.assert_allclose(pos[-1], pos[0], atol=1e-9)  # periodic
    circ = track.circle(scale=0.8, period=4.0, dtype=jnp.float64)
    r = jax.vmap(lambda t: jnp.linalg.norm(track.reference(circ, t)[0][:2]))(ts)
    np.testing.assert_allclose(r, 0.8, atol=1e-9)


def test_random_references_respect_limits():
    keys = jax.random.split(jax.random.PRNGKey(1), 64)
    refs = jax.vmap(lambda k: track.random_reference(k, max_speed=1.5, max_acc=3.0))(keys)
    ts = jnp.linspace(0, 20, 2001)
    _, vel, acc = jax.vmap(lambda r: jax.vmap(lambda t: track.reference(r, t))(ts))(refs)
    assert float(jnp.abs(vel).max()) <= 1.5 + 1e-4 and float(jnp.abs(acc).max()) <= 3.0 + 1e-4
    # not all the same
    assert float(jnp.std(refs.amp[:, 0, 0])) > 0.01


def _fly_geometric(env, n=16, seed=0):
    obs, s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(seed), n))
    cfg = env.config

    def policy(s):
        pos_r, vel_r, acc_r = track.reference(s.ref, (s.t + 1) * cfg.control_dt)
        w = geometric_control(s.x, s.params, pos_r, vel_r, acc_r)
        return omega_to_action(w, s.params, cfg.plant.thrust_range, s.plant.u_hover)

    def body(s, key):
        a = jax.vmap(policy)(s)
        out = jax.vmap(env.step)(jax.random.split(key, n), s, a)
        return out.state, (out.metrics["pos_error"], out.terminated, out.reward)

    keys = jax.random.split(jax.random.PRNGKey(seed + 1), env.episode_steps)
    return jax.jit(lambda s: jax.lax.scan(body, s, keys))(s)[1]


def test_geometric_controller_tracks_the_default_figure_eight():
    err, term, rew = _fly_geometric(QuadEnv("track"))
    assert not bool(term.any())
    rmse = float(jnp.sqrt(jnp.mean(err[100:] ** 2)))  # after the first second
    assert rmse < 0.05, rmse
    assert np.all(np.isfinite(rew))


@pytest.mark.parametrize("trajectory", ["circle", "random", "mixed"])
def test_other_references_are_flyable(trajectory):
    err, term, _ = _fly_geometric(QuadEnv("track", trajectory=trajectory), n=8)
    assert not bool(term.any())
    assert float(jnp.sqrt(jnp.mean(err[100:] ** 2))) < 0.1


def test_observation_layout_and_lookahead():
    env = QuadEnv("track", lookahead=(5, 10))
    obs, s = env.reset(jax.random.PRNGKey(0))
    assert obs.shape == (env.observation_size,) == (18 + 4 + 6,)
    pos5 = track.reference(s.ref, 5 * env.config.control_dt)[0]
    np.testing.assert_allclose(obs[22:25], pos5 - s.x[0:3], atol=1e-5)


def test_vertical_weight_charges_the_vertical_tracking_error():
    rewards = {}
    for w in (0.0, 4.0):
        env = QuadEnv("track", w_pos_z=w, max_pos_error=10.0)
        _, s = env.reset(jax.random.PRNGKey(0))
        s = s._replace(x=s.x.at[2].add(-0.3))  # 0.3 m below the reference
        _, s1, rewards[w], *_ = env.step(jax.random.PRNGKey(1), s, jnp.zeros(4))
    ref_z = track.reference(s1.ref, s1.t * env.config.control_dt)[0][2]
    e_z = abs(float(s1.x[2] - ref_z))
    assert e_z > 0.25
    assert float(rewards[0.0] - rewards[4.0]) == pytest.approx(4.0 * e_z, rel=1e-3)


def test_mixed_draws_all_kinds():
    env = QuadEnv("track", trajectory="mixed")
    _, s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 60))
    phase_x = np.asarray(s.ref.phase[:, 0, 0])
    assert np.any(phase_x == 0.0) and np.any(np.isclose(phase_x, np.pi / 2))
    assert np.any((phase_x != 0.0) & ~np.isclose(phase_x, np.pi / 2))


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"trajectory": "square"}, "trajectory"),
        ({"period": 0.0}, "period"),
        ({"lookahead": (0,)}, "lookahead"),
        ({"center": (0.0,)}, "center"),
    ],
)
def test_bad_track_config(kw, field):
    with pytest.raises(ValueError, match=field):
        QuadEnv("track", **kw)


def test_track_on_a_hexacopter_with_motor_dynamics():
    env = QuadEnv("track", params="firefly_hex", motor_dynamics=True)
    obs, s = env.reset(jax.random.PRNGKey(0))
    assert s.x.shape == (19,) and obs.shape == (18 + 6 + 9,)
    obs, s, r, *_ = env.step(jax.random.PRNGKey(1), s, jnp.zeros(6))
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    assert qj.load_params("firefly_hex").num_rotors == env.action_size
