"""Train a quadjax policy with stable-baselines3's PPO on the batched ``QuadjaxVecEnv``.

``train_sb3(cfg, run_dir)`` trains ``ppo.num_timesteps`` env steps over ``ppo.num_envs``
drones, writes ``ppo.num_checkpoints`` checkpoints (the actor exported for
:func:`quadjax.training.load_policy`, plus what resuming needs: weights, Adam state and
``VecNormalize`` statistics as plain arrays and JSON), the resolved config, TensorBoard
logs and ``progress.jsonl`` into the run folder.

Resuming rebuilds the model from the config and loads those arrays. SB3's own
``PPO.load`` and ``VecNormalize.load`` are not used: both unpickle their files, so a
replaced file in a run folder could run code (measured: a crafted ``vec_normalize.pkl``
ran a shell command on resume).
"""

from __future__ import annotations

import io
import json
import math
import time
from typing import Any

import numpy as np

from quadjax.optional import require
from quadjax.training.checkpoint import (
    CheckpointError,
    read_file,
    refuse_pickles,
    write_checkpoint,
)
from quadjax.training.run import RunStart, finish_run, start_run

__all__ = ["build_model", "load_state", "state_files", "train_sb3"]


def _torch_activation(name):
    require("torch", "the SB3 PPO trainer")
    from torch import nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "silu": nn.SiLU, "elu": nn.ELU}[name]


_RMS = ("obs_rms", "ret_rms")


def state_files(model, venv) -> dict[str, bytes]:
    """What resuming needs, data only: ``sb3_state.npz`` (arrays) and ``sb3_state.json``.

    The arrays: the policy's ``state_dict`` (``policy/<name>``), the optimiser's per-
    parameter state (``optim/<index>/<key>``) and, with ``VecNormalize``, its running
    statistics (``norm/<rms>/<mean|var|count>``, ``norm/returns``).
    """
    arrays = {
        f"policy/{k}": v.detach().cpu().numpy() for k, v in model.policy.state_dict().items()
    }
    opt = model.policy.optimizer.state_dict()
    for idx, st in opt["state"].items():
        for key, val in st.items():
            arrays[f"optim/{idx}/{key}"] = np.asarray(
                val.detach().cpu() if hasattr(val, "detach") else val
            )
    info = {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "param_groups": opt["param_groups"],
    }
    if venv is not None:
        for rms in _RMS:
            if rms not in venv.__dict__:  # VecNormalize keeps only what it normalises
                continue
            r = venv.__dict__[rms]
            arrays[f"norm/{rms}/mean"] = np.asarray(r.mean)
            arrays[f"norm/{rms}/var"] = np.asarray(r.var)
            arrays[f"norm/{rms}/count"] = np.asarray(r.count)
        arrays["norm/returns"] = np.asarray(venv.returns)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return {"sb3_state.npz": buf.getvalue(), "sb3_state.json": json.dumps(info).encode()}


def load_state(model, venv, ckpt) -> None:
    """Load :func:`state_files` into a model (and ``VecNormalize``) built from the config.

    Raises:
        CheckpointError: missing, corrupt or mismatched files, or pickled ones from
            older versions (refused, never read).
    """
    require("torch", "the SB3 PPO trainer")
    import torch

    refuse_pickles(ckpt)
    try:
        info = json.loads(read_file(ckpt, "sb3_state.json").decode("utf-8"))
        with np.load(io.BytesIO(read_file(ckpt, "sb3_state.npz")), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        policy = {k[7:]: torch.as_tensor(v) for k, v in arrays.items() if k.startswith("policy/")}
        model.policy.load_state_dict(policy)
        state: dict[int, dict] = {}
        for k, v in arrays.items():
            if k.startswith("optim/"):
                _, idx, key = k.split("/", 2)
                state.setdefault(int(idx), {})[key] = torch.as_tensor(v)
        model.policy.optimizer.load_state_dict(
            {"state": state, "param_groups": info["param_groups"]}
        )
        model.num_timesteps = int(info["num_timesteps"])
        model._n_updates = int(info["n_updates"])
        if venv is not None:
            for rms in _RMS:
                if rms not in venv.__dict__:
                    continue
                r = venv.__dict__[rms]
                r.mean = arrays[f"norm/{rms}/mean"].astype(np.float64)
                r.var = arrays[f"norm/{rms}/var"].astype(np.float64)
                r.count = float(arrays[f"norm/{rms}/count"])
            venv.returns = arrays["norm/returns"].astype(np.float64)
    except CheckpointError:
        raise
    except Exception as e:  # zip, JSON, key or shape errors: the files are not this model's
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r}: sb3_state.npz / sb3_state.json are corrupt or do "
            f"not match the config's model ({type(e).__name__}: {e})"
        ) from None


