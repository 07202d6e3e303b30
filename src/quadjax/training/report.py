"""Evaluation reports: JSON numbers, PNG plots and a GIF, learned policy beside the baseline.

``evaluate_run(run, episodes, json_path)`` is what ``train/evaluate.py`` runs.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from quadjax.files import writable_folder, write_json
from quadjax.optional import require
from quadjax.schema import NonNegativeInt, check
from quadjax.tasks.task import drawable_path
from quadjax.training.evaluation import (
    HOVER_SUCCESS,
    TRACK_SUCCESS_RMSE_M,
    attitude_deg,
    baseline_action,
    baseline_env,
    check_episodes,
    evaluate,
    summarize,
)
from quadjax.training.policy import load_policy

__all__ = ["evaluate_run", "fixed_physics", "parse_perturbation", "plot_flights", "write_json"]


def parse_perturbation(items) -> dict[str, float]:
    """``["mass=1.2", "k_thrust=0.8"]`` -> ``{"mass": 1.2, "k_thrust": 0.8}`` (checked)."""
    from quadjax.plant.randomization import RANDOMIZABLE

    out = {}
    for item in items:
        name, _, value = str(item).partition("=")
        if name not in RANDOMIZABLE:
            raise ValueError(f"--perturb {item!r}: expected NAME=FACTOR, NAME in {RANDOMIZABLE}")
        try:
            factor = float(value)
        except ValueError:
            raise ValueError(f"--perturb {item!r}: FACTOR must be a number") from None
        if not (PERTURB_RANGE[0] <= factor <= PERTURB_RANGE[1]):  # NaN fails too
            raise ValueError(
                f"--perturb {item!r}: FACTOR must be a number in [{PERTURB_RANGE[0]:g}, "
                f"{PERTURB_RANGE[1]:g}] (a vehicle the float32 simulator can hold)"
            )
        out[name] = factor
    return out


PERTURB_RANGE = (1e-6, 1e6)
"""Factors ``--perturb`` accepts: far beyond any airframe, and safe in float32."""


def fixed_physics(perturb: dict[str, float]) -> dict[str, list[float]]:
    """A randomisation that always draws ``perturb``'s factors, e.g. ``{"mass": 1.2}``.

    Pass it as ``policy.make_env(randomization=...)``: every episode flies that one
    off-nominal vehicle; parameters not named keep the preset's value.
    """
    return {name: [factor, factor] for name, factor in perturb.items()}


def _vehicle_record(policy, params) -> dict[str, Any]:
    """Which vehicle the report flew: the run's recorded one, or ``params`` given."""
    if params is not None:
        return {"source": "given (--params)", "preset": params}
    physics = policy.meta.get("physics")
    if physics is None:
        return {"source": "the config's preset today (checkpoint without a record)"}
    return {"source": "recorded by the run", "preset": physics["preset"],
            "sha256": physics["sha256"]}  # fmt: skip


PUSH_EVAL = {"rate": 1.0, "duration": 0.1, "until": 2.5}
"""The pushes of ``evaluate --push F``: 0.1 s each, 1 per second, none after 2.5 s."""


def with_surroundings(options: dict[str, Any], surroundings: dict[str, Any]) -> dict[str, Any]:
    """A run's task options with its wind and pushes replaced by ``surroundings``.

    They belong to the plant section; the same option in the short form (at the top
    level) is dropped, so the config never holds it both ways.
    """
    out = {k: v for k, v in options.items() if k not in surroundings}
    plant = {k: v for k, v in (out.get("plant") or {}).items() if k not in surroundings}
    out["plant"] = {**plant, **surroundings}
    return out


def surroundings_options(wind=None, turbulence=0.0, push=None) -> dict[str, Any]:
    """Task options for an evaluation in a fixed wind and/or under pushes.

    Raises:
        ValueError: a negative or non-finite speed, turbulence or push fraction.
    """
    out: dict[str, Any] = {}
    for name, value in (("wind", wind), ("turbulence", turbulence), ("push", push)):
        if value is not None and not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    if wind is not None or turbulence:
        speed = float(wind or 0.0)
        out["wind"] = {"speed": [speed, speed], "turbulence": float(turbulence)}
    if push is not None:
        out["disturbance"] = {**PUSH_EVAL, "force": [float(push), float(push)]}
    return out


