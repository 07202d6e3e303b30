"""Train a quadjax policy with Brax's own PPO (``brax.training.agents.ppo.train``).

``train_brax(cfg, run_dir)`` runs ``ppo.train`` on the config's environment and writes a
checkpoint at every evaluation (``ppo.num_evals`` of them), the resolved config, a
TensorBoard log and ``progress.jsonl`` into the run folder. ``resume=True`` continues a
run from its newest checkpoint: weights and observation statistics are restored (Brax
does not expose its optimiser state, so Adam restarts), and training goes on until the
config's ``ppo.num_timesteps`` is reached. A config's ``stages`` continue the run the same
way with changed PPO settings (e.g. a lower learning rate to settle the policy), each up to
its own ``num_timesteps``; a resumed run picks up in the stage it stopped in.
"""

from __future__ import annotations

import contextlib
import functools
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from quadjax.training.checkpoint import (
    latest_checkpoint,
    new_run_dir,
    read_file,
    read_meta,
    write_checkpoint,
)
from quadjax.training.config import check_config, load_config, make_env, save_config
from quadjax.training.progress import RunLogger

__all__ = ["train_brax", "resume_state"]


def resume_state(run_dir: Path, cfg: dict[str, Any], trainer: str):
    """Newest checkpoint of a run to resume: ``(ckpt_dir, meta)``, checked against ``cfg``.

    Raises:
        CheckpointError: no checkpoint, or it is from another trainer or task.
        ValueError: the run's saved config has another trainer, task or network.
    """
    saved = load_config(run_dir / "config.yaml") if (run_dir / "config.yaml").exists() else None
    if saved is not None:
        for key in ("trainer", "task", "network"):
            if saved[key] != cfg[key]:
                raise ValueError(
                    f"--resume: the run in {str(run_dir)!r} has {key}={saved[key]!r}, "
                    f"the config asks for {cfg[key]!r}"
                )
    ckpt = latest_checkpoint(run_dir)
    meta = read_meta(ckpt, trainer=trainer, task=cfg["task"])
    return ckpt, meta


def train_brax(
    cfg: dict[str, Any], run_dir, resume: bool = False, show_progress: bool = True
) -> dict[str, Any]:
    """Train with Brax PPO; returns a summary (steps, wall time, last eval metrics).

    Args:
        cfg: a training config (validated again here).
        run_dir: the run folder; must be new or empty unless ``resume``.
        resume: continue the run's newest checkpoint.
        show_progress: draw the progress bar.
    """
    from brax.training.agents.ppo import train as brax_ppo

    import quadjax.envs.brax_env as brax_env
    from quadjax.training.policy import brax_from_bytes, brax_networks, brax_to_bytes

    cfg = check_config(cfg)
    if cfg["trainer"] != "brax":
        raise ValueError(f"trainer: this script trains 'brax' configs, got {cfg['trainer']!r}")
    t_start = time.time()
    run_dir = new_run_dir(run_dir, resume)
    done, restore = 0, None
    if resume:
        ckpt, meta = resume_state(run_dir, cfg, "brax")
        restore = brax_from_bytes(meta, read_file(ckpt, "policy.msgpack"), str(ckpt))
        done = meta["step"]
    if not (run_dir / "config.yaml").exists():  # a resume never rewrites the resolved config
        save_config(cfg, run_dir / "config.yaml")

    quad_env = make_env(cfg)
    privileged = cfg["network"]["value_obs"] == "privileged"
    env = brax_env.QuadjaxBraxEnv(
        cfg["task"], config=quad_env.config, privileged_obs=privileged, **_vehicle(cfg)
    )
    ppo_kw = dict(cfg["ppo"])
    # (end step, PPO settings) per stage: the ppo section, then each of ``stages``.
    plan = [(ppo_kw.pop("num_timesteps"), {})]
    for stage in cfg["stages"]:
        changes = dict(stage)
        plan.append((changes.pop("num_timesteps"), changes))
    total = plan[-1][0]
    ppo_kw.setdefault("episode_length", env.episode_length)
    ppo_kw.setdefault("normalize_observations", True)
    if not ppo_kw["normalize_observations"]:  # (stages: refused by check_config)
        raise ValueError("ppo.normalize_observations: quadjax policies are saved normalised")
    remaining = total - done
    meta = {
        "trainer": "brax",
        "task": cfg["task"],
        "obs_size": quad_env.observation_size,  # the policy's; the critic's below
        "action_size": env.action_size,
        "network": cfg["network"],
        "config": cfg,
    }
    if privileged:
        meta["value_obs_size"] = env.observation_size["privileged_state"][0]
    if remaining <= 0:
        return {"steps": done, "wall_s": 0.0, "message": "budget already trained"}

    logger = RunLogger(run_dir, total, done, show_progress)

    def on_params(step, make_policy, params):
        if step == 0:  # the untrained (or just restored) start: nothing new to save
            return
        files = {"policy.msgpack": brax_to_bytes(params)}
        write_checkpoint(run_dir, done + step, files, {**meta, "wall_s": time.time() - t_start})

    def on_progress(step, metrics):
        logger.log(done + step, {**metrics, "wall_clock_s": time.time() - t_start})

    factory = functools.partial(_factory, network=cfg["network"], builder=brax_networks)
    # A strongly typed eps keeps the normaliser's pytree types fixed across evaluations.
    ppo_kw["normalize_observations_std_eps"] = np.float32(
        ppo_kw.get("normalize_observations_std_eps", 0.0)
    )
    try:
        with _run_compile_cache():
            for end, changes in plan:
                if done >= end:
                    continue
                brax_ppo.train(
                    environment=env,
                    num_timesteps=end - done,
                    network_factory=factory,
                    seed=cfg["seed"] + done,  # a resumed run does not replay the randomness
                    progress_fn=on_progress,
                    policy_params_fn=on_params,
                    restore_params=restore,
                    **{**ppo_kw, **changes},
                )
                # The next stage starts from this one's newest checkpoint.
                ckpt, last = resume_state(run_dir, cfg, "brax")
                restore = brax_from_bytes(last, read_file(ckpt, "policy.msgpack"), str(ckpt))
                done = last["step"]
    finally:
        logger.close()
    return logger.summary("brax", cfg["task"], t_start)


@contextlib.contextmanager
def _run_compile_cache():
    """A persistent XLA compilation cache scoped to one training run.

    Brax PPO compiles its training epoch a second time on the second call, with identical
    HLO (only the placement of its inputs differs); at the default sizes that costs 8-10 s
    of a one-minute run. A cache in a temporary folder turns it into a cache hit. Leaves a
    cache the user configured alone, and restores the global setting afterwards.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    if jax.config.jax_compilation_cache_dir:
        yield
        return
    folder = tempfile.mkdtemp(prefix="quadjax-xla-")
    old_min = jax.config.jax_persistent_cache_min_compile_time_secs
    compilation_cache.reset_cache()
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    try:
        yield
    finally:
        jax.config.update("jax_compilation_cache_dir", None)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", old_min)
        compilation_cache.reset_cache()
        shutil.rmtree(folder, ignore_errors=True)


def _vehicle(cfg):
    env = cfg["env"]
    return {k: env[k] for k in ("params", "randomization", "motor_dynamics")}


def _factory(obs_size, action_size, preprocess_observations_fn, network, builder):
    # Brax calls network_factory(obs_shape, action_size, preprocess_observations_fn=...);
    # the obs shape arrives as a tuple (a dict of them for the privileged critic),
    # quadjax's builder always normalises.
    size = obs_size[0] if isinstance(obs_size, tuple) else obs_size
    return builder(size, action_size, network)
