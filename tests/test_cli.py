"""The console scripts' process behaviour: SIGTERM cleans up like Ctrl-C."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code != 0
    assert not list(tmp_path.glob("quadjax-xla-*"))  # removed on the way out
