import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from quadjax.files import writable_folder, write_json
from quadjax.training.checkpoint import (
    CheckpointError,
    read_file,
    read_meta,
    write_checkpoint,
)
from quadjax.training.progress import RunLogger

META = {
    "trainer": "brax",
    "task": "hover",
    "obs_size": 22,
    "action_size": 4,
    "network": {"policy_hidden": [8], "value_hidden": [8], "activation": "tanh"},
    "config": {},
}


def test_manifest_detects_a_changed_file_and_names_it(tmp_path):
    ckpt = write_checkpoint(tmp_path, 10, {"policy.msgpack": b"weights"}, META)
    assert read_file(ckpt, "policy.msgpack") == b"weights"
    assert read_meta(ckpt)["step"] == 10
    manifest = json.loads((ckpt / "manifest.json").read_text())["sha256"]
    assert set(manifest) == {"policy.msgpack", "meta.json"}
    (ckpt / "policy.msgpack").write_bytes(b"weightz")
    with pytest.raises(CheckpointError, match="policy.msgpack is corrupt.*sha256"):
        read_file(ckpt, "policy.msgpack")
    (ckpt / "extra.bin").write_bytes(b"")
    with pytest.raises(CheckpointError, match="extra.bin is not in manifest.json"):
        read_file(ckpt, "extra.bin")
    (ckpt / "manifest.json").unlink()
    with pytest.raises(CheckpointError, match="manifest.json is missing"):
        read_meta(ckpt)


def test_meta_values_a_loader_needs_are_checked(tmp_path):
    for change, match in (
        ({"network": {**META["network"], "activation": "swish"}}, "activation 'swish'"),
        ({"network": {**META["network"], "policy_hidden": [0]}}, "policy_hidden"),
        ({"obs_size": -1}, "obs_size"),
        ({"task": "fly"}, "task 'fly'"),
    ):
        ckpt = write_checkpoint(tmp_path / str(len(change)) / match, 1, {}, {**META, **change})
        with pytest.raises(CheckpointError, match=match):
            read_meta(ckpt)


def test_json_reports_are_strict_and_never_half_written(tmp_path):
    write_json(tmp_path / "r.json", {"a": 1.0})
    with pytest.raises(ValueError):
        write_json(tmp_path / "nan.json", {"a": float("nan")})
    assert not (tmp_path / "nan.json").exists() and not list(tmp_path.glob("*.tmp"))
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(OSError):
        write_json(tmp_path / "dir.json", {"a": 1.0})
    assert not list(tmp_path.glob("*.tmp"))
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="not writable"):
        writable_folder(blocker / "sub")
    with pytest.raises(ValueError, match="not writable"):
        writable_folder("/proc/quadjax")


def test_progress_log_continues_across_a_resume(tmp_path):
    log = RunLogger(tmp_path, 300, 0, show=False)
    log.log(100, {"eval/episode_reward": 1.0})
    log.log(200, {"eval/episode_reward": 2.0})
    log.close()
    with open(tmp_path / "progress.jsonl", "a") as f:
        f.write('{"step": 250, "wall')  # a line cut short by a kill
    resumed = RunLogger(tmp_path, 300, 200, show=False)
    resumed.log(200, {"eval/episode_reward": 2.0})  # the resumed checkpoint again
    resumed.log(300, {"eval/episode_reward": 3.0})
    resumed.close()
    records = []
    for line in (tmp_path / "progress.jsonl").read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    steps = [r["step"] for r in records]
    assert steps == [100, 200, 300]
    walls = [r["wall_s"] for r in records]
    assert np.all(np.diff(walls) >= 0)  # wall-clock goes on, not from 0


def test_a_non_finite_policy_is_never_written():
    from quadjax.training.policy import brax_to_bytes

    params = {"w": np.ones(3, np.float32), "b": np.array([np.nan], np.float32)}
    with pytest.raises(CheckpointError, match="1 of 4 values are not finite"):
        brax_to_bytes(params)


