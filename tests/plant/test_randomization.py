import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.dynamics import hover_omega
from quadjax.envs import QuadEnv, Randomization, load_randomization, sample_params
from quadjax.params import load_params
from quadjax.plant.randomization import drawn_factors


def test_default_ranges_load_and_sample_within_bounds():
    rand = load_randomization("default")
    names = {r[0] for r in rand.ranges}
    assert names == {"mass", "inertia", "k_thrust", "k_drag", "motor_tau"}
    base = load_params("crazyflie_x")
    ps = jax.vmap(lambda k: sample_params(k, base, rand))(
        jax.random.split(jax.random.PRNGKey(0), 500)
    )
    ratio = np.asarray(ps.mass / base.mass)
    assert ratio.min() >= 0.8 - 1e-6 and ratio.max() <= 1.2 + 1e-6 and ratio.std() > 0.05
    inertia_ratio = np.asarray(ps.inertia / base.inertia)
    assert not np.allclose(inertia_ratio[:, 0], inertia_ratio[:, 1])  # axes independent
    np.testing.assert_array_equal(ps.arm_length, base.arm_length)  # not listed: unchanged


def test_randomisation_changes_physics_per_drone_and_on_autoreset():
    env = QuadEnv("hover", randomization="default", p_at_target=1.0, episode_seconds=0.02)
    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    reset = jax.jit(jax.vmap(env.reset))
    obs, s = reset(keys)
    assert len(np.unique(np.asarray(s.params.mass))) == 8
    # Same zero action, same start, different physics -> different motion.
    obs, s1, *_ = jax.jit(jax.vmap(env.step))(keys, s, jnp.zeros((8, 4)))
    assert np.std(np.asarray(s1.x[:, 9])) > 1e-4
    # The action mapping stays on the nominal vehicle (as a flight controller would).
    np.testing.assert_allclose(s.plant.u_hover, jnp.broadcast_to(hover_omega(env.params), (8, 4)))
    masses = []
    step = jax.jit(jax.vmap(env.step_autoreset))
    for i in range(2):  # episodes of 2 steps: every second step is an auto-reset
        out = step(jax.random.split(jax.random.PRNGKey(10 + i), 8), s, jnp.zeros((8, 4)))
        s = out[1]
        masses.append(np.asarray(s.params.mass))
    assert not np.allclose(masses[1], np.asarray(reset(keys)[1].params.mass))


def test_edge_probability_draws_the_corners_of_the_box():
    base = load_params("crazyflie_x")
    keys = jax.random.split(jax.random.PRNGKey(1), 4000)
    corners = load_randomization("corners")
    assert corners.edge_probability == 0.3
    ps = jax.vmap(lambda k: sample_params(k, base, corners))(keys)
    m = np.asarray(ps.mass / base.mass)
    k = np.asarray(ps.k_thrust / base.k_thrust)
    inertia = np.asarray(ps.inertia / base.inertia)
    ends = lambda r: np.isclose(r, 0.8) | np.isclose(r, 1.2)  # noqa: E731
    edge = ends(m)
    # One draw per parameter set: every factor is at an end, or (almost surely) none is.
    np.testing.assert_array_equal(edge, ends(k))
    np.testing.assert_array_equal(edge, ends(inertia).all(axis=1))
    assert not ends(m[~edge]).any()
    assert abs(edge.mean() - 0.3) < 0.03  # binomial sd 0.007
    # The four mass x k_thrust corners are all drawn, about equally often.
    heavy_weak = np.mean(np.isclose(m[edge], 1.2) & np.isclose(k[edge], 0.8))
    assert abs(heavy_weak - 0.25) < 0.05
    assert np.all((m >= 0.8 - 1e-6) & (m <= 1.2 + 1e-6))