def evaluate_run(
    run,
    episodes: int | None = None,
    json_path=None,
    seed: int | None = None,
    perturb: dict[str, float] | None = None,
    plots: bool = True,
    gif: bool = True,
    force: bool = False,
    wind: float | None = None,
    turbulence: float = 0.0,
    push: float | None = None,
    params: str | None = None,
) -> dict[str, Any]:
    """Evaluate a run's policy and the baseline controller on the same episodes.

    Args:
        run: run folder (newest checkpoint) or checkpoint folder, from either trainer.
        episodes: number of episodes (default: the config's ``eval.episodes``).
        json_path: where to write the report (default ``RUN/eval/report.json``); plots and
            the GIF go beside it as ``<stem>_flights.png``, ``<stem>_paths.png`` and
            ``<stem>.gif``.
        seed: episode seed (default: the config's ``eval.seed``).
        perturb: fly fixed off-nominal physics, e.g. ``{"mass": 1.2, "k_thrust": 0.8}``
            (factors on the nominal vehicle; controllers still assume the nominal one).
            Without it the episodes use the run's training randomisation.
        force: replace an existing report instead of refusing.
        wind: fly in a mean wind of this speed (m/s, random direction per episode), with
            Dryden ``turbulence`` (sigma_w, m/s), instead of the run's own wind.
        push: push each episode with forces of this fraction of the vehicle's weight
            (0.1 s each, 1 per second on average, none after 2.5 s so the last 1.5 s
            judge the recovery), instead of the run's own pushes.
        params: fly another vehicle preset or YAML (e.g. ``crazyflie_x_aero``: the wind
            acts through the vehicle's drag).

    Returns:
        the report: the policy's numbers at the top level, the baseline's under
        ``"baseline"``.
    """
    policy = load_policy(run)
    cfg = policy.meta["config"]
    episodes = check_episodes(cfg["eval"]["episodes"] if episodes is None else episodes)
    seed = cfg["eval"]["seed"] if seed is None else seed
    check("seed", seed, NonNegativeInt)
    if json_path is None:
        json_path = Path(policy.meta["path"]).parent.parent / "eval" / "report.json"
    json_path = Path(json_path)
    stem = json_path.with_suffix("")
    _check_outputs(json_path, plots, gif, force)

    overrides = {}
    if perturb:
        overrides["randomization"] = fixed_physics(perturb)
    if params is not None:
        overrides["params"] = params
    surroundings = surroundings_options(wind, turbulence, push)
    if surroundings:
        overrides["options"] = with_surroundings(cfg["env"].get("options", {}), surroundings)
    env = policy.make_env(**overrides)
    keep = 4 if (plots or gif) else 0
    learned = evaluate(env, lambda obs, s: policy(obs), episodes, seed, keep=keep)
    geo_env = baseline_env(env)  # rotor-speed actions where the policy flies CTBR
    classic = evaluate(geo_env, baseline_action(geo_env), episodes, seed, keep=keep)
    report = {
        "task": policy.task,
        "trainer": policy.trainer,
        "checkpoint": policy.meta["path"],
        "trained_steps": policy.step,
        "seed": seed,
        "perturbation": perturb or None,
        "params": params,
        "vehicle": _vehicle_record(policy, params),
        "surroundings": surroundings or None,
        "randomization": cfg["env"]["randomization"] if not perturb else None,
        **summarize(learned, policy.task),
        "baseline": {
            "controller": "geometric" if geo_env is env else "geometric (rotor speeds)",
            **summarize(classic, policy.task),
        },
        "criteria": {
            "hover_success": HOVER_SUCCESS,
            "track_success_rmse_m": TRACK_SUCCESS_RMSE_M,
        },
    }
    report.update(_pictures(learned, classic, env, stem, plots, gif))
    write_json(json_path, report)
    report["json"] = str(json_path)
    if not (perturb or params or surroundings):
        record_evaluation(Path(policy.meta["path"]), report)
    return report


SUMMARY_KEYS = (
    "episodes",
    "seed",
    "success_rate",
    "crash_rate",
    "final_pos_error_median_m",
    "within_1cm_rate",
    "within_2cm_rate",
    "rmse_m",
)
"""The report's numbers that :func:`record_evaluation` copies into the run's summary."""


