"""Choose a run's policy by evaluation among its last stage's checkpoints.

PPO's last checkpoint is not always its best: a policy that settles can still drift a
little between checkpoints (``hover_robust_brax``, docs/environments.md). With
``eval.select`` in the config, the trainer evaluates every checkpoint written in the
run's last stage on ``eval.select.episodes`` episodes of the training env (its own
randomisation) with ``eval.select.seed``, a seed other than the report's ``eval.seed``,
so the report never scores the episodes it was chosen on. The best one is written to
``RUN/selected.json``; :func:`~quadjax.training.checkpoint.resolve_checkpoint` (and so
``load_policy``, ``quadjax-evaluate``) then reads that checkpoint for the run folder.
A resumed run trains from its newest checkpoint as always; a record older than the
newest checkpoint is ignored, and selection runs again at the end of training.

Score: success rate for the hold tasks (hover, reach), tracking RMSE for track (a
crash-free episode's; lower wins). Ties go to the later checkpoint.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from quadjax.training.checkpoint import SELECTED, list_checkpoints, read_meta

__all__ = ["best_candidate", "select_checkpoint"]


def best_candidate(rows: list[dict[str, Any]], metric: str) -> dict[str, Any]:
    """The best row: highest ``success_rate``, or lowest ``rmse_m``; ties go later.

    An ``rmse_m`` of None (every episode crashed) is the worst.
    """
    if metric not in ("success_rate", "rmse_m"):
        raise ValueError(f"metric: 'success_rate' or 'rmse_m', got {metric!r}")

    def score(row):
        if metric == "success_rate":
            return (row["success_rate"], row["step"])
        rmse = row["rmse_m"]
        return (-np.inf if rmse is None else -rmse, row["step"])

    return max(rows, key=score)


def _shapes(tree) -> tuple:
    return tuple((np.shape(a), np.asarray(a).dtype.str) for a in jax.tree_util.tree_leaves(tree))


def select_checkpoint(
    run_dir, episodes: int, seed: int, previous_stage_end: int | None = None
) -> dict[str, Any]:
    """Evaluate the checkpoints of the run's last stage and record the best.

    Args:
        run_dir: a run folder.
        episodes: evaluation episodes per checkpoint (``eval.select.episodes``).
        seed: their seed (``eval.select.seed``).
        previous_stage_end: the configured ``num_timesteps`` of the stage before the
            last; that stage ended at its first checkpoint at or past this step, and the
            candidates are the checkpoints after that one. None: every checkpoint.

    Returns:
        the record written to ``RUN/selected.json``: the chosen ``checkpoint`` (folder
        name) and ``step``, the ``newest_step`` when it was chosen, the step the last
        stage started from (``stage_start_step``, 0 without stages), the ``metric``, the
        episodes and seed, each candidate's numbers and ``seconds`` spent.
    """
    from quadjax.files import write_json
    from quadjax.registry import get_task
    from quadjax.training.evaluation import evaluate_weights, summarize
    from quadjax.training.policy import load_policy

    t0 = time.time()
    run_dir = Path(run_dir)
    ckpts = list_checkpoints(run_dir)
    after = -1
    if previous_stage_end is not None:
        after = min((int(c.name) for c in ckpts if int(c.name) >= previous_stage_end), default=-1)
    candidates = [c for c in ckpts if int(c.name) > after] or ckpts[-1:]
    newest = read_meta(ckpts[-1])
    task = newest["task"]
    hold = get_task(task).error_metric == "final_pos_error_m"
    metric = "success_rate" if hold else "rmse_m"
    policies = [load_policy(ckpt) for ckpt in candidates]
    env = policies[0].make_env()
    # The candidates share one network: their weights are arguments of one compiled
    # evaluation (a policy's own jitted function would compile it once per checkpoint).
    groups: dict[Any, list[int]] = {}
    for i, policy in enumerate(policies):
        layout = jax.tree_util.tree_structure(policy.weights), _shapes(policy.weights)
        groups.setdefault(layout, []).append(i)
    results: dict[int, dict] = {}
    for members in groups.values():
        weights = [policies[i].weights for i in members]
        flown = evaluate_weights(env, policies[members[0]].apply, weights, episodes, seed)
        results.update(zip(members, flown, strict=True))
    rows = [
        {"step": p.step, "checkpoint": c.name, **summarize(results[i], task)}
        for i, (p, c) in enumerate(zip(policies, candidates, strict=True))
    ]

    best = best_candidate(rows, metric)
    record = {
        "checkpoint": best["checkpoint"],
        "step": best["step"],
        "newest_step": newest["step"],
        "stage_start_step": max(after, 0),
        "metric": metric,
        "episodes": episodes,
        "seed": seed,
        "candidates": rows,
        "seconds": round(time.time() - t0, 2),
    }
    write_json(run_dir / SELECTED, record)
    return record
