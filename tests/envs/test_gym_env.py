import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import quadjax.envs  # noqa: F401  (registers the ids)
from quadjax.envs.gym_env import QuadjaxVectorEnv


@pytest.mark.parametrize("env_id", ["quadjax/Hover-v0", "quadjax/Track-v0"])
def test_single_env_passes_gymnasium_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert isinstance(r, float) and "pos_error" in info


def test_single_env_seeding_is_reproducible():
    env = gym.make("quadjax/Hover-v0")
    a = env.reset(seed=7)[0]
    b = env.reset(seed=7)[0]
    c = env.reset(seed=8)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    with pytest.raises(ValueError, match="seed"):
        env.unwrapped.reset(seed="7")


def test_single_env_truncates_and_rejects_bad_actions():
    env = gym.make("quadjax/Hover-v0", episode_seconds=0.05, p_at_target=1.0)
    env.reset(seed=0)
    for _ in range(5):
        obs, r, term, trunc, _ = env.step(np.zeros(4, np.float32))
    assert trunc and not term
    with pytest.raises(ValueError, match="action: expected shape"):
        env.unwrapped.step(np.zeros(3))
    obs, r, *_ = env.unwrapped.step(np.array([np.nan, 0, 0, 0], np.float32))
    assert np.all(np.isfinite(obs)) and np.isfinite(r)


def test_make_vec_is_native_and_declares_autoreset_mode():
    venv = gym.make_vec("quadjax/Hover-v0", num_envs=16)
    assert isinstance(venv.unwrapped, QuadjaxVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (16, 22)
    obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert r.shape == (16,) and term.dtype == bool and info["pos_error"].shape == (16,)


def _force_termination(venv, n):
    # Full thrust on one side flips drones out of the 0.6 m box within a second.
    act = np.tile(np.array([1.0, 1.0, -1.0, -1.0], np.float32), (n, 1))
    for i in range(200):
        out = venv.step(act)
        if out[2].any():
            return i, out
    raise AssertionError("no termination")


def test_next_step_autoreset_semantics():
    venv = QuadjaxVectorEnv("hover", num_envs=4, p_at_target=1.0)
    venv.reset(seed=1)
    _, (obs, r, term, trunc, info) = _force_termination(venv, 4)
    assert "final_obs" not in info
    done = term | trunc
    obs2, r2, term2, trunc2, _ = venv.step(np.zeros((4, 4), np.float32))
    # The step after a done: a reset, reward 0, not done, and the action is ignored.
    assert np.all(r2[done] == 0) and not term2[done].any() and not trunc2[done].any()
    np.testing.assert_allclose(obs2[done][:, 18:], 0.0)  # last action of a fresh episode
    assert np.abs(obs2[done][:, :3]).max() <= 0.2 + 1e-6


def test_same_step_autoreset_semantics():
    venv = gym.make_vec("quadjax/Hover-v0", num_envs=4, autoreset_mode="SameStep", p_at_target=1.0)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=1)
    _, (obs, r, term, trunc, info) = _force_termination(venv, 4)
    done = term | trunc
    assert np.array_equal(info["_final_obs"], done)
    final = info["final_obs"][done]
    assert np.abs(final[:, :3]).max() > 0.6  # the ended episode's last observation
    assert np.abs(obs[done][:, :3]).max() <= 0.2 + 1e-6  # already the new episode
    assert np.all(r[term] == -10.0)
    assert "pos_error" in info["final_info"] and np.array_equal(info["_final_info"], done)


def test_vector_env_bad_input():
    with pytest.raises(ValueError, match="autoreset_mode"):
        QuadjaxVectorEnv("hover", num_envs=2, autoreset_mode="Sometimes")
    with pytest.raises(ValueError, match="num_envs"):
        QuadjaxVectorEnv("hover", num_envs=0)
    venv = QuadjaxVectorEnv("hover", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions: expected shape"):
        venv.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=1.5)


def test_render_rgb_array():
    env = gym.make("quadjax/Track-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 1


def test_the_vector_envs_render_one_frame_of_the_batch():
    from quadjax.envs.gym_env import QuadjaxVectorEnv
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    vec = QuadjaxVectorEnv("track", num_envs=3, render_mode="rgb_array")
    assert vec.render() is None  # nothing to draw before a reset
    vec.reset(seed=0)
    frame = vec.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    sb3 = QuadjaxVecEnv("hover", num_envs=2, render_mode="rgb_array")
    sb3.reset()
    img = sb3.render()
    assert img is not None and img.shape == frame.shape
    assert QuadjaxVectorEnv("hover", num_envs=2).render() is None
    with pytest.raises(ValueError, match="render_mode: expected None or 'rgb_array'"):
        QuadjaxVectorEnv("hover", num_envs=2, render_mode="human")
