"""Train a quadjax policy with stable-baselines3's PPO on the batched ``QuadjaxVecEnv``.

``train_sb3(cfg, run_dir)`` trains ``ppo.num_timesteps`` env steps over ``ppo.num_envs``
drones, writes ``ppo.num_checkpoints`` checkpoints (the SB3 model zip, for resuming with
its optimiser state, plus the actor exported for :func:`quadjax.training.load_policy`),
the resolved config, TensorBoard logs and ``progress.jsonl`` into the run folder.
"""

from __future__ import annotations

import io
import math
import pickle
import time
from typing import Any

from quadjax.training.brax_ppo import resume_state
from quadjax.training.checkpoint import (
    new_run_dir,
    read_file,
    write_checkpoint,
)
from quadjax.training.config import _sb3_ppo_defaults, check_config, save_config
from quadjax.training.progress import RunLogger

__all__ = ["train_sb3"]


def _torch_activation(name):
    from torch import nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "silu": nn.SiLU, "elu": nn.ELU}[name]


def _pickled_stats(venv) -> bytes:
    """VecNormalize statistics without the wrapped env (SB3's own save does the same)."""
    inner = venv.venv
    venv.venv = None
    try:
        return pickle.dumps(venv)
    finally:
        venv.venv = inner


def train_sb3(
    cfg: dict[str, Any], run_dir, resume: bool = False, show_progress: bool = True
) -> dict[str, Any]:
    """Train with SB3 PPO; returns a summary (steps, wall time, last logged metrics)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    from quadjax.envs.sb3_env import QuadjaxVecEnv
    from quadjax.training.policy import sb3_to_bytes

    cfg = check_config(cfg)
    if cfg["trainer"] != "sb3":
        raise ValueError(f"trainer: this script trains 'sb3' configs, got {cfg['trainer']!r}")
    t_start = time.time()
    run_dir = new_run_dir(run_dir, resume)
    ckpt = None
    if resume:
        ckpt, _ = resume_state(run_dir, cfg, "sb3")
    save_config(cfg, run_dir / "config.yaml")

    ppo_kw = dict(cfg["ppo"])
    total = ppo_kw.pop("num_timesteps")
    num_envs = ppo_kw.pop("num_envs")
    n_ckpt = ppo_kw.pop("num_checkpoints")
    normalize = ppo_kw.pop("normalize_observations")
    norm_reward = ppo_kw.pop("normalize_rewards")
    wrapped = normalize or norm_reward
    env_cfg = cfg["env"]
    raw = QuadjaxVecEnv(
        cfg["task"],
        num_envs=num_envs,
        seed=cfg["seed"],
        params=env_cfg["params"],
        randomization=env_cfg["randomization"],
        motor_dynamics=env_cfg["motor_dynamics"],
        **env_cfg["options"],
    )
    venv = raw
    if wrapped:  # running mean / variance of observations, as Brax's PPO does (+ returns)
        if ckpt is not None:
            venv = pickle.loads(read_file(ckpt, "vec_normalize.pkl"))
            venv.set_venv(raw)
        else:
            venv = VecNormalize(
                raw,
                norm_obs=normalize,
                norm_reward=norm_reward,
                clip_obs=10.0,
                gamma=ppo_kw.get("gamma", _sb3_ppo_defaults()["gamma"]),  # PPO's discount
            )
    net = cfg["network"]
    if ckpt is not None:
        model = PPO.load(io.BytesIO(read_file(ckpt, "sb3_model.zip")), env=venv, device="cpu")
    else:
        model = PPO(
            "MlpPolicy",
            venv,
            policy_kwargs={
                "net_arch": {"pi": net["policy_hidden"], "vf": net["value_hidden"]},
                "activation_fn": _torch_activation(net["activation"]),
                "log_std_init": math.log(net["init_noise_std"]),
            },
            seed=cfg["seed"],
            device="cpu",
            verbose=0,
            **ppo_kw,
        )
    done = int(model.num_timesteps)
    meta = {
        "trainer": "sb3",
        "task": cfg["task"],
        "obs_size": raw.quad_env.observation_size,
        "action_size": raw.quad_env.action_size,
        "network": net,
        "config": cfg,
    }
    if total - done <= 0:
        return {"steps": done, "wall_s": 0.0, "message": "budget already trained"}
    logger = RunLogger(run_dir, total, done, show_progress)
    every = max(1, math.ceil(total / n_ckpt))

    def save(step):
        buf = io.BytesIO()
        model.save(buf)
        norm = venv if normalize else None
        files = {"policy.msgpack": sb3_to_bytes(model, norm), "sb3_model.zip": buf.getvalue()}
        if wrapped:
            files["vec_normalize.pkl"] = _pickled_stats(venv)
        write_checkpoint(run_dir, step, files, {**meta, "wall_s": time.time() - t_start})

    class Callback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t_last, self.n_last = time.time(), done
            self.next_ckpt = (done // every + 1) * every

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            now, n = time.time(), self.model.num_timesteps
            metrics = {"training/sps": (n - self.n_last) / max(now - self.t_last, 1e-9)}
            self.t_last, self.n_last = now, n
            buf = self.model.ep_info_buffer
            if buf:
                metrics["train/episode_return"] = sum(e["r"] for e in buf) / len(buf)
                metrics["train/episode_length"] = sum(e["l"] for e in buf) / len(buf)
            metrics["wall_clock_s"] = now - t_start
            logger.log(n, metrics)
            if n >= self.next_ckpt:
                save(n)
                self.next_ckpt = (n // every + 1) * every

    # SB3's own logger would make an empty SB3-<date> folder in the temp dir on every run;
    # progress, TensorBoard and checkpoints are this trainer's job (RunLogger above).
    model.set_logger(Logger(folder=None, output_formats=[]))
    try:
        model.learn(total - done, callback=Callback(), reset_num_timesteps=False)
    finally:
        logger.close()
    save(int(model.num_timesteps))
    return logger.summary("sb3", cfg["task"], t_start)