def test_a_failed_checkpoint_write_keeps_the_earlier_one_and_leaves_no_temporary(
    tmp_path, monkeypatch
):
    good = write_checkpoint(tmp_path, 1, {"policy.msgpack": b"x"}, {"trainer": "brax"})
    real = Path.write_bytes

    def full_disk(self, data):
        if self.name == "policy.msgpack":
            raise OSError(28, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_disk)
    with pytest.raises(CheckpointError, match=r"No space left on device.*newest good one is"):
        write_checkpoint(tmp_path, 2, {"policy.msgpack": b"y"}, {"trainer": "brax"})
    monkeypatch.setattr(Path, "write_bytes", real)
    root = tmp_path / "checkpoints"
    assert sorted(p.name for p in root.iterdir()) == [good.name]
    # A temporary folder of a process that no longer runs is removed by the next write.
    stale = root / ".tmp-000000000003-999999999"
    stale.mkdir()
    write_checkpoint(tmp_path, 3, {"policy.msgpack": b"z"}, {"trainer": "brax"})
    assert not stale.exists()


CLAIM = """
import os, sys, time
from pathlib import Path
go = Path(sys.argv[2])
while not go.exists():
    time.sleep(0.001)
from quadjax.training.checkpoint import new_run_dir
try:
    new_run_dir(sys.argv[1])
    print("CLAIMED")
    time.sleep(0.5)
except FileExistsError as e:
    print("REFUSED", e)
"""


def test_two_processes_starting_in_one_folder_exactly_one_runs(tmp_path):
    import subprocess
    import sys

    for trial in range(2):
        run, go = tmp_path / f"run{trial}", tmp_path / f"go{trial}"
        procs = [
            subprocess.Popen([sys.executable, "-c", CLAIM, str(run), str(go)],
                             stdout=subprocess.PIPE, text=True)
            for _ in range(2)
        ]  # fmt: skip
        time.sleep(1.0)  # both are waiting for the signal
        go.touch()
        outs = [p.communicate(timeout=120)[0] for p in procs]
        claimed = [o for o in outs if o.startswith("CLAIMED")]
        refused = [o for o in outs if o.startswith("REFUSED")]
        assert len(claimed) == 1 and len(refused) == 1, outs
        assert str(run) in refused[0]


def test_a_resume_takes_over_a_finished_runs_claim_but_not_a_live_one(tmp_path):
    from quadjax.training.checkpoint import RUN_LOCK, new_run_dir

    run = new_run_dir(tmp_path / "r")
    assert (run / RUN_LOCK).read_text().strip() == str(os.getpid())
    (run / RUN_LOCK).write_text("999999999\n")  # a process that no longer runs
    new_run_dir(run, resume=True)
    assert (run / RUN_LOCK).read_text().strip() == str(os.getpid())
    (run / RUN_LOCK).write_text(f"{os.getppid()}\n")  # alive: the test's parent
    with pytest.raises(FileExistsError, match="in use by another run"):
        new_run_dir(run, resume=True)
    with pytest.raises(FileExistsError, match="not empty"):
        new_run_dir(run)


def test_links_loops_pickles_and_fractional_steps_are_refused(tmp_path):
    from quadjax.training.checkpoint import resolve_checkpoint

    a = tmp_path / "a"
    first = write_checkpoint(a, 100, {"policy.msgpack": b"x"}, {"trainer": "brax"})
    b = tmp_path / "b"
    (b / "checkpoints").mkdir(parents=True)
    (b / "checkpoints" / first.name).symlink_to(first, target_is_directory=True)
    with pytest.raises(CheckpointError, match="is a symbolic link"):
        resolve_checkpoint(b)
    sel = a / "selected.json"
    for text, match in (
        ('{"step": 10240.9, "newest_step": 100}', "step must be a whole number"),
        ('{"step": Infinity, "newest_step": 100}', "step must be a whole number"),
        ("[" * 100_000 + "]" * 100_000, "corrupt"),
    ):
        sel.write_text(text)
        with pytest.raises(CheckpointError, match=match):
            resolve_checkpoint(a)
    sel.unlink()
    sel.symlink_to(sel)  # a loop: read, refused, not ignored
    with pytest.raises(CheckpointError, match="corrupt"):
        resolve_checkpoint(a)
    sel.unlink()
    (first / "model.pkl").write_bytes(b"not read")
    with pytest.raises(CheckpointError, match=r"pickled files \['model.pkl'\]"):
        read_meta(first)
