import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.logger import Logger  # noqa: E402

from quadjax.envs.gym_env import QuadjaxGymEnv  # noqa: E402
from quadjax.envs.sb3_env import QuadjaxVecEnv  # noqa: E402


@pytest.mark.parametrize("task", ["hover", "track"])
def test_single_env_passes_sb3_checker(task):
    check_env(QuadjaxGymEnv(task), warn=True)


def test_same_step_autoreset_with_terminal_observation():
    venv = QuadjaxVecEnv("hover", num_envs=4, p_at_target=1.0)
    venv.seed(3)
    venv.reset()
    act = np.tile(np.array([1.0, 1.0, -1.0, -1.0], np.float32), (4, 1))
    for _ in range(200):
        obs, rew, dones, infos = venv.step(act)
        if dones.any():
            break
    assert dones.any()
    for i in np.flatnonzero(dones):
        term_obs = infos[i]["terminal_observation"]
        assert np.abs(term_obs[:3]).max() > 0.6  # ended out of bounds
        assert infos[i]["TimeLimit.truncated"] is False
        assert np.abs(obs[i, :3]).max() <= 0.2 + 1e-6  # new episode already
    assert all(infos[i] == {} for i in np.flatnonzero(~dones))


def test_time_limit_is_flagged_for_bootstrapping():
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(QuadjaxVecEnv("hover", num_envs=3, p_at_target=1.0, episode_seconds=0.03))
    venv.reset()
    for _ in range(3):
        obs, rew, dones, infos = venv.step(np.zeros((3, 4), np.float32))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["episode"]["l"] == 3 for info in infos)


def test_seeding_and_bad_input():
    a = QuadjaxVecEnv("hover", num_envs=2)
    a.seed(5)
    b = QuadjaxVecEnv("hover", num_envs=2)
    b.seed(5)
    np.testing.assert_array_equal(a.reset(), b.reset())
    with pytest.raises(ValueError, match="actions: expected shape"):
        a.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="seed"):
        a.seed("5")
    with pytest.raises(ValueError, match="num_envs"):
        QuadjaxVecEnv("hover", num_envs=-1)
    assert a.get_attr("action_size") == [4, 4] and a.env_is_wrapped(object) == [False, False]


def test_ppo_learn_smoke():
    venv = QuadjaxVecEnv("hover", num_envs=16, randomization="default")
    model = PPO(
        "MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1,
        policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu",
    )  # fmt: skip
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<date> folder in /tmp
    model.learn(total_timesteps=512)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (16, 4) and np.all(np.isfinite(action))
