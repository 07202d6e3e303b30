"""The console scripts: the one training front door, the schema writer, SIGTERM."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.brax
def test_sigterm_removes_the_temporary_compilation_cache(tmp_path):
    # With the persistent cache off, a run keeps a private one in the temporary folder.
    env = {**os.environ, "TMPDIR": str(tmp_path), "TF_CPP_MIN_LOG_LEVEL": "3"}
    env["QUADJAX_COMPILE_CACHE"] = "off"
    tiny = ["ppo.num_timesteps=20000000", "ppo.num_envs=8", "ppo.batch_size=8",
            "ppo.num_minibatches=2", "ppo.unroll_length=5", "ppo.num_evals=2",
            "ppo.num_eval_envs=8", "network.policy_hidden=[8]",
            "network.value_hidden=[8]"]  # fmt: skip
    script = str(ROOT / "train" / "ppo_brax.py")
    cmd = [sys.executable, script, "--config", "hover_brax", "--out", str(tmp_path / "run")]
    cmd += ["--quiet"] + [a for kv in tiny for a in ("--set", kv)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 240
        while not list(tmp_path.glob("quadjax-xla-*")) and time.time() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            time.sleep(0.5)
        assert list(tmp_path.glob("quadjax-xla-*")), "the trainer made no compilation cache"
        proc.send_signal(signal.SIGTERM)
        try:  # read the pipes while waiting: a full pipe would block the child's exit
            _, err = proc.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            raise AssertionError("no exit after SIGTERM: " + err.decode()[-2000:]) from None
        code = proc.returncode
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code != 0
    assert not list(tmp_path.glob("quadjax-xla-*"))  # removed on the way out


def test_quadjax_train_follows_the_config_and_the_aliases_refuse_another(monkeypatch, capsys):
    import quadjax.training as training
    from quadjax import cli

    calls = []

    def fake(name):
        def train(cfg, out, resume=False, show_progress=True):
            calls.append((name, cfg.trainer, out, _budget(cfg)))
            return {"steps": 1}

        return train

    monkeypatch.setattr(training, "trainer", fake)
    monkeypatch.setattr("quadjax.training.compilation.use_fast_cpu_compile", lambda: None)
    for config in ("hover_apg", "hover_sb3", "hover_brax"):
        assert cli.train_main(None, ["--config", config, "--out", "R", "--steps", "64"]) == 0
    assert [c[:2] for c in calls] == [("apg", "apg"), ("sb3", "sb3"), ("brax", "brax")]
    assert {c[3] for c in calls} == {64}  # --steps goes to apg.* or ppo.* as the config says
    assert cli.train_main("brax", ["--config", "hover_sb3", "--out", "R"]) == 2
    err = capsys.readouterr().err
    assert "trainer is 'sb3'; use quadjax-train-sb3 (or quadjax-train" in err
    assert len(calls) == 3


def _budget(cfg):
    return cfg.apg.num_timesteps if cfg.trainer == "apg" else cfg.ppo.num_timesteps


def test_schema_writer_refuses_to_overwrite_or_write_through_a_link(tmp_path, capsys):
    from quadjax.cli import schema_main

    out = tmp_path / "schema"
    assert schema_main(["--out", str(out)]) == 0
    assert schema_main(["--out", str(out)]) == 2
    assert "exists; --force replaces it" in capsys.readouterr().err
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (out / "params.schema.json").unlink()
    (out / "params.schema.json").symlink_to(victim)
    assert schema_main(["--out", str(out), "--force"]) == 2
    assert "symbolic link" in capsys.readouterr().err and victim.read_text() == "keep"
    (out / "params.schema.json").unlink()
    assert schema_main(["--out", str(out), "--force"]) == 0
    assert not list(out.glob(".*"))  # no temporary file left


def test_file_faults_are_one_error_line(capsys, monkeypatch):
    from quadjax import cli

    monkeypatch.setattr("quadjax.training.compilation.use_fast_cpu_compile", lambda: None)
    assert cli.train_main(None, ["--config", "hover_apg", "--out", "/proc/quadjax/run"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: /proc/quadjax") and "Traceback" not in err
    assert cli.schema_main(["--out", "/proc/quadjax/schema"]) == 2
    assert capsys.readouterr().err.startswith("error: /proc/quadjax")
