"""The start of every training run, shared by the trainers: folder, config, resume, log."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from quadjax.training.checkpoint import latest_checkpoint, new_run_dir, read_meta
from quadjax.training.config import check_config, load_config, save_config
from quadjax.training.progress import RunLogger

__all__ = ["RunStart", "resume_state", "start_run"]


def resume_state(run_dir: Path, cfg, trainer: str):
    """Newest checkpoint of a run to resume: ``(ckpt_dir, meta)``, checked against ``cfg``.

    Raises:
        CheckpointError: no checkpoint, or it is from another trainer or task.
        ValueError: the run's saved config has another trainer, task or network.
    """
    saved = load_config(run_dir / "config.yaml") if (run_dir / "config.yaml").exists() else None
    if saved is not None:
        for key in ("trainer", "task", "network"):
            if getattr(saved, key) != getattr(cfg, key):
                raise ValueError(
                    f"--resume: the run in {str(run_dir)!r} has {key}={getattr(saved, key)!r}, "
                    f"the config asks for {getattr(cfg, key)!r}"
                )
    ckpt = latest_checkpoint(run_dir)
    return ckpt, read_meta(ckpt, trainer=trainer, task=cfg.task)


@dataclasses.dataclass
class RunStart:
    """A run folder ready to train into."""

    cfg: Any
    """The validated config (:mod:`quadjax.training.config`)."""
    run_dir: Path
    """The run folder (new, empty, or the one resumed)."""
    ckpt: Path | None
    """The checkpoint to resume from, if resuming."""
    meta: dict | None
    """That checkpoint's ``meta.json``."""
    t_start: float
    """Wall-clock start, s (``time.time()``)."""

    def meta_for(self, obs_size: int, action_size: int) -> dict[str, Any]:
        """The ``meta.json`` entries every checkpoint of this run carries."""
        return {
            "trainer": self.cfg.trainer,
            "task": self.cfg.task,
            "obs_size": obs_size,
            "action_size": action_size,
            "network": self.cfg.network.model_dump(),
            "config": self.cfg.raw(),
        }

    def logger(self, total: int, done: int, show_progress: bool) -> RunLogger:
        """Progress bar, ``progress.jsonl`` and TensorBoard log from step ``done``."""
        return RunLogger(self.run_dir, total, done, show_progress)

    def elapsed(self) -> float:
        """Seconds since the run started."""
        return time.time() - self.t_start


def start_run(cfg, run_dir, resume: bool, trainer: str) -> RunStart:
    """Validate the config, make (or reopen) the run folder and write ``config.yaml``.

    Raises:
        ValueError: the config is for another trainer, or invalid.
        FileExistsError: ``run_dir`` holds files and ``resume`` is false.
        CheckpointError: resuming, but no usable checkpoint.
    """
    cfg = check_config(cfg)
    if cfg.trainer != trainer:
        raise ValueError(f"trainer: this script trains {trainer!r} configs, got {cfg.trainer!r}")
    t_start = time.time()
    run_dir = new_run_dir(run_dir, resume)
    ckpt = meta = None
    if resume:
        ckpt, meta = resume_state(run_dir, cfg, trainer)
    if not (run_dir / "config.yaml").exists():  # a resume never rewrites the resolved config
        save_config(cfg, run_dir / "config.yaml")
    return RunStart(cfg, run_dir, ckpt, meta, t_start)