def build_model(cfg, ckpt=None):
    """The SB3 ``PPO`` model a config trains, on its ``QuadjaxVecEnv``.

    With ``ckpt``, the checkpoint's weights, optimiser state and statistics are loaded
    (:func:`load_state`). Returns ``(model, venv, raw)``: ``venv`` is the
    ``VecNormalize`` wrapper when the config normalises (else ``raw``), ``raw`` the
    quadjax vector env.
    """
    from pydantic import BaseModel

    require("stable_baselines3", "the SB3 PPO trainer")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from quadjax.envs.sb3_env import QuadjaxVecEnv
    from quadjax.training.config import check_config, make_env, ppo_arguments

    if not isinstance(cfg, BaseModel):  # the plain config a checkpoint records
        cfg = check_config(cfg)
    ppo = cfg.ppo
    raw = QuadjaxVecEnv(make_env(cfg), num_envs=ppo.num_envs, seed=cfg.seed)
    venv = VecMonitor(raw)  # episode returns and lengths for the progress log
    if _wrapped(cfg):  # running mean / variance of observations, as Brax's PPO does
        venv = VecNormalize(
            venv,
            norm_obs=ppo.normalize_observations,
            norm_reward=ppo.normalize_rewards,
            clip_obs=10.0,
            gamma=ppo.gamma,  # PPO's discount
        )
    net = cfg.network
    model = PPO(
        "MlpPolicy",
        venv,
        policy_kwargs={
            "net_arch": {"pi": net.policy_hidden, "vf": net.value_hidden},
            "activation_fn": _torch_activation(net.activation),
            "log_std_init": math.log(net.init_noise_std),
        },
        seed=cfg.seed,
        device="cpu",
        verbose=0,
        **{
            k: v
            for k, v in ppo_arguments(ppo, PPO.__init__, SB3_OWNED).items()
            if k not in _OWN_KEYS
        },
    )
    if ckpt is not None:
        load_state(model, venv if _wrapped(cfg) else None, ckpt)
    return model, venv, raw


SB3_OWNED = {"self", "policy", "env", "policy_kwargs", "verbose", "seed", "device"}
"""``stable_baselines3.PPO`` arguments quadjax's trainer sets itself."""
_OWN_KEYS = (
    "num_timesteps",
    "num_envs",
    "num_checkpoints",
    "normalize_observations",
    "normalize_rewards",
)
"""The ``ppo`` keys this trainer uses itself (not ``stable_baselines3.PPO`` arguments)."""


def _wrapped(cfg) -> bool:
    return bool(cfg.ppo.normalize_observations or cfg.ppo.normalize_rewards)


def train_sb3(cfg, run_dir, resume: bool = False, show_progress: bool = True) -> dict[str, Any]:
    """Train with SB3 PPO; returns a summary (steps, wall time, last logged metrics)."""
    require("stable_baselines3", "the SB3 PPO trainer")
    from stable_baselines3.common.logger import Logger

    run = start_run(cfg, run_dir, resume, "sb3")
    cfg = run.cfg
    run.clock.setup()
    model, venv, raw = build_model(cfg, run.ckpt)
    total, done = cfg.ppo.num_timesteps, int(model.num_timesteps)
    if total - done <= 0:
        out = {"steps": done, "wall_s": 0.0, "message": "budget already trained"}
        return {**out, **finish_run(run, None, fresh=False)}
    meta = run.meta_for(
        raw.quad_env.observation_size, raw.quad_env.action_size, raw.quad_env.params
    )
    logger = run.logger(total, done, show_progress)
    saver = _Saver(run, model, venv, meta)
    # SB3's own logger would make an empty SB3-<date> folder in the temp dir on every run;
    # progress, TensorBoard and checkpoints are this trainer's job (RunLogger above).
    model.set_logger(Logger(folder=None, output_formats=[]))
    try:
        every = max(1, math.ceil(total / cfg.ppo.num_checkpoints))
        callback = _callback(logger, saver, done, every, run)
        run.clock.training()  # (the env's step compiles in the first rollout)
        model.learn(total - done, callback=callback, reset_num_timesteps=False)
    finally:
        logger.close()
    saver(int(model.num_timesteps))
    return logger.summary("sb3", cfg.task, run.t_start, finish_run(run, None))


class _Saver:
    """Writes one checkpoint: the exported actor plus the data-only resume state."""

    def __init__(self, run: RunStart, model, venv, meta: dict):
        self.run, self.model, self.venv, self.meta = run, model, venv, meta

    def __call__(self, step: int) -> None:
        from quadjax.training.policy import sb3_to_bytes

        ppo = self.run.cfg.ppo
        norm = self.venv if ppo.normalize_observations else None
        files = {"policy.msgpack": sb3_to_bytes(self.model, norm)}
        files.update(state_files(self.model, self.venv if _wrapped(self.run.cfg) else None))
        meta = {**self.meta, "wall_s": self.run.elapsed()}
        write_checkpoint(self.run.run_dir, step, files, meta)


def _callback(logger, save, done: int, every: int, run: RunStart):
    """The SB3 callback: log each rollout's statistics, checkpoint every ``every`` steps."""
    require("stable_baselines3", "the SB3 PPO trainer")
    from stable_baselines3.common.callbacks import BaseCallback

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
            metrics["wall_clock_s"] = run.elapsed()
            logger.log(n, metrics)
            if n >= self.next_ckpt:
                save(n)
                self.next_ckpt = (n // every + 1) * every

    return Callback()
