"""The start of every training run, shared by the trainers: folder, config, resume, log."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from quadjax.training.checkpoint import (
    checkpoint_dirs,
    latest_checkpoint,
    new_run_dir,
    read_meta,
)
from quadjax.training.config import check_config, load_config, save_config
from quadjax.training.progress import RunLogger

__all__ = ["RunClock", "format_breakdown", "RunStart", "finish_run", "resume_state", "start_run"]


class DivergedError(ValueError):
    """Training produced a non-finite value; the message names which, and what is kept."""


def last_good(run_dir) -> str:
    """Where the newest checkpoint of a run is, in words (for error messages)."""
    kept = checkpoint_dirs(run_dir)
    return f"the last good checkpoint is {kept[-1]}" if kept else "no checkpoint was written"


RESUME_SAFE = (
    "ppo.num_timesteps", "apg.num_timesteps", "ppo.learning_rate", "apg.learning_rate",
    "apg.critic_learning_rate", "ppo.num_checkpoints", "apg.num_checkpoints",
    "ppo.num_evals", "stages", "eval", "seed",
)  # fmt: skip
"""Config keys a ``--resume`` may change (a longer budget, a new stage's learning rate,
evaluation); any other difference from the run's ``config.yaml`` is refused."""


def _flat(tree, prefix: str = "") -> dict[str, Any]:
    if isinstance(tree, dict):
        out = {}
        for k, v in tree.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: tree}


def config_changes(saved, cfg) -> list[str]:
    """The keys (dotted) in which ``cfg`` differs from ``saved``, less :data:`RESUME_SAFE`."""
    a, b = _flat(saved.raw()), _flat(cfg.raw())
    changed = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return [k for k in changed if not any(k == s or k.startswith(s + ".") for s in RESUME_SAFE)]


def resume_state(run_dir: Path, cfg, trainer: str):
    """Newest checkpoint of a run to resume: ``(ckpt_dir, meta)``, checked against ``cfg``.

    Raises:
        CheckpointError: no checkpoint, or it is from another trainer or task.
        ValueError: the config differs from the run's saved one in a key that shapes the
            networks, the env or the data (every key but :data:`RESUME_SAFE`), naming them.
    """
    saved = load_config(run_dir / "config.yaml") if (run_dir / "config.yaml").exists() else None
    if saved is not None:
        changed = config_changes(saved, cfg)
        if changed:
            shown = ", ".join(
                f"{k} ({_flat(saved.raw()).get(k)!r} -> {_flat(cfg.raw()).get(k)!r})"
                for k in changed[:8]
            )
            raise ValueError(
                f"--resume: the config differs from the run in {str(run_dir)!r} in {shown}; "
                f"a resume may change only {', '.join(RESUME_SAFE)} (start a new run "
                "for the rest)"
            )
    ckpt = latest_checkpoint(run_dir)
    return ckpt, read_meta(ckpt, trainer=trainer, task=cfg.task)


class RunClock:
    """Where a run's wall-clock goes: start-up, env compile, train compile, training, eval.

    The trainer marks two moments: :meth:`setup` when it starts building its training
    program (everything before is start-up: the interpreter, imports, config, run folder,
    measured from the process start), and :meth:`training` when the first update begins
    (the time between is env set-up, mostly compilation: the env reset, the evaluator,
    network initialisation). Compilation after that moment is the train compile, except
    during in-loop evaluations, which the trainer reports (:meth:`add_eval`) and which
    count whole as evaluation; the rest is training.
    """

    def __init__(self):
        from quadjax.training.compilation import CompileClock, process_start_time

        self.t_process = process_start_time()
        self.t_setup = self.t_train = None
        self.evals: list[tuple[float, float]] = []
        """(start, end) of each in-loop evaluation."""
        self.compile = CompileClock()

    def setup(self) -> None:
        """The trainer starts building its program (first call counts)."""
        self.t_setup = self.t_setup or time.time()

    def training(self) -> None:
        """The first training update starts (first call counts)."""
        self.setup()
        self.t_train = self.t_train or time.time()

    def add_eval(self, seconds: float) -> None:
        """In-loop evaluation that just ended, s (its own compilation included)."""
        now = time.time()
        self.evals.append((now - float(seconds), now))

    def start(self) -> None:
        """Listen to JAX's compile events (the run's logger does, from its creation)."""
        self.compile.__enter__()

    def stop(self) -> None:
        """Stop listening to JAX's compile events (the recorded ones stay)."""
        self.compile.__exit__(None, None, None)

    def breakdown(self) -> dict[str, float]:
        """Seconds per phase until now, and their total (``total_s``)."""
        now = time.time()
        t_setup = self.t_setup or now
        t_train = self.t_train or now

        def overlap(t0, t1):  # evaluation seconds within [t0, t1]
            return sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in self.evals)

        # The evaluator's own compilation counts as evaluation (Brax's step-0 evaluation
        # comes before the first update).
        train_compile = self.compile.seconds(t_train, now) - sum(
            self.compile.seconds(max(a, t_train), b) for a, b in self.evals
        )
        out = {
            "startup_s": t_setup - self.t_process,
            "env_compile_s": t_train - t_setup - overlap(t_setup, t_train),
            "train_compile_s": train_compile,
            "train_s": max(0.0, now - t_train - train_compile - overlap(t_train, now)),
            "eval_s": sum(b - a for a, b in self.evals),
            "total_s": now - self.t_process,
        }
        return {k: round(v, 2) for k, v in out.items()}


