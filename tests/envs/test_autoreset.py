"""The one auto-reset: bounded re-draws, ready starts, one drone, and the adapters' factory."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.envs import QuadEnv
from quadjax.envs.autoreset import auto_reset, where_rows
from quadjax.envs.core import as_quad_env


def _draw(key):
    return jax.random.normal(key, (3,)), {"t": jnp.int32(0)}


def _stepped(n):
    return jnp.arange(3 * n, dtype=jnp.float32).reshape(n, 3), {"t": jnp.full(n, 7, jnp.int32)}


@pytest.mark.parametrize("max_resets", [1, 2, 5, None])
def test_bounded_redraws_equal_drawing_every_start(max_resets):
    n = 10
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    all_drawn = jax.vmap(_draw)(keys)
    for done in (
        np.zeros(n, bool),
        np.eye(n, dtype=bool)[3],
        np.arange(n) % 3 == 0,  # 4 rows: more than a batch of 1 or 2
        np.ones(n, bool),
    ):
        done = jnp.asarray(done)
        got = jax.jit(lambda d: auto_reset(d, _stepped(n), _draw, keys, max_resets))(done)
        want = where_rows(done, all_drawn, _stepped(n))
        for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_array_equal(x, y)
        assert np.all(np.asarray(got[1]["t"]) == np.where(np.asarray(done), 0, 7))


def test_ready_starts_and_one_drone():
    n = 4
    ready = (jnp.zeros((n, 3)), {"t": jnp.zeros(n, jnp.int32)})
    done = jnp.array([True, False, True, False])
    obs, st = auto_reset(done, _stepped(n), ready)
    np.testing.assert_array_equal(obs[1], _stepped(n)[0][1])
    np.testing.assert_array_equal(obs[0], 0.0)
    np.testing.assert_array_equal(st["t"], [0, 7, 0, 7])
    # One drone (a scalar flag): drawn with its key where its episode ended.
    key = jax.random.PRNGKey(1)
    one = (jnp.ones(3), {"t": jnp.int32(7)})
    np.testing.assert_array_equal(auto_reset(jnp.array(True), one, _draw, key)[0], _draw(key)[0])
    np.testing.assert_array_equal(auto_reset(jnp.array(False), one, _draw, key)[0], 1.0)
    # vmapped over drones, as a gymnax user does: the same as the batch
    keys = jax.random.split(key, n)
    batch = jax.vmap(lambda d, s, k: auto_reset(d, s, _draw, k))(done, _stepped(n), keys)
    np.testing.assert_array_equal(batch[0], auto_reset(done, _stepped(n), _draw, keys)[0])


def test_vector_step_resets_as_reset_batch_draws():
    """step_autoreset_batch: drone i's next start is reset_batch's i-th, for the ended ones."""
    env = QuadEnv("hover", max_pos_error=0.3)
    n = 12
    _, states = env.reset_batch(jax.random.PRNGKey(0), n)
    states = states._replace(x=states.x.at[:5, 0].set(0.5))  # five out of the box
    key = jax.random.PRNGKey(5)
    actions = jnp.ones((n, 4))
    out = jax.jit(env.step_autoreset_batch)(key, states, actions)
    plain = jax.vmap(env.step)(jax.random.split(jax.random.split(key)[0], n), states, actions)
    done = np.asarray(plain.terminated | plain.truncated)
    assert done.sum() == 5
    fresh_obs, _ = env.reset_batch(jax.random.split(key)[1], n)
    want = np.where(done[:, None], fresh_obs, plain.obs)
    np.testing.assert_allclose(out.obs, want, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out.final_obs, plain.obs, rtol=1e-6, atol=1e-6)


def test_adapters_take_a_ready_env_from_the_one_factory():
    env = QuadEnv("track", trajectory="circle")
    assert as_quad_env(env) is env
    assert as_quad_env("hover", w_pos=1.0).config.reward.w_pos == 1.0
    with pytest.raises(ValueError, match=r"options \['w_pos'\]: a ready QuadEnv takes no"):
        as_quad_env(env, w_pos=1.0)
    from quadjax.envs.gym_env import QuadjaxVectorEnv
    from quadjax.envs.gymnax_env import QuadjaxGymnaxEnv
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    for adapter in (
        QuadjaxGymnaxEnv(env),
        QuadjaxVectorEnv(env, num_envs=2),
        QuadjaxVecEnv(env, num_envs=2),
    ):
        assert adapter.quad_env is env
