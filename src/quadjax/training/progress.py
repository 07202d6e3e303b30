"""Training progress: a console progress bar, TensorBoard scalars and a JSON-lines log."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from quadjax.optional import require

__all__ = ["RETURN_KEYS", "RunLogger"]

# Where each trainer reports an episode return, and how the progress bar labels it: Brax's
# evaluator (deterministic policy), Brax's training-episode log, SB3's episode buffer.
RETURN_KEYS = (
    ("eval/episode_reward", "eval_return"),
    ("episode/sum_reward", "train_return"),
    ("train/episode_return", "train_return"),
)


def _last_record(path: Path) -> tuple[int, float]:
    """(largest step, largest wall_s) in a progress log; (-1, 0) without one."""
    step, wall = -1, 0.0
    if path.is_file():
        if path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            with open(path, "a") as f:  # end a line a kill cut short, so appends stay lines
                f.write("\n")
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            try:
                rec = json.loads(line)
                step, wall = max(step, int(rec["step"])), max(wall, float(rec["wall_s"]))
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by a kill: skipped
    return step, wall


class RunLogger:
    """Log training progress of one run to the console, ``tb/`` and ``progress.jsonl``.

    Args:
        run_dir: the run folder.
        total_steps: training budget in env steps (the progress bar's end).
        initial_steps: steps already trained (a resumed run).
        show: draw the progress bar (steps, steps/s, eval return, ETA) on stderr.
        clock: the run's :class:`~quadjax.training.run.RunClock` (its time breakdown goes
            into ``train_summary.json``).
    """

    def __init__(
        self, run_dir: Path, total_steps: int, initial_steps: int = 0, show=True, clock=None
    ):
        require("tensorboard", "training logs")
        from tensorboard.summary import Writer

        require("tqdm", "training logs")
        from tqdm.auto import tqdm

        self.run_dir = Path(run_dir)
        # A resumed run continues the log: wall-clock goes on from the last record, and a
        # step already logged (the resumed checkpoint's) is not written twice.
        self.logged_step, wall = _last_record(self.run_dir / "progress.jsonl")
        self.t0 = time.time() - wall
        self.writer = Writer(str(self.run_dir / "tb"))
        self.bar = tqdm(
            total=total_steps,
            initial=initial_steps,
            unit="step",
            unit_scale=True,
            disable=not show,
            file=sys.stderr,
            dynamic_ncols=True,
        )
        self.step = initial_steps
        self.last = {}
        self.clock = clock
        if clock is not None:  # compile events from here on; close() stops listening
            clock.start()

    def log(self, step: int, metrics: dict) -> dict:
        """Record metrics at env step ``step``; returns the JSON record written."""
        record = {"step": int(step), "wall_s": round(time.time() - self.t0, 3)}
        for k, v in metrics.items():
            v = np.asarray(v)
            if v.size == 1 and np.isfinite(v):
                record[k] = float(v)
                self.writer.add_scalar(k, float(v), int(step))
        self.writer.flush()
        if int(step) > self.logged_step:
            with open(self.run_dir / "progress.jsonl", "a") as f:
                f.write(json.dumps(record) + "\n")
            self.logged_step = int(step)
        self.bar.update(max(0, int(step) - self.step))
        self.step = max(self.step, int(step))
        post = {}
        for key, label in RETURN_KEYS:
            if key in record:
                post[label] = f"{record[key]:.1f}"
                break
        for key in ("training/sps", "episode/sps"):
            if key in record:
                post["steps/s"] = f"{record[key]:.3g}"
                break
        if post:
            self.bar.set_postfix(post, refresh=True)
        self.last = record
        return record

    def summary(self, trainer: str, task: str, t_start: float, extra: dict | None = None) -> dict:
        """Write and return ``train_summary.json``: steps, wall time, newest checkpoint.

        ``time_s`` is the time breakdown (:class:`~quadjax.training.run.RunClock`):
        ``startup_s``, ``env_compile_s``, ``train_compile_s``, ``train_s``, ``eval_s`` and
        ``total_s`` from the process start. ``extra`` entries are added (the checkpoint
        selection's ``selected``).
        """
        from quadjax.training.checkpoint import latest_checkpoint, read_meta

        ckpt = latest_checkpoint(self.run_dir)
        out = {
            "trainer": trainer,
            "task": task,
            "steps": read_meta(ckpt)["step"],
            "wall_s": round(time.time() - t_start, 2),
            "checkpoint": str(ckpt),
            "last_metrics": {k: v for k, v in self.last.items() if k != "step"},
            **(extra or {}),
        }
        if self.clock is not None:
            out["time_s"] = self.clock.breakdown()
        (self.run_dir / "train_summary.json").write_text(json.dumps(out, indent=1))
        return out

    def close(self) -> None:
        """Finish the progress bar and the TensorBoard file."""
        self.bar.close()
        self.writer.close()
        if self.clock is not None:
            self.clock.stop()
