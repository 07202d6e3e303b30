"""Recovery from one observed state: a policy trained by BPTT for starts around it.

``train_recovery(start, run_dir)`` trains a hover policy (``apg.method: bptt``) whose
episodes all start near one measured state, for example a drone caught after a throw,
then flies it on ``episodes`` fresh perturbed starts and writes ``RUN/recovery.json``.
The run folder is an ordinary one: :func:`~quadjax.training.load_policy` and
``quadjax-evaluate RUN`` work on it, and its evaluation flies starts around the same state.

The noise model (:data:`RECOVERY_NOISE`: the hover task's spread options around its
``start_state``): position uniform within +-5 cm per axis, attitude rotated by up to 5
degrees about a uniformly random axis, body velocity within +-0.1 m/s and body rates
within +-0.3 rad/s per axis.
Recovery is the hover task's own success: no crash, and over the last second of the 5 s
episode within 5 cm of the target and slower than 0.1 m/s.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

__all__ = ["RECOVERY_NOISE", "parse_start", "recovery_config", "train_recovery"]

RECOVERY_NOISE = {"pos_range": 0.05, "max_tilt_deg": 5.0, "vel_range": 0.1, "rate_range": 0.3}
"""Spread of the starts around the observed state (hover task options)."""

RECOVERY_APG = {
    "method": "bptt",
    "num_envs": 32,
    "horizon": 100,
    "learning_rate": 0.01,
    "lr_schedule": "cosine",
    "discounting": 0.99,
    "max_grad_norm": 1.0,
    "redraw_steps": 300,
    "train_substeps": 1,
    "num_checkpoints": 1,
}
"""The BPTT settings of a recovery run (``updates`` of them, see :func:`recovery_config`):
few drones and long windows (1 s), so the gradient sees the way back to the target."""


def parse_start(text: str) -> tuple[float, ...]:
    """The 13 numbers of ``--start "px,py,pz,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz"``.

    Raises:
        ValueError: not 13 comma-separated finite numbers (the message says which).
    """
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 13:
        raise ValueError(
            f"--start: expected 13 comma-separated numbers (px,py,pz,qw,qx,qy,qz,vx,vy,vz,"
            f"wx,wy,wz), got {len(parts)}"
        )
    values = []
    for i, p in enumerate(parts):
        try:
            v = float(p)
        except ValueError:
            raise ValueError(f"--start: entry {i + 1} is not a number: {p[:40]!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"--start: entry {i + 1} is not finite: {p!r}")
        values.append(v)
    return tuple(values)


def recovery_config(
    start, params: str = "crazyflie_x", seed: int = 0, updates: int = 200
) -> dict[str, Any]:
    """The training config of a recovery run (a plain mapping, checked when trained)."""
    apg = {**RECOVERY_APG}
    apg["num_timesteps"] = updates * apg["num_envs"] * apg["horizon"]
    return {
        "trainer": "apg",
        "task": "hover",
        "seed": seed,
        "env": {
            "params": params,
            "randomization": None,
            "options": {
                "start_state": list(start),
                "p_at_target": 0.0,
                "action_mode": "thrust_torque",
                **RECOVERY_NOISE,
            },
        },
        "network": {"policy_hidden": [32, 32], "value_hidden": [8], "activation": "tanh"},
        "apg": apg,
        "eval": {"episodes": 1000, "seed": 12345},
    }


def train_recovery(
    start,
    run_dir,
    params: str = "crazyflie_x",
    seed: int = 0,
    episodes: int = 1000,
    updates: int = 200,
    show_progress: bool = False,
) -> dict[str, Any]:
    """Train a recovery policy for starts around ``start``; returns ``recovery.json``'s data.

    Args:
        start: the 13 numbers of the observed state
            (:attr:`~quadjax.tasks.hover.HoverConfig.start_state`).
        run_dir: the run folder (new or empty).
        params: the vehicle preset or YAML path.
        seed: the training seed.
        episodes: perturbed starts the recovery rate is measured on.
        updates: BPTT updates (each 32 drones x 100 control steps).
        show_progress: draw the progress bar.

    Raises:
        ConfigError: a bad start (e.g. beyond the termination distance) or vehicle.
        FileExistsError: ``run_dir`` holds files.
    """
    from quadjax.files import write_json
    from quadjax.training import load_policy
    from quadjax.training.apg import train_apg
    from quadjax.training.config import check_config
    from quadjax.training.evaluation import check_episodes, evaluate, summarize

    episodes = check_episodes(episodes)
    cfg = check_config(recovery_config(start, params, seed, updates))
    summary = train_apg(cfg, run_dir, show_progress=show_progress)
    t = summary["time_s"]
    policy = load_policy(run_dir)
    t0 = time.time()
    flown = evaluate(policy.make_env(), lambda o, s: policy(o), episodes, cfg.eval.seed)
    result = summarize(flown, "hover")
    record = {
        "start": list(cfg.env.options["start_state"]),
        "params": params,
        "seed": seed,
        "noise": RECOVERY_NOISE,
        "train_s": t["train_s"],
        "compile_s": round(t["env_compile_s"] + t["train_compile_s"], 2),
        "success_rate": result["success_rate"],
        "crash_rate": result["crash_rate"],
        "final_pos_error_median_m": result["final_pos_error_median_m"],
        "within_1cm_rate": result["within_1cm_rate"],
        "episodes": episodes,
        "eval_s": round(time.time() - t0, 2),
        "updates": updates,
    }
    write_json(Path(run_dir) / "recovery.json", record)
    return record
