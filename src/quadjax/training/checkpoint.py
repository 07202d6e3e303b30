"""Run folders and checkpoints: never overwritten, never half-written.

A run folder holds::

    RUN_DIR/
      config.yaml                  the resolved training config
      checkpoints/000001228800/    one folder per checkpoint, named by env steps
        policy.msgpack             network weights (flax msgpack)
        meta.json                  trainer, task, sizes, network, step, config
        sb3_state.npz / .json      (sb3 only) weights, optimiser state and observation
                                   statistics for resuming, as plain arrays and JSON
        manifest.json              sha256 of every file above, verified on load
      tb/                          TensorBoard event files
      progress.jsonl               one line per evaluation during training
      selected.json                (with ``eval.select``) the checkpoint chosen by
                                   evaluation, read instead of the newest

Each checkpoint is written into a temporary folder and renamed into place, so a crash
mid-write leaves no checkpoint rather than a broken one. Every file holds data only
(msgpack, npz read with ``allow_pickle=False``, JSON): nothing in a run folder is
executed or unpickled, and a checkpoint with pickled files from older versions
(``*.pkl``, ``sb3_model.zip``) is refused.

Why not orbax or Brax's checkpointing: both save a Brax run's pytree only (no SB3 state,
no manifest), Brax's ``ppo.train`` checkpoints through orbax into folders named by step
without the config and sizes a policy needs to load; one small format for both trainers
with a sha256 manifest is what ``load_policy`` and resuming need. SB3's
``VecNormalize.save`` and ``PPO.save`` pickle.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any, Literal

from quadjax.schema import ConfigError, Count, NonNegativeInt, validate

__all__ = [
    "FORMAT",
    "CheckpointError",
    "latest_checkpoint",
    "list_checkpoints",
    "new_run_dir",
    "read_file",
    "read_meta",
    "refuse_pickles",
    "resolve_checkpoint",
    "selected_checkpoint",
    "write_checkpoint",
]

FORMAT = "quadjax-policy-1"
MANIFEST = "manifest.json"
SELECTED = "selected.json"
"""The run folder's record of the checkpoint chosen by evaluation (:mod:`.selection`)."""
PICKLED = ("vec_normalize.pkl", "sb3_model.zip")
"""Files older quadjax versions wrote with pickled content: refused, never read."""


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
        _claim(path, resume=True)
        return path
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise FileExistsError(
            f"run folder {str(path)!r} exists and is not empty; choose a new --out or "
            "pass --resume to continue that run"
        )
    path.mkdir(parents=True, exist_ok=True)
    _claim(path, resume=False)
    return path


RUN_LOCK = ".quadjax-run.lock"
"""The file in a run folder naming the process that trains in it (its PID)."""


def _claim(path: Path, resume: bool) -> None:
    """Claim ``path`` for this process: one atomic create of :data:`RUN_LOCK`.

    Of two processes starting in one folder at once exactly one gets it; the other is
    refused. A resume takes over the lock of a process that no longer runs.

    Raises:
        FileExistsError: another process claimed the folder (the message names it).
    """
    lock = path / RUN_LOCK
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                owner = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                owner = 0
            if not resume or (owner and owner != os.getpid() and _running(owner)):
                raise FileExistsError(
                    f"run folder {str(path)!r} is in use by another run (process "
                    f"{owner or 'unknown'}); choose a new --out"
                ) from None
            lock.unlink(missing_ok=True)  # a finished or crashed run's: take it over
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{os.getpid()}\n")
        return
    raise FileExistsError(f"run folder {str(path)!r}: could not claim it; try again")


def write_checkpoint(run_dir: Path, step: int, files: dict[str, bytes], meta: dict) -> Path:
    """Write ``files`` (name -> bytes) and ``meta.json`` as checkpoint ``step``, atomically.

    The files go into a temporary folder renamed into place, so a crash or a full disk
    leaves the earlier checkpoints as they were; the temporary folder is removed on any
    failure, and those of processes no longer running are removed here.

    Raises:
        CheckpointError: the checkpoint could not be written (the message names the
            newest good checkpoint left).
    """
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(root)
    final = root / f"{int(step):012d}"
    tmp = root / f".tmp-{int(step):012d}-{os.getpid()}"
    try:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        meta = {"format": FORMAT, **meta, "step": int(step)}
        files = {**files, "meta.json": json.dumps(meta, indent=1).encode()}
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        digests = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
        (tmp / MANIFEST).write_text(json.dumps({"sha256": digests}, indent=1))
        if final.exists():  # same step written again (a resumed run's first eval)
            shutil.rmtree(final)
        os.replace(tmp, final)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        kept = checkpoint_dirs(run_dir)
        left = f"the newest good one is {kept[-1]}" if kept else "no earlier checkpoint"
        raise CheckpointError(
            f"could not write checkpoint {int(step)} in {str(root)!r} ({e.strerror or e}); {left}"
        ) from None
    return final


def _remove_stale_temporaries(root: Path) -> None:
    """Remove the ``.tmp-<step>-<pid>`` folders of processes that no longer run."""
    for tmp in root.glob(".tmp-*-*"):
        try:
            pid = int(tmp.name.rsplit("-", 1)[1])
        except ValueError:
            continue
        if pid != os.getpid() and not _running(pid):
            shutil.rmtree(tmp, ignore_errors=True)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def checkpoint_dirs(run_dir: str | os.PathLike) -> list[Path]:
    """A run's checkpoint folders, oldest first (empty if it has none)."""
    root = Path(run_dir) / "checkpoints"
    return sorted(p for p in root.glob("[0-9]" * 12) if p.is_dir()) if root.is_dir() else []


