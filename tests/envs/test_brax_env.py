import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax import envs
from brax.envs.wrappers import training as brax_training
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

import quadjax.envs.brax_env  # noqa: F401

pytestmark = pytest.mark.brax


@pytest.mark.parametrize("name,obs_size", [("quadjax_hover", 22), ("quadjax_track", 31)])
def test_registered_and_steps(name, obs_size):
    env = envs.get_environment(name)
    assert env.observation_size == obs_size and env.action_size == 4
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    state = jax.jit(env.step)(state, jnp.zeros(4))
    assert state.obs.shape == (obs_size,) and np.isfinite(float(state.reward))
    assert "pos_error" in state.metrics


def test_training_wrappers_autoreset_draws_new_states():
    from quadjax.envs.brax_env import wrap_for_training

    env = envs.get_environment("quadjax_hover", randomization="default")
    wrapped = wrap_for_training(env, episode_length=3)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 16))
    first_x = state.pipeline_state.x
    first_mass = state.pipeline_state.params.mass
    step = jax.jit(wrapped.step)
    for _ in range(3):
        state = step(state, jnp.zeros((16, 4)))
    assert np.all(state.done == 1) and np.all(state.info["truncation"] == 1)
    # After the auto-reset: fresh initial states and physics, not the first ones.
    assert not np.allclose(state.pipeline_state.x, first_x)
    assert not np.allclose(state.pipeline_state.params.mass, first_mass)
    assert np.all(state.pipeline_state.t == 0)
    np.testing.assert_allclose(
        state.obs[:, :3], state.pipeline_state.x[:, :3] - state.pipeline_state.ref, atol=1e-6
    )
    # Brax's own wrapping runs too; its auto-reset restarts from each drone's first start.
    theirs = brax_training.wrap(env, episode_length=3)
    state = jax.jit(theirs.reset)(jax.random.split(jax.random.PRNGKey(0), 16))
    for _ in range(3):
        state = jax.jit(theirs.step)(state, jnp.zeros((16, 4)))
    np.testing.assert_array_equal(state.pipeline_state.x, first_x)


def test_quadjax_autoreset_draws_only_where_episodes_end():
    """AutoResetWrapper = drawing every drone's next start at every step and selecting.

    The same episodes, whether the starts come in batches of 2 (no start, one batch,
    several batches on one step) or all at once: each drone's depends only on its key.
    """
    from quadjax.envs.autoreset import where_rows
    from quadjax.envs.brax_env import RESET_KEY, AutoResetWrapper, wrap_for_training

    # Starts that leave the 0.3 m box at different steps (crashes) plus time limits.
    env = envs.get_environment(
        "quadjax_hover",
        randomization="default",
        privileged_obs=True,
        max_pos_error=0.3,
        pos_range=0.25,
        vel_range=2.0,
    )
    n = 16
    ours = wrap_for_training(env, episode_length=8)
    assert isinstance(ours, AutoResetWrapper)
    ours.max_resets = 2
    inner = ours.env  # Episode(Vmap(env)): no auto-reset

    def reference_step(state, action):
        state = state.replace(done=jnp.zeros_like(state.done))
        state = inner.step(state, action)
        fresh = jax.vmap(env.fresh_start)(state.info[RESET_KEY])
        obs, ps = where_rows(state.done != 0, fresh, (state.obs, state.pipeline_state))
        return state.replace(obs=obs, pipeline_state=ps)

    def reference(state, action):  # the step count restarts, as in the wrapper
        steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
        state.info.update(steps=steps)
        return reference_step(state, action)

    keys = jax.random.split(jax.random.PRNGKey(3), n)
    a = b = jax.jit(ours.reset)(keys)
    step_a, step_b = jax.jit(reference), jax.jit(ours.step)
    ended = set()
    for i in range(30):
        act = jax.random.uniform(jax.random.PRNGKey(100 + i), (n, 4), minval=-1, maxval=1)
        a, b = step_a(a, act), step_b(b, act)
        ended.add(min(int(b.done.sum()), 3))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5)
    assert ended == {0, 1, 2, 3}  # 3: more than max_resets ended on one step (a loop)
    assert "first_obs" not in b.info  # no fresh start carried along
    with pytest.raises(ValueError, match="max_resets: must be >= 1"):
        AutoResetWrapper(ours.env, max_resets=0)


