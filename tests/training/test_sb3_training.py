import pickle
import shutil
import tempfile

import jax
import numpy as np
import pytest
from helpers import tiny_config

pytest.importorskip("stable_baselines3")

from quadjax.training import CheckpointError, load_policy  # noqa: E402
from quadjax.training.checkpoint import latest_checkpoint  # noqa: E402
from quadjax.training.report import evaluate_run  # noqa: E402
from quadjax.training.sb3_ppo import train_sb3  # noqa: E402


@pytest.fixture(scope="module")
def sb3_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("sb3") / "run"
    scratch = tmp_path_factory.mktemp("tempdir")
    with pytest.MonkeyPatch.context() as mp:  # where SB3's default logger writes
        mp.setattr(tempfile, "tempdir", str(scratch))
        mp.delenv("SB3_LOGDIR", raising=False)
        summary = train_sb3(tiny_config("sb3", task="track"), run, show_progress=False)
    return run, summary, scratch


def test_sb3_training_leaves_no_logger_folders_behind(sb3_run):
    # SB3's default logger makes a temp-dir SB3-<date> folder per run; the trainer's own
    # logging goes to the run folder instead. (torch may keep its own caches there.)
    assert not list(sb3_run[2].glob("SB3-*"))


def test_sb3_run_and_exported_policy_matches_sb3(sb3_run):
    from stable_baselines3 import PPO

    run, summary, _ = sb3_run
    assert summary["steps"] >= 256
    ckpt = latest_checkpoint(run)
    assert (ckpt / "sb3_model.zip").exists() and (run / "progress.jsonl").exists()
    policy = load_policy(run)
    assert policy.trainer == "sb3" and policy.task == "track"
    model = PPO.load(ckpt / "sb3_model.zip", device="cpu")
    env = policy.make_env()
    obs, _ = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 6))
    obs = np.asarray(obs)
    # Observations are normalised as in training (VecNormalize statistics saved alongside).
    stats = pickle.loads((ckpt / "vec_normalize.pkl").read_bytes())
    want, _ = model.predict(stats.normalize_obs(obs), deterministic=True)
    assert not np.allclose(stats.normalize_obs(obs), obs)
    np.testing.assert_allclose(np.asarray(policy(obs)), want, rtol=1e-5, atol=1e-5)


def test_sb3_resume_keeps_counting(sb3_run, tmp_path):
    run, summary, _ = sb3_run
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    more = train_sb3(tiny_config("sb3", task="track", num_timesteps=512), copy, resume=True)
    assert more["steps"] >= 512 > summary["steps"]


def test_cross_trainer_checkpoints_are_refused(sb3_run, tmp_path):
    from quadjax.training.brax_ppo import train_brax

    run, _, _ = sb3_run
    with pytest.raises(CheckpointError, match="'sb3' trainer, not 'brax'"):
        load_policy(run, trainer="brax")
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    with pytest.raises(ValueError, match="trainer"):
        train_brax(tiny_config("brax", task="track"), copy, resume=True)


def test_evaluate_sb3_tracking_report(sb3_run, tmp_path):
    run, _, _ = sb3_run
    report = evaluate_run(run, episodes=4, json_path=tmp_path / "t.json", plots=False, gif=False)
    assert report["task"] == "track" and report["episodes"] == 4
    for key in ("success_rate", "crash_rate", "rmse_m", "episodes"):
        assert key in report and key in report["baseline"]


def test_sb3_reward_normalisation_is_saved_and_resumed(tmp_path):
    # normalize_rewards scales PPO's rewards by the running return's std; the statistics
    # travel with the checkpoint (resume continues them), while the exported policy sees
    # raw observations when only rewards are normalised.
    cfg = tiny_config("sb3", normalize_rewards=True, normalize_observations=False)
    train_sb3(cfg, tmp_path / "run", show_progress=False)
    stats = pickle.loads((latest_checkpoint(tmp_path / "run") / "vec_normalize.pkl").read_bytes())
    assert stats.norm_reward and not stats.norm_obs and stats.ret_rms.count > 1
    count = stats.ret_rms.count
    cfg["ppo"]["num_timesteps"] = 512
    train_sb3(cfg, tmp_path / "run", resume=True, show_progress=False)
    again = pickle.loads((latest_checkpoint(tmp_path / "run") / "vec_normalize.pkl").read_bytes())
    assert again.ret_rms.count > count
    policy = load_policy(tmp_path / "run")
    obs = np.zeros((2, policy.make_env().observation_size), np.float32)
    assert np.all(np.isfinite(np.asarray(policy(obs))))
    with pytest.raises(ValueError, match="normalize_rewards"):
        train_sb3(tiny_config("sb3", normalize_rewards=1), tmp_path / "bad")
