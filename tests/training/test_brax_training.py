import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from quadjax.training import CheckpointError, load_policy  # noqa: E402
from quadjax.training.brax_ppo import train_brax  # noqa: E402
from quadjax.training.checkpoint import latest_checkpoint, read_file, read_meta  # noqa: E402
from quadjax.training.policy import brax_from_bytes  # noqa: E402
from quadjax.training.report import evaluate_run  # noqa: E402


@pytest.fixture(scope="module")
def brax_run(tmp_path_factory, tiny_config):
    run = tmp_path_factory.mktemp("brax") / "run"
    summary = train_brax(tiny_config("brax"), run, show_progress=False)
    return run, summary


def test_run_folder_has_checkpoint_config_logs(brax_run):
    run, summary = brax_run
    assert summary["steps"] >= 400
    assert (run / "config.yaml").exists() and (run / "train_summary.json").exists()
    ckpts = sorted((run / "checkpoints").iterdir())
    assert len(ckpts) == 2  # one per evaluation after the start (num_evals = 3)
    assert all((c / "policy.msgpack").exists() and (c / "meta.json").exists() for c in ckpts)
    # No in-loop evaluation by default (ppo.run_evals): no step-0 record, training metrics
    # per epoch (the stages test below runs Brax's evaluator).
    lines = [json.loads(x) for x in (run / "progress.jsonl").read_text().splitlines()]
    assert [r["step"] > 0 for r in lines] == [True, True]
    assert all("training/sps" in r and "eval/episode_reward" not in r for r in lines)
    assert any((run / "tb").iterdir())  # TensorBoard event file


def test_time_breakdown_adds_up(brax_run):
    run, summary = brax_run
    t = json.loads((run / "train_summary.json").read_text())["time_s"]
    assert t == summary["time_s"]
    parts = ["startup_s", "env_compile_s", "train_compile_s", "train_s", "eval_s"]
    assert all(t[k] >= 0 for k in parts)
    assert t["eval_s"] == 0 and t["env_compile_s"] > 0  # no in-loop evaluation
    assert sum(t[k] for k in parts) == pytest.approx(t["total_s"], abs=0.1)


def test_loaded_policy_matches_brax_inference(brax_run):
    from brax.training.agents.ppo import networks as ppo_networks

    from quadjax.training.policy import brax_from_bytes, brax_networks

    run, _ = brax_run
    policy = load_policy(run)
    assert policy.trainer == "brax" and policy.task == "hover"
    meta = policy.meta
    ckpt = latest_checkpoint(run)
    params = brax_from_bytes(meta, (ckpt / "policy.msgpack").read_bytes())
    nets = brax_networks(meta["obs_size"], meta["action_size"], meta["network"])
    ref = ppo_networks.make_inference_fn(nets)(params, deterministic=True)
    env = policy.make_env()
    obs, _ = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 5))
    want = ref(obs, jax.random.PRNGKey(1))[0]
    got = policy(obs)
    assert got.shape == (5, 4)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-6)
    assert float(jnp.abs(got).max()) <= 1.0


def test_resume_continues_and_existing_folder_is_refused(brax_run, tmp_path, tiny_config):
    import shutil

    run, summary = brax_run
    with pytest.raises(FileExistsError, match="--resume"):
        train_brax(tiny_config("brax"), run, show_progress=False)
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    more = train_brax(tiny_config("brax", num_timesteps=900), copy, resume=True)
    assert more["steps"] > summary["steps"]
    # the budget is reached: resuming again trains nothing
    again = train_brax(tiny_config("brax", num_timesteps=900), copy, resume=True)
    assert again["message"] == "budget already trained"
    with pytest.raises(ValueError, match="task"):
        train_brax(tiny_config("brax", task="track"), copy, resume=True)