def format_breakdown(b: dict[str, float]) -> str:
    """One line: ``total 38.2 s = start-up 5.1 + env compile 4.0 + ...``."""
    return (
        f"total {b['total_s']:.1f} s = start-up {b['startup_s']:.1f} + env compile "
        f"{b['env_compile_s']:.1f} + train compile {b['train_compile_s']:.1f} + training "
        f"{b['train_s']:.1f} + evaluation {b['eval_s']:.1f}"
    )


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
    clock: RunClock = dataclasses.field(default_factory=RunClock)
    """The run's time breakdown."""

    def meta_for(self, obs_size: int, action_size: int, vehicle) -> dict[str, Any]:
        """The ``meta.json`` entries every checkpoint of this run carries.

        ``vehicle`` is the trainer's env's nominal ``QuadParams`` (recorded by value).
        """
        return {
            "trainer": self.cfg.trainer,
            "task": self.cfg.task,
            "obs_size": obs_size,
            "action_size": action_size,
            "network": self.cfg.network.model_dump(),
            "config": self.cfg.raw(),
            "physics": physics_record(self.cfg, vehicle),
        }

    def logger(self, total: int, done: int, show_progress: bool) -> RunLogger:
        """Progress bar, ``progress.jsonl`` and TensorBoard log from step ``done``."""
        return RunLogger(self.run_dir, total, done, show_progress, clock=self.clock)

    def elapsed(self) -> float:
        """Seconds since the run started."""
        return time.time() - self.t_start


def physics_record(cfg, vehicle) -> dict[str, Any]:
    """What a run flew: the vehicle's values, the randomisation and the task options.

    A checkpoint carries it, so evaluating an old run flies the vehicle it trained on
    even if a preset of that name changed since; ``sha256`` identifies it.
    """
    import hashlib
    import json

    from quadjax.params import params_to_dict

    record = {
        "vehicle": params_to_dict(vehicle),
        "preset": cfg.env.params,
        "randomization": cfg.env.randomization,
        "options": cfg.env.options,
    }
    text = json.dumps(record, sort_keys=True, default=str)
    return {**record, "sha256": hashlib.sha256(text.encode()).hexdigest()}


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


def finish_run(
    run: RunStart, previous_stage_end: int | None, fresh: bool = True
) -> dict[str, Any]:
    """After training: choose the run's policy if the config asks (``eval.select``).

    Returns ``{"selected": record}`` (:func:`quadjax.training.selection.select_checkpoint`;
    ``previous_stage_end``: the configured end of the stage before the last, None without
    stages) or ``{}``. With ``fresh=False`` (nothing was trained this time) a record that is as new
    as the newest checkpoint is kept, not recomputed. The time counts as evaluation.
    """
    from quadjax.training.checkpoint import selected_checkpoint
    from quadjax.training.selection import select_checkpoint

    select = run.cfg.eval.select
    if select is None or (not fresh and selected_checkpoint(run.run_dir) is not None):
        return {}
    t0 = time.time()
    record = select_checkpoint(run.run_dir, select.episodes, select.seed, previous_stage_end)
    run.clock.add_eval(time.time() - t0)
    return {"selected": record}
