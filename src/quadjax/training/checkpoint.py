"""Run folders and checkpoints: never overwritten, never half-written.

A run folder holds::

    RUN_DIR/
      config.yaml                  the resolved training config
      checkpoints/000001228800/    one folder per checkpoint, named by env steps
        policy.msgpack             network weights (flax msgpack)
        meta.json                  trainer, task, sizes, network, step, config
        sb3_model.zip              (sb3 only) the full SB3 model, for resuming
      tb/                          TensorBoard event files
      progress.jsonl               one line per evaluation during training

Each checkpoint is written into a temporary folder and renamed into place, so a crash
mid-write leaves no checkpoint rather than a broken one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT",
    "CheckpointError",
    "latest_checkpoint",
    "new_run_dir",
    "read_meta",
    "resolve_checkpoint",
    "write_checkpoint",
]

FORMAT = "quadjax-policy-1"
_META_KEYS = ("format", "trainer", "task", "step", "obs_size", "action_size", "network", "config")


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or from another trainer or task."""


def new_run_dir(path: str | os.PathLike, resume: bool = False) -> Path:
    """Create a run folder, refusing to reuse a non-empty one unless resuming.

    Raises:
        FileExistsError: the folder exists and is not empty, and ``resume`` is False.
        FileNotFoundError: ``resume`` is True but the folder does not exist.
    """
    path = Path(path)
    if resume:
        if not path.is_dir():
            raise FileNotFoundError(f"--resume: no run folder {str(path)!r}")
        return path
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise FileExistsError(
            f"run folder {str(path)!r} exists and is not empty; choose a new --out or "
            "pass --resume to continue that run"
        )
    path.mkdir(parents=True, exist_ok=True)
    return path


def write_checkpoint(run_dir: Path, step: int, files: dict[str, bytes], meta: dict) -> Path:
    """Write ``files`` (name -> bytes) and ``meta.json`` as checkpoint ``step``, atomically."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"{int(step):012d}"
    tmp = root / f".tmp-{int(step):012d}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    for name, data in files.items():
        (tmp / name).write_bytes(data)
    meta = {"format": FORMAT, **meta, "step": int(step)}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
    if final.exists():  # same step written again (a resumed run's first eval): replace it
        shutil.rmtree(final)
    os.replace(tmp, final)
    return final


def latest_checkpoint(run_dir: str | os.PathLike) -> Path:
    """The newest checkpoint folder of a run.

    Raises:
        CheckpointError: the run has no checkpoint.
    """
    root = Path(run_dir) / "checkpoints"
    steps = sorted(p for p in root.glob("[0-9]" * 12) if p.is_dir()) if root.is_dir() else []
    if not steps:
        raise CheckpointError(f"no checkpoint in {str(run_dir)!r} (expected {root}/<step>/)")
    return steps[-1]


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """A checkpoint folder from a run folder (its newest) or a checkpoint folder itself."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"no such run or checkpoint folder: {str(path)!r}")
    if (path / "meta.json").exists():
        return path
    return latest_checkpoint(path)


def read_meta(ckpt: Path, trainer: str | None = None, task: str | None = None) -> dict[str, Any]:
    """Read and check a checkpoint's ``meta.json``.

    Raises:
        CheckpointError: missing or corrupt metadata, or a trainer / task other than the
            one asked for.
    """
    path = Path(ckpt) / "meta.json"
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: meta.json is missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: meta.json is corrupt ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: not a {FORMAT} checkpoint")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: meta.json lacks {missing}")
    if trainer is not None and meta["trainer"] != trainer:
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r} was written by the {meta['trainer']!r} trainer, "
            f"not {trainer!r}"
        )
    if task is not None and meta["task"] != task:
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r} is a {meta['task']!r} policy, not {task!r}"
        )
    return meta


def read_file(ckpt: Path, name: str) -> bytes:
    """Bytes of one checkpoint file, with a clear error when it is missing."""
    path = Path(ckpt) / name
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: {name} is missing")
    return path.read_bytes()