@pytest.mark.slow
def test_stages_continue_the_run_with_their_own_settings(tmp_path, tiny_config):
    # ppo.episode_length shortens the training episodes (hover_dr_brax: 2 s of the env's 5).
    # (run_evals: Brax's evaluator reports the episode lengths checked below)
    cfg = tiny_config("brax", episode_length=5, run_evals=True)  # env: 0.2 s = 20 steps
    stage = {"num_timesteps": 800, "learning_rate": 1e-5, "num_evals": 2, "episode_length": 20}
    cfg["stages"] = [stage]
    run = tmp_path / "run"
    summary = train_brax(cfg, run, show_progress=False)
    steps = sorted(int(c.name) for c in (run / "checkpoints").iterdir())
    assert steps[-1] == summary["steps"] >= 800 and steps[-2] >= 400
    logs = [json.loads(x) for x in (run / "progress.jsonl").read_text().splitlines()]
    lr = {d["step"]: d["training/learning_rate"] for d in logs if "training/learning_rate" in d}
    assert lr[steps[-1]] == pytest.approx(1e-5)  # the stage's own rate
    assert all(v == pytest.approx(1e-4) for k, v in lr.items() if k < 400)  # Brax's default
    length = {d["step"]: d["eval/avg_episode_length"] for d in logs}
    first = [v for k, v in length.items() if k < steps[-2]]  # the first stage's evaluations
    assert len(first) >= 2 and all(0 < v <= 5 for v in first)
    assert length[steps[-1]] > 5, length  # the stage's own, longer episodes
    # Evaluation (which flies env.episode_steps) keeps the env's episodes.
    assert load_policy(run).make_env().episode_steps == 20
    # A resumed run whose stages are all trained has nothing left to do.
    again = train_brax(cfg, run, resume=True, show_progress=False)
    assert again["message"] == "budget already trained"


@pytest.mark.slow
def test_privileged_critic_trains_and_the_policy_flies_from_the_observation(tmp_path, tiny_config):
    cfg = tiny_config("brax")
    cfg["env"]["randomization"] = "corners"
    cfg["network"]["value_obs"] = "privileged"
    cfg["ppo"]["normalize_observations_std_eps"] = 0.01  # a floor of 0.1 under the std
    run = tmp_path / "run"
    train_brax(cfg, run, show_progress=False)
    policy = load_policy(run)
    env = policy.make_env()
    n = env.observation_size
    assert policy.meta["obs_size"] == n and policy.meta["value_obs_size"] > n
    obs, _ = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 5))
    act = policy(obs)  # a plain observation: the physics are the critic's only
    assert act.shape == (5, 4) and np.all(np.abs(np.asarray(act)) <= 1)
    # The saved critic reads the longer observation; a resumed run restores it.
    ckpt = latest_checkpoint(run)
    norm, pol, value = brax_from_bytes(read_meta(ckpt), read_file(ckpt, "policy.msgpack"))
    assert norm.mean["privileged_state"].shape == (policy.meta["value_obs_size"],)
    # the floor holds on every feature (some are constant: their std would be 0)
    assert min(float(np.min(s)) for s in jax.tree.leaves(norm.std)) >= 0.1 * (1 - 1e-6)
    # The critic's first layer reads the privileged observation, the policy's the plain one.
    assert value["params"]["hidden_0"]["kernel"].shape[0] == policy.meta["value_obs_size"]
    assert pol["params"]["hidden_0"]["kernel"].shape[0] == n
    cfg["ppo"]["num_timesteps"] = 800
    assert train_brax(cfg, run, resume=True, show_progress=False)["steps"] >= 800
    cfg["network"]["value_obs"] = "observation"
    with pytest.raises(ValueError, match="network"):
        train_brax(cfg, run, resume=True, show_progress=False)


def test_evaluate_run_writes_report_with_baseline(brax_run, tmp_path):
    run, _ = brax_run
    path = tmp_path / "report.json"
    report = evaluate_run(run, episodes=6, json_path=path)
    data = json.loads(path.read_text())
    for key in ("success_rate", "crash_rate", "final_pos_error_m", "episodes", "control_effort"):
        assert key in data and key in data["baseline"]
    assert data["episodes"] == data["baseline"]["episodes"] == 6
    for name in ("report_flights.png", "report_paths.png", "report.gif"):
        assert (tmp_path / name).stat().st_size > 1000
    assert report["task"] == "hover"
    with pytest.raises(FileExistsError, match="--force"):
        evaluate_run(run, episodes=6, json_path=path)
    # the nominal evaluation lands in the run's summary: success beside precision
    summary = json.loads((run / "train_summary.json").read_text())["evaluation"]
    for key in ("success_rate", "final_pos_error_median_m", "within_1cm_rate", "within_2cm_rate"):
        assert summary[key] == data[key]
    assert summary["episodes"] == 6 and summary["report"] == str(path)
    heavy = tmp_path / "heavy.json"
    evaluate_run(run, episodes=4, json_path=heavy, perturb={"mass": 1.2}, plots=False, gif=False)
    assert json.loads((run / "train_summary.json").read_text())["evaluation"] == summary


