import json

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
