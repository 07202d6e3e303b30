import json
import shutil

import numpy as np
import pytest

pytest.importorskip("brax")

from quadjax.training import CheckpointError, load_config, load_policy  # noqa: E402
from quadjax.training.brax_ppo import train_brax  # noqa: E402
from quadjax.training.checkpoint import latest_checkpoint, resolve_checkpoint  # noqa: E402
from quadjax.training.evaluation import evaluate, summarize  # noqa: E402
from quadjax.training.selection import best_candidate, select_checkpoint  # noqa: E402


def _rows(*values, key="success_rate"):
    return [{"step": 100 * (i + 1), key: v} for i, v in enumerate(values)]


def test_best_candidate_scores_by_the_task_metric_and_ties_go_later():
    assert best_candidate(_rows(0.5, 0.9, 0.7), "success_rate")["step"] == 200
    assert best_candidate(_rows(0.9, 0.9, 0.7), "success_rate")["step"] == 200  # tie: later
    rmse = _rows(0.05, 0.02, None, 0.03, key="rmse_m")  # None: every episode crashed
    assert best_candidate(rmse, "rmse_m")["step"] == 200
    assert best_candidate(_rows(None, 0.04, key="rmse_m"), "rmse_m")["step"] == 200
    with pytest.raises(ValueError, match="metric"):
        best_candidate(rmse, "reward")


def test_select_seed_must_differ_from_the_report_seed():
    with pytest.raises(ValueError, match="eval.select.seed: must differ from eval.seed"):
        load_config("hover_brax", ["eval.select={seed: 12345}"])
    assert load_config("hover_brax", ["eval.select={episodes: 4}"]).eval.select.seed == 2024


@pytest.fixture(scope="module")
def selected_run(tmp_path_factory, tiny_config):
    cfg = tiny_config("brax")
    cfg["stages"] = [{"num_timesteps": 1200, "learning_rate": 1e-5, "num_evals": 3}]
    cfg["eval"]["select"] = {"episodes": 6, "seed": 3}
    run = tmp_path_factory.mktemp("select") / "run"
    summary = train_brax(cfg, run, show_progress=False)
    return run, cfg, summary


def test_the_policy_is_the_best_of_the_last_stage_on_its_own_episodes(selected_run):
    run, cfg, summary = selected_run
    record = json.loads((run / "selected.json").read_text())
    assert summary["selected"] == record
    assert json.loads((run / "train_summary.json").read_text())["selected"] == record
    steps = sorted(int(c.name) for c in (run / "checkpoints").iterdir())
    first_stage_end = min(s for s in steps if s >= 400)  # the first stage asked for 400
    assert record["stage_start_step"] == first_stage_end
    rows = record["candidates"]
    assert [r["step"] for r in rows] == [s for s in steps if s > first_stage_end]
    assert len(rows) >= 2 and record["newest_step"] == steps[-1]
    assert record["metric"] == "success_rate" and (record["episodes"], record["seed"]) == (6, 3)
    # Each candidate's numbers are an evaluation of that checkpoint on those episodes.
    for row in rows:
        policy = load_policy(run / "checkpoints" / row["checkpoint"])
        result = evaluate(policy.make_env(), lambda obs, s, p=policy: p(obs), 6, 3)
        again = summarize(result, "hover")
        assert row["success_rate"] == again["success_rate"]
        assert row["final_pos_error_m"] == pytest.approx(again["final_pos_error_m"])
    assert record["step"] == best_candidate(rows, "success_rate")["step"]
    assert summary["time_s"]["eval_s"] > 0  # the selection counts as evaluation


def test_a_run_folder_resolves_to_the_chosen_checkpoint_unless_stale(selected_run, tmp_path):
    run, cfg, _ = selected_run
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    record = json.loads((copy / "selected.json").read_text())
    older = record["candidates"][0]
    record.update(step=older["step"], checkpoint=older["checkpoint"])
    (copy / "selected.json").write_text(json.dumps(record))
    chosen = copy / "checkpoints" / older["checkpoint"]
    assert chosen != latest_checkpoint(copy)
    assert resolve_checkpoint(copy) == chosen
    assert load_policy(copy).step == older["step"]
    # Resuming a trained budget keeps a current record (no re-evaluation).
    again = train_brax(cfg, copy, resume=True, show_progress=False)
    assert again["message"] == "budget already trained" and "selected" not in again
    assert resolve_checkpoint(copy) == chosen
    # A record older than the newest checkpoint is ignored, and resuming redoes it.
    record["newest_step"] = older["step"]
    (copy / "selected.json").write_text(json.dumps(record))
    assert resolve_checkpoint(copy) == latest_checkpoint(copy)
    again = train_brax(cfg, copy, resume=True, show_progress=False)
    assert again["selected"]["newest_step"] == int(latest_checkpoint(copy).name)
    # A broken record is a clear error, not a silent fallback.
    (copy / "selected.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="selected.json.*corrupt"):
        load_policy(copy)
    record["step"] = 999_999
    (copy / "selected.json").write_text(json.dumps(record))
    with pytest.raises(CheckpointError, match="not in the run"):
        load_policy(copy)


def test_select_checkpoint_without_a_stage_takes_every_checkpoint(selected_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(selected_run[0], run)
    record = select_checkpoint(run, episodes=6, seed=3)  # (the fixture's: compiled)
    steps = sorted(int(c.name) for c in (run / "checkpoints").iterdir())
    assert [r["step"] for r in record["candidates"]] == steps
    assert np.all([0.0 <= r["success_rate"] <= 1.0 for r in record["candidates"]])


def test_the_candidates_share_one_compiled_evaluation(selected_run):
    """Weights are arguments: three checkpoints trace as often as one, and each set flies
    with its own weights."""
    import jax

    from quadjax.training.evaluation import evaluate_weights

    run = selected_run[0]
    policies = [load_policy(c) for c in sorted((run / "checkpoints").iterdir())][-3:]
    env = policies[0].make_env()
    compiles = []

    def listen(event, duration, **kwargs):
        if event == "/jax/core/compile/jaxpr_trace_duration":  # (a cache hit traces too)
            compiles.append(duration)

    evaluate_weights(env, policies[0].apply, [policies[0].weights], 5, 7)  # eager ops warm
    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        one = evaluate_weights(env, policies[0].apply, [policies[0].weights], 5, 7)
        first = len(compiles)
        many = evaluate_weights(env, policies[0].apply, [p.weights for p in policies], 5, 7)
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert first >= 1 and len(compiles) - first == first  # one program, not one per set
    # Each set is flown with its own weights (each equals that policy's own evaluation:
    # test_the_policy_is_the_best_of_the_last_stage_on_its_own_episodes).
    own = evaluate(env, lambda obs, s, p=policies[-1]: p(obs), 5, 7)
    # (float32 rounding apart: the weights are constants in the policy's own program)
    np.testing.assert_allclose(many[-1]["final_pos_error"], own["final_pos_error"], rtol=1e-5)
    np.testing.assert_array_equal(one[0]["final_pos_error"], many[0]["final_pos_error"])
