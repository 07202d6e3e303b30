import json

import pytest

from quadjax import demo


@pytest.mark.slow  # (17 s; the default demo, APG, is the fast test below)
def test_demo_trains_evaluates_and_reports(tmp_path, capsys):
    out = tmp_path / "run"
    tiny = [
        "--set",
        "ppo.num_timesteps=400",
        "--set",
        "ppo.num_envs=8",
        "--set",
        "ppo.batch_size=8",
        "--set",
        "ppo.num_minibatches=2",
        "--set",
        "ppo.unroll_length=5",
        "--set",
        "ppo.num_evals=2",
        "--set",
        "ppo.num_eval_envs=8",
        "--set",
        "env.options.episode_seconds=0.3",
    ]
    args = ["--config", "hover_brax", "--out", str(out), "--episodes", "4", "--quiet", *tiny]
    assert demo.main(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["episodes"] == 4 and report["baseline"]["episodes"] == 4
    for name in ("report_flights.png", "report_paths.png", "report.gif"):
        assert (out / name).stat().st_size > 1000
    assert (out / "train" / "config.yaml").exists()
    printed = capsys.readouterr().out
    assert "report.json" in printed and "geometric" in printed and "report.gif" in printed
    assert "Brax PPO" in printed and "<1cm" in printed and "median (m)" in printed


def test_demo_trains_the_apg_recipe_by_default(tmp_path, capsys):
    out = tmp_path / "run"
    tiny = ["apg.num_timesteps=64", "apg.num_envs=4", "apg.horizon=8", "apg.redraw_steps=8"]
    tiny += ["env.options.episode_seconds=0.3"]
    args = ["--out", str(out), "--episodes", "4", "--quiet"]
    assert demo.main(args + [a for t in tiny for a in ("--set", t)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["trainer"] == "apg" and "within_1cm_rate" in report
    assert "analytic policy gradients through the simulator" in capsys.readouterr().out


def test_demo_never_overwrites_a_run_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    with pytest.raises(SystemExit, match="already exists"):
        demo.main(["--out", str(out)])
    assert (out / "keep.txt").read_text() == "precious"


def test_demo_bad_override_is_a_clear_error(tmp_path):
    with pytest.raises(SystemExit, match="apg.bogus: unknown key"):
        demo.main(["--out", str(tmp_path / "r"), "--set", "apg.bogus=1"])
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("episodes", ["0", "-1", "2000000"])
def test_demo_refuses_bad_episode_counts_before_training(tmp_path, episodes):
    with pytest.raises(SystemExit, match="episodes"):
        demo.main(["--out", str(tmp_path / "r"), "--episodes", episodes])
    assert not (tmp_path / "r").exists()  # nothing trained, no run folder
