import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.dynamics import hover_omega
from quadjax.envs import QuadEnv, Randomization, load_randomization, sample_params
from quadjax.params import load_params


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
    obs, s = jax.vmap(env.reset)(keys)
    assert len(np.unique(np.asarray(s.params.mass))) == 8
    # Same zero action, same start, different physics -> different motion.
    obs, s1, *_ = jax.vmap(env.step)(keys, s, jnp.zeros((8, 4)))
    assert np.std(np.asarray(s1.x[:, 9])) > 1e-4
    # The action mapping stays on the nominal vehicle (as a flight controller would).
    np.testing.assert_allclose(s.u_hover, jnp.broadcast_to(hover_omega(env.params), (8, 4)))
    masses = []
    for i in range(2):  # episodes of 2 steps: every second step is an auto-reset
        out = jax.vmap(env.step_autoreset)(
            jax.random.split(jax.random.PRNGKey(10 + i), 8), s, jnp.zeros((8, 4))
        )
        s = out[1]
        masses.append(np.asarray(s.params.mass))
    assert not np.allclose(masses[1], np.asarray(jax.vmap(env.reset)(keys)[1].params.mass))


@pytest.mark.parametrize(
    "data,match",
    [
        ({"wingspan": [0.9, 1.1]}, "unknown parameter"),
        ({"mass": [1.2, 0.8]}, "0 < low <= high"),
        ({"mass": [0.0, 1.2]}, "0 < low <= high"),
        ({"mass": 1.1}, "expected \\[low, high\\]"),
        ({"mass": ["a", "b"]}, "expected \\[low, high\\]"),
    ],
)
def test_bad_randomisation(data, match):
    with pytest.raises(ValueError, match=match):
        Randomization.from_dict(data)


def test_bad_randomisation_files(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_randomization("no_such_ranges")
    (tmp_path / "r.yaml").write_text("mass: [0.9, 1.1]\nk_thrust: [2, 1]\n")
    with pytest.raises(ValueError, match="k_thrust.*r.yaml"):
        load_randomization(tmp_path / "r.yaml")