def test_corrupt_or_missing_checkpoints_are_clear_errors(brax_run, tmp_path):
    import shutil

    run, _ = brax_run
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    ckpt = latest_checkpoint(bad)
    (ckpt / "policy.msgpack").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_policy(bad)
    (ckpt / "meta.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="meta.json is corrupt"):
        load_policy(bad)
    with pytest.raises(CheckpointError, match="no such run"):
        load_policy(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_policy(tmp_path / "empty")
    with pytest.raises(CheckpointError, match="'brax' trainer, not 'sb3'"):
        load_policy(run, trainer="sb3")
    with pytest.raises(CheckpointError, match="'hover' policy, not 'track'"):
        load_policy(run, task="track")


@pytest.mark.slow  # 40 s; the env on two devices stays fast: test_env_step_on_two_host_devices
def test_brax_ppo_data_parallel_on_two_host_devices(
    tmp_path, run_on_two_host_devices, tiny_config
):
    code = f"""
import jax, json
assert jax.local_device_count() == 2
import sys; sys.path.insert(0, {str(tmp_path.parent)!r})
from quadjax.training.brax_ppo import train_brax
cfg = {json.dumps(tiny_config("brax"))}
s = train_brax(cfg, {str(tmp_path / "run")!r}, show_progress=False)
assert s["steps"] >= 400
print("PPO_2DEV_OK")
"""
    run_on_two_host_devices(code, "PPO_2DEV_OK")


def test_report_paths_are_checked_before_any_work(brax_run, tmp_path):
    from quadjax.training.report import evaluate_run

    run, _ = brax_run
    (tmp_path / "r.json").mkdir()
    with pytest.raises(ValueError, match="folders, not files"):
        evaluate_run(run, episodes=2, json_path=tmp_path / "r.json", force=True)
    assert not (tmp_path / "r_flights.png").exists() and not list(tmp_path.glob("*.tmp"))
    with pytest.raises(ValueError, match="not writable"):
        evaluate_run(run, episodes=2, json_path="/proc/quadjax/r.json")
    with pytest.raises(ValueError, match="episodes"):
        evaluate_run(run, episodes=0, json_path=tmp_path / "x.json")


def test_resume_keeps_the_config_and_a_tampered_checkpoint_is_named(
    brax_run, tmp_path, tiny_config
):
    run, summary = brax_run
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    saved = (copy / "config.yaml").read_text()
    train_brax(tiny_config("brax"), copy, resume=True, show_progress=False)  # a no-op resume
    assert (copy / "config.yaml").read_text() == saved
    lines = (copy / "progress.jsonl").read_text().splitlines()
    steps = [json.loads(line)["step"] for line in lines]
    assert len(steps) == len(set(steps))
    ckpt = sorted((copy / "checkpoints").iterdir())[-1]
    meta = json.loads((ckpt / "meta.json").read_text())
    meta["network"]["activation"] = "swish"
    (ckpt / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="meta.json is corrupt"):
        load_policy(copy)


def test_a_policy_with_non_finite_weights_is_refused(brax_run, tmp_path):
    from quadjax.training.checkpoint import write_checkpoint
    from quadjax.training.policy import brax_from_bytes, brax_to_bytes

    run, _ = brax_run
    ckpt = latest_checkpoint(run)
    meta = read_meta(ckpt)
    params = brax_from_bytes(meta, read_file(ckpt, "policy.msgpack"))
    params = jax.tree_util.tree_map(lambda a: a * np.nan, params)  # a diverged run
    with pytest.raises(CheckpointError, match="not finite"):  # never written by quadjax
        brax_to_bytes(params)
    from flax import serialization  # a file written some other way is refused at load

    keep = {k: v for k, v in meta.items() if k not in ("format", "step")}
    data = serialization.to_bytes(params)
    write_checkpoint(tmp_path, meta["step"], {"policy.msgpack": data}, keep)
    with pytest.raises(CheckpointError, match="non-finite weights"):
        load_policy(tmp_path)