def latest_checkpoint(run_dir: str | os.PathLike) -> Path:
    """The newest checkpoint folder of a run.

    Raises:
        CheckpointError: the run has no checkpoint.
    """
    return list_checkpoints(run_dir)[-1]


def list_checkpoints(run_dir: str | os.PathLike) -> list[Path]:
    """A run's checkpoint folders, oldest first.

    Raises:
        CheckpointError: the run has no checkpoint.
    """
    root = Path(run_dir) / "checkpoints"
    steps = checkpoint_dirs(run_dir)
    if not steps:
        raise CheckpointError(f"no checkpoint in {str(run_dir)!r} (expected {root}/<step>/)")
    return steps


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """A checkpoint folder from a run folder or a checkpoint folder itself.

    A run folder gives the checkpoint its ``selected.json`` names (chosen by evaluation,
    :mod:`quadjax.training.selection`) if that record is as new as the run's newest
    checkpoint, else the newest checkpoint.

    Raises:
        CheckpointError: no such folder, no checkpoint, or a corrupt ``selected.json``.
    """
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"no such run or checkpoint folder: {str(path)!r}")
    if (path / "meta.json").exists():
        _real_folder(path)
        return path
    return _real_folder(selected_checkpoint(path) or latest_checkpoint(path))


def _real_folder(ckpt: Path) -> Path:
    """Refuse a checkpoint folder that is a symbolic link (it would load another run's)."""
    if Path(ckpt).is_symlink():
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r} is a symbolic link (to {str(Path(ckpt).resolve())!r}); "
            "quadjax loads checkpoints from the run's own folders only"
        )
    return Path(ckpt)


def selected_checkpoint(run_dir: str | os.PathLike) -> Path | None:
    """The checkpoint ``RUN/selected.json`` names, or None without a current record.

    A record chosen when the run's newest checkpoint was another one (the run trained
    on since) is not current.

    Raises:
        CheckpointError: the record is unreadable or names a checkpoint that is not there.
    """
    path = Path(run_dir) / SELECTED
    if not (path.exists() or path.is_symlink()):  # a dangling or looping link is read
        return None
    try:
        text = path.read_text()
        if len(text) > 1_000_000:
            raise ValueError(f"{len(text)} characters")
        record = json.loads(text)
        step, newest = record["step"], record["newest_step"]
        for key, value in (("step", step), ("newest_step", newest)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"{key} must be a whole number >= 0, got {value!r}")
        ckpt = Path(run_dir) / "checkpoints" / f"{step:012d}"
    except (OSError, ValueError, TypeError, KeyError, RecursionError, AttributeError) as e:
        raise CheckpointError(
            f"{str(path)!r} is corrupt ({str(e)[:200]}); delete it to use the newest checkpoint"
        ) from None
    if not ckpt.is_dir():
        raise CheckpointError(
            f"{str(path)!r} names checkpoint {ckpt.name}, which is not in the run; delete the "
            "record to use the newest checkpoint"
        )
    return ckpt if newest == int(latest_checkpoint(run_dir).name) else None


def read_meta(ckpt: Path, trainer: str | None = None, task: str | None = None) -> dict[str, Any]:
    """Read and check a checkpoint's ``meta.json``.

    Raises:
        CheckpointError: missing or corrupt metadata, or a trainer / task other than the
            one asked for.
    """
    refuse_pickles(ckpt)
    try:
        meta = json.loads(read_file(ckpt, "meta.json").decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: meta.json is corrupt ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: not a {FORMAT} checkpoint")
    try:
        validate(_meta_schema(), meta)
    except ConfigError as e:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: meta.json is corrupt: {e}") from None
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


def _manifest(ckpt: Path) -> dict[str, str]:
    path = Path(ckpt) / MANIFEST
    if not path.is_file():
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r}: {MANIFEST} is missing (written by quadjax < 0.2, "
            "or not a quadjax checkpoint)"
        )
    try:
        digests = json.loads(path.read_text(encoding="utf-8"))["sha256"]
        if not all(isinstance(v, str) for v in digests.values()):
            raise TypeError("digests must be strings")
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, AttributeError) as e:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: {MANIFEST} is corrupt ({e})") from None
    return digests


@functools.cache
def _meta_schema():
    """The ``meta.json`` fields a loader relies on (other entries are records, kept as is)."""
    from pydantic import BaseModel, ConfigDict

    from quadjax.training.config import TRAINERS, NetworkSection, TaskName

    class CheckpointMeta(BaseModel):
        model_config = ConfigDict(extra="allow", strict=True)

        format: Literal[FORMAT]
        trainer: Literal[TRAINERS]
        task: TaskName
        step: NonNegativeInt
        obs_size: Count
        action_size: Count
        network: NetworkSection
        config: dict

    return CheckpointMeta


def read_file(ckpt: Path, name: str) -> bytes:
    """Bytes of one checkpoint file, verified against the manifest's sha256.

    Raises:
        CheckpointError: the file is missing, not in the manifest, or its content does
            not match (a corrupt or replaced file), naming the file.
    """
    path = Path(ckpt) / name
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: {name} is missing")
    expected = _manifest(ckpt).get(name)
    if expected is None:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: {name} is not in {MANIFEST}")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != expected:
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r}: {name} is corrupt (its sha256 does not match {MANIFEST})"
        )
    return data


def refuse_pickles(ckpt: Path) -> None:
    """Refuse a checkpoint that holds pickled files (older versions'; never read)."""
    found = [name for name in PICKLED if (Path(ckpt) / name).exists()]
    found += sorted(
        p.name
        for p in Path(ckpt).glob("*")
        if p.suffix in (".pkl", ".pickle") and p.name not in found
    )
    if found:
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r} holds pickled files {found} (quadjax < 0.2); "
            "quadjax never unpickles a run folder: train a new run"
        )
