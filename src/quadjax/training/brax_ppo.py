"""Train a quadjax policy with Brax's own PPO (``brax.training.agents.ppo.train``).

``train_brax(cfg, run_dir)`` runs ``ppo.train`` on the config's environment and writes a
checkpoint at every evaluation (``ppo.num_evals`` of them), the resolved config, a
TensorBoard log and ``progress.jsonl`` into the run folder. ``resume=True`` continues a
run from its newest checkpoint: weights and observation statistics are restored (Brax
does not expose its optimiser state, so Adam restarts), and training goes on until the
config's ``ppo.num_timesteps`` is reached. A config's ``stages`` continue the run the same
way with changed PPO settings (e.g. a lower learning rate to settle the policy), each up to
its own ``num_timesteps``; a resumed run picks up in the stage it stopped in.

Fast by default on a CPU (docs/training.md, "Time to a hover policy"): no in-loop
evaluation unless ``ppo.run_evals: true`` (Brax's evaluator then also runs at step 0),
so Brax's evaluator is handed a stand-in env that compiles in milliseconds; the networks
are initialised by one compiled function, not op by op; executables go to the persistent
compilation cache (:mod:`quadjax.training.compilation`). ``train_summary.json`` has the
run's time breakdown (``time_s``).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import numpy as np

from quadjax.optional import require
from quadjax.training.checkpoint import read_file, write_checkpoint
from quadjax.training.compilation import compile_cache
from quadjax.training.config import make_env, ppo_arguments
from quadjax.training.run import RunStart, finish_run, resume_state, start_run

__all__ = ["train_brax"]


def train_brax(cfg, run_dir, resume: bool = False, show_progress: bool = True) -> dict[str, Any]:
    """Train with Brax PPO; returns a summary (steps, wall time, last eval metrics).

    Args:
        cfg: a training config (a mapping or a loaded config; validated here).
        run_dir: the run folder; must be new or empty unless ``resume``.
        resume: continue the run's newest checkpoint.
        show_progress: draw the progress bar.
    """
    import quadjax.envs.brax_env as brax_env
    from quadjax.training.policy import brax_from_bytes

    run = start_run(cfg, run_dir, resume, "brax")
    cfg = run.cfg
    done, restore = 0, None
    if run.ckpt is not None:
        restore = brax_from_bytes(run.meta, read_file(run.ckpt, "policy.msgpack"), str(run.ckpt))
        done = run.meta["step"]
    quad_env = make_env(cfg)
    privileged = cfg.network.value_obs == "privileged"
    env = brax_env.QuadjaxBraxEnv(quad_env, privileged_obs=privileged)
    # (the policy's observation size; the critic's is added below)
    meta = run.meta_for(quad_env.observation_size, env.action_size, quad_env.params)
    if privileged:
        meta["value_obs_size"] = env.observation_size["privileged_state"][0]
    plan = _stage_plan(cfg)
    previous_end = plan[-2][0] if len(plan) > 1 else None  # (checkpoint selection)
    if plan[-1][0] - done <= 0:
        out = {"steps": done, "wall_s": 0.0, "message": "budget already trained"}
        return {**out, **finish_run(run, previous_end, fresh=False)}
    logger = run.logger(plan[-1][0], done, show_progress)
    try:
        with compile_cache():
            _train_stages(run, env, meta, plan, _ppo_kwargs(cfg, env), done, restore, logger)
    finally:
        logger.close()
    return logger.summary("brax", cfg.task, run.t_start, finish_run(run, previous_end))


def _stage_plan(cfg) -> list[tuple[int, dict]]:
    """(end step, PPO settings changed) per stage: the ``ppo`` section, then ``stages``."""
    plan = [(cfg.ppo.num_timesteps, {})]
    for stage in cfg.stages:
        changes = stage.model_dump(exclude_unset=True)
        plan.append((changes.pop("num_timesteps"), changes))
    return plan


BRAX_OWNED = {
    "environment", "eval_env", "network_factory", "progress_fn", "policy_params_fn",
    "randomization_fn", "wrap_env_fn", "save_checkpoint_path", "restore_checkpoint_path",
    "restore_params", "restore_value_fn", "seed", "vision", "augment_pixels",
}  # fmt: skip
"""``ppo.train`` arguments quadjax's trainer sets itself (never from a config)."""


