import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.envs import QuadEnv


def test_batched_autoreset_matches_per_drone_semantics():
    env = QuadEnv("hover", episode_seconds=0.02, p_at_target=1.0)
    obs, s = env.reset_batch(jax.random.PRNGKey(0), 6)
    s = s._replace(t=s.t.at[:3].set(1))  # half the batch ends on this step
    out = jax.jit(env.step_autoreset_batch)(jax.random.PRNGKey(1), s, jnp.zeros((6, 4)))
    obs2, s2, rew, term, trunc, final_obs, _ = out
    assert np.array_equal(np.asarray(trunc), [True] * 3 + [False] * 3)
    assert np.all(s2.t[:3] == 0) and np.all(s2.t[3:] == 1)
    np.testing.assert_allclose(final_obs[3:], obs2[3:])  # not ended: same observation
    # no episode ended: the reset branch is skipped and the states just step
    s = s._replace(t=jnp.zeros_like(s.t))
    out = env.step_autoreset_batch(jax.random.PRNGKey(1), s, jnp.zeros((6, 4)))
    assert np.all(out[1].t == 1)


def test_params_and_options_errors():
    with pytest.raises(ValueError, match="params: expected a preset"):
        QuadEnv("hover", params=3.0)
    with pytest.raises(ValueError, match="unknown preset"):
        QuadEnv("hover", params="no_such_drone")
    with pytest.raises(ValueError, match="motor_dynamics"):
        QuadEnv("hover", motor_dynamics="on")
    with pytest.raises(ValueError, match="randomization"):
        QuadEnv("hover", randomization=3)