def test_edge_probability_zero_keeps_the_uniform_draws():
    base = load_params("crazyflie_x")
    key = jax.random.PRNGKey(3)
    rand = Randomization((("mass", 0.8, 1.2), ("k_thrust", 0.5, 1.5)))
    p = sample_params(key, base, rand)
    k_mass, k_thrust = jax.random.split(key, 2)
    expect = base.mass * jax.random.uniform(k_mass, (), base.mass.dtype, 0.8, 1.2)
    np.testing.assert_allclose(p.mass, expect, rtol=1e-6)
    expect = base.k_thrust * jax.random.uniform(k_thrust, (), base.mass.dtype, 0.5, 1.5)
    np.testing.assert_allclose(p.k_thrust, expect, rtol=1e-6)


@pytest.mark.parametrize(
    "data,match",
    [
        ({"wingspan": [0.9, 1.1]}, "randomization.wingspan: unknown key"),
        ({"mass": [1.2, 0.8]}, r"randomization.mass: expected \[low, high\] with low <= high"),
        ({"mass": [0.0, 1.2]}, r"randomization.mass\[0\]: must be > 0"),
        ({"mass": 1.1}, "randomization.mass: expected a list"),
        ({"mass": ["a", "b"]}, r"randomization.mass\[0\]: expected a number"),
        ({"mass": [0.8, 1.2], "edge_probability": 1.5}, "edge_probability: must be <= 1"),
        ({"mass": [0.8, 1.2], "edge_probability": "often"}, "edge_probability"),
        ({"mass": [0.8, 1.2], "edge_probability": True}, "edge_probability"),
    ],
)
def test_bad_randomisation(data, match):
    with pytest.raises(ValueError, match=match):
        Randomization.from_dict(data)


def test_bad_randomisation_files(tmp_path):
    with pytest.raises(ValueError, match="unknown randomization.*available.*default"):
        load_randomization("no_such_ranges")
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_randomization(tmp_path / "missing.yaml")
    (tmp_path / "r.yaml").write_text("mass: [0.9, 1.1]\nk_thrust: [2, 1]\n")
    with pytest.raises(ValueError, match="k_thrust.*r.yaml"):
        load_randomization(tmp_path / "r.yaml")


def test_drawn_factors_recover_the_sampled_factors():
    base = load_params("crazyflie_x")
    rand = load_randomization("corners")
    ps = jax.vmap(lambda k: sample_params(k, base, rand))(
        jax.random.split(jax.random.PRNGKey(2), 64)
    )
    f = np.asarray(jax.vmap(lambda p: drawn_factors(p, base))(ps))
    np.testing.assert_allclose(f[:, 0], np.asarray(ps.mass / base.mass), rtol=1e-6)
    assert f.shape[1] == drawn_factors(base, base).shape[0]
    # Randomised entries lie in [0.8, 1.2] and vary; the nominal vehicle gives ones.
    assert f.min() >= 0.8 - 1e-6 and f.max() <= 1.2 + 1e-6 and f.std(axis=0).max() > 0.1
    np.testing.assert_array_equal(np.asarray(drawn_factors(base, base)), 1.0)
    heavy = base.replace(mass=1.2 * base.mass, k_thrust=0.8 * base.k_thrust)
    g = np.asarray(drawn_factors(heavy, base))
    assert sorted(np.round(g, 6).tolist()).count(1.0) == len(g) - 2
    assert {round(float(v), 6) for v in g if abs(v - 1) > 1e-6} == {1.2, 0.8}


def test_non_finite_ranges_are_refused_and_yaml_floats_read(tmp_path):
    for rng in ([1, float("inf")], [float("nan"), 1.0], [0.9, float("nan")]):
        with pytest.raises(ValueError, match="randomization.mass"):
            Randomization.from_dict({"mass": rng})
    (tmp_path / "r.yaml").write_text("mass: [9e-1, 1.1e0]\nedge_probability: 3e-1\n")
    r = load_randomization(tmp_path / "r.yaml")
    assert r.ranges == (("mass", 0.9, 1.1),) and r.edge_probability == 0.3
    (tmp_path / "n.yaml").write_text("mass: [0.9, .inf]\n")
    with pytest.raises(ValueError, match="randomization.mass"):
        load_randomization(tmp_path / "n.yaml")
