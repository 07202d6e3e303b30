"""Every task in every adapter, and every adapter through pickle and deepcopy."""

import copy
import pickle

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax  # noqa: F401  (registers the Gymnasium ids)
from quadjax.envs import QuadEnv, StepResult
from quadjax.registry import TASK_MODULES, brax_name, get_task, gym_id, task_names

TASKS = list(TASK_MODULES)  # the shipped tasks (a test file may register its own)
NEW = ["reach"]  # hover and track have their own adapter tests; the third task runs here
SHORT = {"episode_seconds": 0.03}  # 3 control steps: every test sees an auto-reset


def test_registry_lists_three_tasks_and_derives_ids():
    assert TASKS == ["hover", "track", "reach"] == task_names()[:3]
    assert gym_id("reach") == "quadjax/Reach-v0" and brax_name("reach") == "quadjax_reach"
    with pytest.raises(ValueError, match="unknown task 'fly'.*reach"):
        QuadEnv("fly")
    assert pickle.loads(pickle.dumps(get_task("track"))) is get_task("track")


@pytest.mark.parametrize("task", NEW)
def test_quadenv_batch_autoreset(task):
    env = QuadEnv(task, **SHORT)
    obs, s = env.reset_batch(jax.random.PRNGKey(0), 3)
    step = jax.jit(env.step_autoreset_batch)
    for i in range(3):
        out = step(jax.random.PRNGKey(i), s, jnp.zeros((3, env.action_size)))
        s = out.state
    assert isinstance(out, StepResult) and bool(out.truncated.all())
    assert np.all(np.asarray(s.t) == 0) and obs.shape == (3, env.observation_size)


@pytest.mark.parametrize("task", NEW)
def test_gymnasium_single_and_vector(task):
    env = gym.make(gym_id(task), **SHORT)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for _ in range(3):
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert trunc
    for mode in ("SameStep", "NextStep"):
        venv = gym.make_vec(gym_id(task), num_envs=2, autoreset_mode=mode, **SHORT)
        venv.reset(seed=1)
        for _ in range(3):
            obs, r, term, trunc, info = venv.step(np.zeros(venv.action_space.shape, np.float32))
        assert trunc.all() and obs.shape == venv.observation_space.shape
        assert ("final_obs" in info) == (mode == "SameStep")


@pytest.mark.brax
@pytest.mark.parametrize("task", NEW)
def test_brax_sb3_and_gymnax(task):
    from brax import envs

    import quadjax.envs.brax_env  # noqa: F401
    from quadjax.envs.gymnax_env import make
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    benv = envs.get_environment(brax_name(task), **SHORT)
    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
    state = jax.jit(benv.step)(state, jnp.zeros(benv.action_size))
    assert state.obs.shape == (benv.observation_size,) and np.isfinite(float(state.reward))

    venv = QuadjaxVecEnv(task, num_envs=2, **SHORT)
    venv.reset()
    for _ in range(3):
        obs, rew, dones, infos = venv.step(np.zeros((2, venv.action_space.shape[0]), np.float32))
    assert dones.all() and "terminal_observation" in infos[0]

    genv, params = make(task, **SHORT)
    obs, s = genv.reset(jax.random.PRNGKey(0), params)
    obs, s, r, term, trunc, info = genv.step(
        jax.random.PRNGKey(1), s, jnp.zeros(genv.num_actions), params
    )
    assert obs.shape == genv.observation_space(params).shape


def _roundtrips(obj):
    return pickle.loads(pickle.dumps(obj)), copy.deepcopy(obj)


@pytest.mark.brax
def test_every_adapter_pickles_and_deepcopies():
    from brax import envs

    import quadjax.envs.brax_env  # noqa: F401
    from quadjax.envs.gym_env import QuadjaxGymEnv, QuadjaxVectorEnv
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    env = QuadEnv("track", randomization="default")
    for clone in _roundtrips(env):
        assert clone.config == env.config and clone.task is env.task
        assert clone.randomization == env.randomization
        np.testing.assert_array_equal(clone.params.inertia, env.params.inertia)
    for clone in _roundtrips(envs.get_environment("quadjax_hover")):
        assert clone.observation_size == 22

    single = QuadjaxGymEnv("hover")
    ref = single.reset(seed=3)[0]
    vec = QuadjaxVectorEnv("hover", num_envs=2)
    vec.reset(seed=3)
    sb3 = QuadjaxVecEnv("hover", num_envs=2)
    sb3.reset()
    for original, clone in (
        (single, pickle.loads(pickle.dumps(single))),
        (vec, copy.deepcopy(vec)),
    ):
        assert clone.quad_env.config == original.quad_env.config
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(single)).reset(seed=3)[0], ref)
    copy.deepcopy(vec).step(np.zeros((2, 4), np.float32))  # a running env keeps its episodes
    obs, *_ = pickle.loads(pickle.dumps(sb3)).step(np.zeros((2, 4), np.float32))
    assert obs.shape == (2, 22)


def test_vector_env_returns_jax_arrays_for_torch_wrappers():
    import torch
    from gymnasium.wrappers.vector import JaxToNumpy, JaxToTorch

    venv = JaxToTorch(gym.make_vec("quadjax/Hover-v0", num_envs=4, array_backend="jax"))
    obs, _ = venv.reset(seed=0)
    assert isinstance(obs, torch.Tensor) and obs.shape == (4, 22)
    obs, rew, term, trunc, info = venv.step(torch.zeros((4, 4)))
    assert isinstance(obs, torch.Tensor) and isinstance(rew, torch.Tensor)
    assert torch.isfinite(obs).all() and rew.shape == (4,)
    raw = gym.make_vec("quadjax/Hover-v0", num_envs=4, array_backend="jax")
    assert isinstance(raw.reset(seed=0)[0], jax.Array)
    obs_np, _ = JaxToNumpy(raw).reset(seed=0)
    np.testing.assert_allclose(obs_np, obs_ref := np.asarray(raw.reset(seed=0)[0]))
    assert obs_ref.shape == (4, 22)
    with pytest.raises(ValueError, match="array_backend"):
        gym.make_vec("quadjax/Hover-v0", num_envs=2, array_backend="torch")


def test_gymnasium_module_prefix_form():
    env = gym.make("quadjax:quadjax/Reach-v0")
    assert env.unwrapped.quad_env.task_name == "reach"
