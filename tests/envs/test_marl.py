"""The swarm tasks through JaxMARL and PettingZoo: every task, the APIs' own checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.tasks.swarm import SWARM_TASKS

# swap in make test; the other two tasks in make test-all
TASKS = [t if t == "swap" else pytest.param(t, marks=pytest.mark.slow) for t in SWARM_TASKS]


@pytest.mark.parametrize("task", TASKS)
def test_pettingzoo_parallel_api(task):
    from pettingzoo.test import parallel_api_test

    from quadjax.envs.pettingzoo_env import QuadjaxSwarmParallelEnv

    env = QuadjaxSwarmParallelEnv(task=task, num_drones=3, radius=0.5, episode_seconds=0.3)
    parallel_api_test(env, num_cycles=40)  # past the 30-step episode
    obs, infos = env.reset(seed=1)
    assert set(obs) == set(env.possible_agents) and obs["drone_0"].shape == (43,)
    hover = {a: np.zeros(4, np.float32) for a in env.agents}
    for _ in range(30):
        obs, rewards, term, trunc, infos = env.step(hover)
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    assert infos["drone_0"]["collisions"] == 0
    with pytest.raises(ValueError, match=r"actions\['drone_0'\]: expected shape \(4,\)"):
        env.reset(seed=0)
        env.step({a: np.zeros(3) for a in env.possible_agents})


@pytest.mark.parametrize("task", TASKS)
def test_jaxmarl_env_steps_resets_and_vmaps(task):
    from quadjax.envs.jaxmarl_env import QuadjaxSwarmEnv

    env = QuadjaxSwarmEnv(task=task, num_drones=3, radius=0.5, episode_seconds=0.05)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    obs, state = jax.vmap(env.reset)(keys)
    assert obs["drone_2"].shape == (4, 43) and env.agents == ["drone_0", "drone_1", "drone_2"]
    assert env.observation_space("drone_0").shape == (43,)
    actions = {a: jnp.zeros((4, 4)) for a in env.agents}
    step = jax.jit(jax.vmap(env.step))
    for i in range(5):  # the 5-step episodes end on the 5th: every world starts anew
        obs, state, rewards, dones, infos = step(keys + i, state, actions)
    assert bool(jnp.all(dones["__all__"])) and bool(jnp.all(state.t == 0))
    assert rewards["drone_1"].shape == (4,) and bool(jnp.all(infos["collisions"] == 0))
    one_obs, one_state = env.reset(keys[0])
    out = env.step(keys[1], one_state, {a: jnp.zeros(4) for a in env.agents}, one_state)
    assert int(out[1].t) == 1
