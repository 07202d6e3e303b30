import pickle
import shutil
import tempfile

import jax
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from quadjax.training import CheckpointError, load_policy  # noqa: E402
from quadjax.training.checkpoint import latest_checkpoint  # noqa: E402
from quadjax.training.report import evaluate_run  # noqa: E402
from quadjax.training.sb3_ppo import build_model, train_sb3  # noqa: E402


@pytest.fixture(scope="module")
def sb3_run(tmp_path_factory, tiny_config):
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


def test_sb3_time_breakdown(sb3_run):
    t = sb3_run[1]["time_s"]
    # env_compile_s > 0: the trainer marked both moments (building the model, learning)
    assert t["env_compile_s"] > 0 and t["train_s"] > 0 and t["eval_s"] == 0
    parts = ["startup_s", "env_compile_s", "train_compile_s", "train_s", "eval_s"]
    assert sum(t[k] for k in parts) == pytest.approx(t["total_s"], abs=0.1)


def test_sb3_run_and_exported_policy_matches_sb3(sb3_run):
    run, summary, _ = sb3_run
    assert summary["steps"] >= 256
    ckpt = latest_checkpoint(run)
    assert (ckpt / "sb3_state.npz").exists() and (run / "progress.jsonl").exists()
    assert not list(ckpt.glob("*.pkl")) and not list(ckpt.glob("*.zip"))  # data only
    policy = load_policy(run)
    assert policy.trainer == "sb3" and policy.task == "track"
    model, stats, _ = build_model(policy.meta["config"], ckpt)  # rebuilt + data loaded
    assert model.num_timesteps == summary["steps"]
    env = policy.make_env()
    obs, _ = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 6))
    obs = np.asarray(obs)
    # Observations are normalised as in training (VecNormalize statistics saved alongside).
    want, _ = model.predict(stats.normalize_obs(obs), deterministic=True)
    assert not np.allclose(stats.normalize_obs(obs), obs)
    np.testing.assert_allclose(np.asarray(policy(obs)), want, rtol=1e-5, atol=1e-5)


class _Hostile:
    def __reduce__(self):
        import os

        return (os.system, (f"touch {MARKER}",))


MARKER = "/tmp/quadjax-hostile-pickle-ran"


def test_pickles_in_a_run_folder_are_refused_never_run(sb3_run, tmp_path, tiny_config):
    import os

    run, _, _ = sb3_run
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    ckpt = latest_checkpoint(copy)
    (ckpt / "vec_normalize.pkl").write_bytes(pickle.dumps(_Hostile()))
    if os.path.exists(MARKER):
        os.remove(MARKER)
    cfg = tiny_config("sb3", task="track", num_timesteps=512)
    with pytest.raises(CheckpointError, match="pickled files.*vec_normalize.pkl"):
        train_sb3(cfg, copy, resume=True, show_progress=False)
    assert not os.path.exists(MARKER)
    (ckpt / "vec_normalize.pkl").unlink()
    (ckpt / "sb3_state.npz").write_bytes(b"PK\x03\x04 garbled")
    with pytest.raises(CheckpointError, match="sb3_state.npz is corrupt"):
        train_sb3(cfg, copy, resume=True, show_progress=False)
    (ckpt / "manifest.json").write_text("{}")
    with pytest.raises(CheckpointError, match="manifest.json is corrupt"):
        load_policy(copy)


def test_sb3_resume_keeps_counting_and_the_config(sb3_run, tmp_path, tiny_config):
    run, summary, _ = sb3_run
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    saved = (copy / "config.yaml").read_text()
    more = train_sb3(tiny_config("sb3", task="track", num_timesteps=512), copy, resume=True)
    assert more["steps"] >= 512 > summary["steps"]
    assert (copy / "config.yaml").read_text() == saved  # a resume never rewrites it


@pytest.mark.brax
def test_cross_trainer_checkpoints_are_refused(sb3_run, tmp_path, tiny_config):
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


def test_sb3_reward_normalisation_is_saved_and_resumed(tmp_path, tiny_config):
    # normalize_rewards scales PPO's rewards by the running return's std; the statistics
    # travel with the checkpoint (resume continues them), while the exported policy sees
    # raw observations when only rewards are normalised.
    cfg = tiny_config("sb3", normalize_rewards=True, normalize_observations=False)
    train_sb3(cfg, tmp_path / "run", show_progress=False)

    def ret_count():
        with np.load(latest_checkpoint(tmp_path / "run") / "sb3_state.npz") as z:
            return float(z["norm/ret_rms/count"])

    count = ret_count()
    assert count > 1
    cfg["ppo"]["num_timesteps"] = 512
    train_sb3(cfg, tmp_path / "run", resume=True, show_progress=False)
    assert ret_count() > count
    policy = load_policy(tmp_path / "run")
    obs = np.zeros((2, policy.make_env().observation_size), np.float32)
    assert np.all(np.isfinite(np.asarray(policy(obs))))
    with pytest.raises(ValueError, match="normalize_rewards"):
        train_sb3(tiny_config("sb3", normalize_rewards=1), tmp_path / "bad")