def test_privileged_observation_adds_the_physics_for_the_critic():
    plain = envs.get_environment("quadjax_hover", randomization="corners")
    env = envs.get_environment("quadjax_hover", randomization="corners", privileged_obs=True)
    assert env.observation_size == {"state": (22,), "privileged_state": (22 + env.num_factors,)}
    keys = jax.random.split(jax.random.PRNGKey(0), 32)
    s, s0 = jax.vmap(env.reset)(keys), jax.vmap(plain.reset)(keys)
    np.testing.assert_array_equal(s.obs["state"], s0.obs)  # the policy sees the same
    priv = s.obs["privileged_state"]
    assert priv.shape == (32, 22 + env.num_factors)
    np.testing.assert_array_equal(priv[:, :22], s0.obs)
    mass = s.pipeline_state.params.mass / env.quad_env.params.mass
    np.testing.assert_allclose(priv[:, 22], mass - 1.0, atol=1e-6)  # first factor: mass
    assert np.ptp(np.asarray(priv[:, 22:]), axis=0).max() > 0.3  # it differs per episode
    # Through Brax's training wrappers: steps and auto-resets keep the dict, fresh physics.
    wrapped = brax_training.wrap(env, episode_length=2)
    w = jax.jit(wrapped.reset)(keys)
    step = jax.jit(wrapped.step)
    for _ in range(2):
        w = step(w, jnp.zeros((32, 4)))
    assert set(w.obs) == {"state", "privileged_state"}
    np.testing.assert_array_equal(w.obs["privileged_state"][:, :22], w.obs["state"])
    mass = w.pipeline_state.params.mass / env.quad_env.params.mass
    np.testing.assert_allclose(w.obs["privileged_state"][:, 22], mass - 1.0, atol=1e-6)
    with pytest.raises(ValueError, match="privileged_obs: expected true or false"):
        envs.get_environment("quadjax_hover", privileged_obs="yes")


@pytest.mark.slow
def test_ppo_train_smoke():
    from quadjax.envs.brax_env import wrap_for_training

    env = envs.get_environment("quadjax_hover", max_pos_error=0.3)  # some crashes
    make_net = lambda *a, **k: ppo_networks.make_ppo_networks(  # noqa: E731
        *a, policy_hidden_layer_sizes=(16, 16), value_hidden_layer_sizes=(16, 16), **k
    )
    runs = [
        ppo.train(
            environment=env,
            num_timesteps=2000,
            episode_length=30,
            num_envs=8,
            batch_size=8,
            num_minibatches=2,
            unroll_length=5,
            num_updates_per_batch=1,
            num_evals=2,
            num_eval_envs=8,
            network_factory=make_net,
            seed=0,
            **wrap,
        )
        for wrap in ({}, {"wrap_env_fn": wrap_for_training})
    ]
    (_, _, metrics), (make_policy, params, metrics_ours) = runs
    # Both wrappings train (Brax's restarts drones from their first starts, quadjax's
    # from fresh ones: other episodes, so other weights).
    assert np.isfinite(float(metrics["eval/episode_reward"]))
    assert np.isfinite(float(metrics_ours["eval/episode_reward"]))
    policy = make_policy(params, deterministic=True)
    state = env.reset(jax.random.PRNGKey(1))
    action, _ = policy(state.obs, jax.random.PRNGKey(2))
    assert action.shape == (4,) and np.all(np.abs(action) <= 1.0)


def test_env_step_on_two_host_devices(run_on_two_host_devices):
    code = textwrap.dedent(
        """
        import jax, jax.numpy as jnp, numpy as np
        import quadjax.envs.brax_env
        from brax import envs
        assert jax.local_device_count() == 2
        env = envs.get_environment("quadjax_hover", randomization="default")
        keys = jax.random.split(jax.random.PRNGKey(0), 8)
        act = jax.random.uniform(jax.random.PRNGKey(1), (8, 4), minval=-1, maxval=1)
        single = jax.vmap(env.step)(jax.vmap(env.reset)(keys), act)
        pstep = jax.pmap(jax.vmap(env.step))
        preset = jax.pmap(jax.vmap(env.reset))
        multi = pstep(preset(keys.reshape(2, 4, -1)), act.reshape(2, 4, 4))
        np.testing.assert_allclose(np.asarray(multi.obs).reshape(8, -1), np.asarray(single.obs),
                                   rtol=1e-5, atol=1e-5)
        print("MULTI_OK")
        """
    )
    run_on_two_host_devices(code, "MULTI_OK")