def _ppo_kwargs(cfg, env) -> dict[str, Any]:
    """``ppo.train`` arguments of the config (those it sets), with quadjax's defaults."""
    require("brax", "the Brax PPO trainer")
    from brax.training.agents.ppo import train as brax_ppo

    kw = ppo_arguments(cfg.ppo, brax_ppo.train, BRAX_OWNED)
    kw.pop("num_timesteps")
    kw.setdefault("episode_length", env.episode_length)
    kw.setdefault("normalize_observations", True)
    kw.setdefault("run_evals", False)  # quadjax evaluates after training (1000 episodes)
    if not kw["normalize_observations"]:  # (stages: refused by the schema)
        raise ValueError("ppo.normalize_observations: quadjax policies are saved normalised")
    # A strongly typed eps keeps the normaliser's pytree types fixed across evaluations.
    kw["normalize_observations_std_eps"] = np.float32(kw.get("normalize_observations_std_eps", 0))
    return kw


def _train_stages(run: RunStart, env, meta, plan, ppo_kw, done, restore, logger) -> None:
    """Run ``ppo.train`` once per stage, each from the previous one's newest checkpoint."""
    require("brax", "the Brax PPO trainer")
    from brax.training.agents.ppo import train as brax_ppo

    import quadjax.envs.brax_env as brax_env
    from quadjax.training.policy import brax_from_bytes, brax_networks, brax_to_bytes

    start = done

    def on_params(step, make_policy, params):
        if step == 0:  # the untrained (or just restored) start: nothing new to save
            run.clock.training()  # Brax calls this right before its first epoch
            return
        files = {"policy.msgpack": brax_to_bytes(params)}
        write_checkpoint(run.run_dir, start + step, files, {**meta, "wall_s": run.elapsed()})

    def on_progress(step, metrics):
        run.clock.add_eval(metrics.get("eval/epoch_eval_time", 0.0))
        logger.log(start + step, {**metrics, "wall_clock_s": run.elapsed()})

    factory = functools.partial(_factory, network=meta["network"], builder=brax_networks)
    for end, changes in plan:
        if done >= end:
            continue
        start = done
        kw = {**ppo_kw, **changes}
        if not kw["run_evals"]:  # Brax builds (and compiles) its evaluator regardless
            kw["eval_env"] = _NoEvalEnv(env)
        run.clock.setup()
        brax_ppo.train(
            environment=env,
            num_timesteps=end - done,
            network_factory=factory,
            seed=run.cfg.seed + done,  # a resumed run does not replay the randomness
            progress_fn=on_progress,
            policy_params_fn=on_params,
            restore_params=restore,
            # Brax's wrapping with an auto-reset that draws only the starts it uses: the
            # same episodes, fewer resets (quadjax.envs.brax_env.AutoResetWrapper)
            wrap_env_fn=brax_env.wrap_for_training,
            **kw,
        )
        ckpt, last = resume_state(run.run_dir, run.cfg, "brax")
        done = last["step"]
        if done < plan[-1][0]:  # another stage follows: it starts from this checkpoint
            restore = brax_from_bytes(last, read_file(ckpt, "policy.msgpack"), str(ckpt))


class _NoEvalEnv:
    """A stand-in for Brax's evaluator when in-loop evaluation is off: never flown.

    ``ppo.train`` builds its ``Evaluator`` and compiles its reset even with
    ``run_evals=False``. This env has the real one's sizes and a reset that costs
    nothing to compile.
    """

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):  # sizes and properties of the real env
        return getattr(self._env, name)

    @property
    def unwrapped(self):
        return self

    def reset(self, rng):
        import jax.numpy as jnp

        require("brax", "the Brax PPO trainer")
        from brax.envs.base import State

        zero = jnp.zeros(())
        size = self._env.observation_size
        if isinstance(size, dict):
            obs = {k: jnp.zeros(shape) for k, shape in size.items()}
        else:
            obs = jnp.zeros((size,))
        return State(pipeline_state=None, obs=obs, reward=zero, done=zero, metrics={})

    def step(self, state, action):
        return state


def _factory(obs_size, action_size, preprocess_observations_fn, network, builder):
    # Brax calls network_factory(obs_shape, action_size, preprocess_observations_fn=...);
    # the obs shape arrives as a tuple (a dict of them for the privileged critic),
    # quadjax's builder always normalises.
    # Initialisers are jitted: one compile instead of one per op (2.5 s of a cold start).
    size = obs_size[0] if isinstance(obs_size, tuple) else obs_size
    nets = builder(size, action_size, network)
    return nets.replace(
        policy_network=_jit_init(nets.policy_network),
        value_network=_jit_init(nets.value_network),
    )


def _jit_init(net):
    return dataclasses.replace(net, init=jax.jit(net.init))
