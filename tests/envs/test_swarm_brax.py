"""The swarm task as Brax rows: worlds start, end and restart together; PPO trains on it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.envs.swarm_brax import SwarmRowsEnv, wrap_swarm_for_training
from quadjax.tasks import swarm

pytestmark = pytest.mark.brax


def test_rows_are_drones_and_worlds_restart_together():
    env = SwarmRowsEnv(num_drones=3, radius=0.5, episode_seconds=0.05)
    wrapped = wrap_swarm_for_training(env, episode_length=env.episode_length)
    keys = jax.random.split(jax.random.PRNGKey(0), 4 * 3)
    state = jax.jit(wrapped.reset)(keys)
    assert state.obs.shape == (12, env.observation_size) and env.action_size == 4
    assert jax.tree.leaves(state.pipeline_state)[0].shape[0] == 4  # 4 worlds underneath
    # world 1 crashes (two drones on top of each other); the others run to the limit
    x = state.pipeline_state.x.at[1, 1, 0:3].set(state.pipeline_state.x[1, 0, 0:3])
    state = state.replace(pipeline_state=state.pipeline_state._replace(x=x))
    step = jax.jit(wrapped.step)
    state = step(state, jnp.zeros((12, 4)))
    done = np.asarray(state.done).reshape(4, 3)
    np.testing.assert_array_equal(done, [[0] * 3, [1] * 3, [0] * 3, [0] * 3])
    assert int(state.pipeline_state.t[1]) == 0 and int(state.pipeline_state.t[0]) == 1
    np.testing.assert_array_equal(np.asarray(state.metrics["collisions"]).reshape(4, 3)[1], 1)
    for _ in range(4):
        state = step(state, jnp.zeros((12, 4)))
    assert np.all(np.asarray(state.info["truncation"]).reshape(4, 3)[[0, 2, 3]] == 1)
    assert np.all(np.asarray(state.pipeline_state.t)[[0, 2, 3]] == 0)  # restarted
    with pytest.raises(ValueError, match="not whole worlds of 3 drones"):
        env.reset(jax.random.split(jax.random.PRNGKey(0), 4))


@pytest.mark.slow
def test_parameter_shared_ppo_trains_and_its_policy_flies_the_task():
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    env = SwarmRowsEnv(num_drones=3, radius=0.5, episode_seconds=0.2)
    make_net = lambda *a, **k: ppo_networks.make_ppo_networks(  # noqa: E731
        *a, policy_hidden_layer_sizes=(16,), value_hidden_layer_sizes=(16,), **k
    )
    make_policy, params, metrics = ppo.train(
        environment=env,
        num_timesteps=1200,
        episode_length=env.episode_length,
        num_envs=6,
        batch_size=6,
        num_minibatches=2,
        unroll_length=5,
        num_updates_per_batch=1,
        num_evals=2,
        num_eval_envs=6,
        network_factory=make_net,
        wrap_env_fn=wrap_swarm_for_training,
        seed=0,
    )
    assert np.isfinite(float(metrics["eval/episode_reward"]))
    assert "eval/episode_collisions" in metrics
    policy = make_policy(params, deterministic=True)
    out = swarm.rollout(
        jax.random.PRNGKey(3),
        env.params,
        env.config,
        lambda obs, s: policy(obs, jax.random.PRNGKey(0))[0],
    )
    assert out["final_pos_error"].shape == (3,) and bool(jnp.isfinite(out["min_separation"]))