def record_evaluation(checkpoint: Path, report: dict[str, Any]) -> None:
    """Add a nominal evaluation to its run's ``train_summary.json`` (``"evaluation"``).

    The summary then shows the success rate beside the median final error and the
    within-1/2-cm rates. A checkpoint outside a run folder, or a run without a summary,
    is left alone; a summary that cannot be read is not replaced (a warning says so).
    """
    summary = checkpoint.parent.parent / "train_summary.json"
    if checkpoint.parent.name != "checkpoints" or not summary.is_file():
        return
    try:
        data = json.loads(summary.read_text())
    except (OSError, ValueError) as e:
        warnings.warn(f"{summary}: not updated with the evaluation ({e})", stacklevel=3)
        return
    data["evaluation"] = {
        "checkpoint": checkpoint.name,
        **{k: report[k] for k in SUMMARY_KEYS if k in report},
        "report": report["json"],
    }
    write_json(summary, data)


def _pictures(learned, classic, env, stem, plots: bool, gif: bool) -> dict:
    """Draw the flight plots and the GIF asked for; their paths for the report."""
    out = {}
    if plots:
        plot_flights(learned, classic, env, stem)
        out["plots"] = [f"{stem}_flights.png", f"{stem}_paths.png"]
    if gif:
        from quadjax.render import save_gif

        traj = np.moveaxis(learned["traj"], 0, 1)  # (T, N, 13+)
        ref = drawable_path(learned["ref_pos"][0])
        save_gif(traj, env.params, f"{stem}.gif", ref=ref, dt=env.config.control_dt)
        out["gif"] = f"{stem}.gif"
    return out


def _check_outputs(json_path: Path, plots: bool, gif: bool, force: bool) -> None:
    """Refuse folders and (without ``force``) existing files, before anything is flown."""
    stem = json_path.with_suffix("")
    outputs = [json_path]
    if plots:
        outputs += [Path(f"{stem}_flights.png"), Path(f"{stem}_paths.png")]
    if gif:
        outputs.append(Path(f"{stem}.gif"))
    folders = [str(p) for p in outputs if p.is_dir()]
    if folders:
        raise ValueError(f"report paths are folders, not files: {folders}")
    existing = [str(p) for p in outputs if p.exists()]
    if existing and not force:
        raise FileExistsError(f"report files exist: {existing}; pass --force to replace them")
    writable_folder(json_path.parent)


def plot_flights(learned: dict, classic: dict, env, stem) -> None:
    """Position and attitude vs time, and 3-D paths with the reference, for both."""
    require("matplotlib", "training plots")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = env.config.control_dt
    T = learned["traj"].shape[1]
    t = np.arange(T) * dt
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for col, (name, res) in enumerate((("policy", learned), ("geometric", classic))):
        err = res["traj"][..., 0:3] - res["ref_pos"]
        att = attitude_deg(res["traj"])
        for k in range(err.shape[0]):
            for i, c in enumerate("xyz"):
                axes[0, col].plot(t, err[k, :, i], f"C{i}", lw=0.8, label=c if k == 0 else None)
                label = ("roll", "pitch", "yaw")[i] if k == 0 else None
                axes[1, col].plot(t, att[k, :, i], f"C{i}", lw=0.8, label=label)
        axes[0, col].set_title(f"{name}: position error (m)")
        axes[1, col].set_title(f"{name}: attitude (deg)")
        axes[1, col].set_xlabel("t (s)")
        axes[0, col].legend(loc="upper right", fontsize=8)
        axes[1, col].legend(loc="upper right", fontsize=8)
        axes[0, col].grid(alpha=0.3)
        axes[1, col].grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, f"{stem}_flights.png")

    fig = plt.figure(figsize=(10, 5))
    for col, (name, res) in enumerate((("policy", learned), ("geometric", classic))):
        ax = fig.add_subplot(1, 2, col + 1, projection="3d")
        for k in range(res["traj"].shape[0]):
            p = res["traj"][k, :, 0:3]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=0.9)
            ax.scatter(*p[0], s=8, c="k")
        r = res["ref_pos"][0]
        ax.plot(r[:, 0], r[:, 1], r[:, 2], "r--", lw=1.0, label="reference")
        ax.set_title(f"{name}: 3-D paths")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, f"{stem}_paths.png")


def _save(fig, path) -> None:
    require("matplotlib", "training plots")
    import matplotlib.pyplot as plt

    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    os.replace(tmp, path)
