"""Analytic policy gradients: policies trained through the quadjax simulator's gradient.

``train_apg(cfg, run_dir)`` trains a policy by backpropagating short windows of flight
through the differentiable environment, by one of two methods (``apg.method``):

- ``bptt``: a deterministic policy descends a smooth cost, no critic
  (:mod:`quadjax.training.bptt`); the shipped ``hover_apg`` recipe.
- ``shac``: a stochastic policy ascends the window's reward, bootstrapped at the window's
  end by a learnt value function (SHAC, Xu et al. 2022, "Accelerated Policy Learning
  with Parallel Differentiable Simulation"), described below.

Brax's own ``apg.train`` (truncated windows, no value function, the env's reward) was
tried first; it stalls on hover (docs/training.md).

On the CPU both compile their training program without XLA's newer CPU fusion emitters
(:data:`CPU_GRADIENT_OPTIONS`): the reverse pass through the RK4 step then runs and
compiles several times faster (``benchmarks/bench_gradient_emitters.py``; figures in
docs/benchmarks.md).

One SHAC iteration, for ``num_envs`` drones from where the last window left them:

1. Actor: roll ``horizon`` control steps with the stochastic policy (reparameterised
   tanh-Gaussian, so the noise has a gradient), and ascend the window's discounted
   return ``sum_t gamma^k r_t + gamma^k' V_target(s_end)`` (``k`` counts steps since
   the drone's episode began inside the window). Gradients flow through the dynamics,
   the rewards and the observations; they are cut where an episode ends (a terminated
   drone's later steps and the value at a crash are 0; a truncated one bootstraps with
   the value of its last observation) and at the window's start.
   Drones whose episode ended take a fresh start drawn at the start of the iteration
   (one batched reset per window, not one per step). Non-finite gradient entries are
   zeroed and the gradient norm clipped (``max_grad_norm``).
2. Critic: regress the value on TD(lambda) targets of the window (computed with the
   target critic), ``critic_epochs`` passes over ``critic_minibatches`` minibatches;
   the target critic follows by Polyak averaging (``target_critic_alpha``).
3. Observation statistics are updated from the window (the policy normalises its input).

Checkpoints use Brax PPO's network layout (the config's ``network`` section, the same
``policy.msgpack``), so :func:`~quadjax.training.load_policy`, ``quadjax-evaluate`` and
the report treat an APG run as a Brax one; the flown action is the mean ``tanh(loc)``.
"""

from __future__ import annotations

import copy
import math
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from quadjax.envs.autoreset import auto_reset
from quadjax.optional import require
from quadjax.training.bptt import BPTTFunctions, learning_rate
from quadjax.training.checkpoint import read_file, write_checkpoint
from quadjax.training.compilation import compile_cache
from quadjax.training.config import make_env
from quadjax.training.run import DivergedError, finish_run, last_good, start_run

__all__ = ["CPU_GRADIENT_OPTIONS", "compile_training", "gradient_notes", "train_apg"]

CPU_GRADIENT_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
"""XLA options the training programs are compiled with on the CPU (not set globally)."""


def compile_training(fn, *example, donate: bool = True):
    """``jax.jit(fn)`` compiled for ``example`` arguments, the first one donated.

    On the CPU with :data:`CPU_GRADIENT_OPTIONS`.
    """
    jitted = jax.jit(fn, donate_argnums=0 if donate else ())
    options = CPU_GRADIENT_OPTIONS if jax.default_backend() == "cpu" else None
    return jitted.lower(*example).compile(compiler_options=options)


class _State(NamedTuple):
    """Everything one iteration reads and writes (a pytree)."""

    norm: Any
    policy: Any
    value: Any
    target_value: Any
    actor_opt: Any
    critic_opt: Any
    obs: jax.Array
    env: Any
    key: jax.Array


class _Window(NamedTuple):
    """What the critic learns from: per step (time first) of one window."""

    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    next_value: jax.Array
    """Target-critic value after the step: 0 at a crash, V(final obs) at a time limit."""


def train_apg(cfg, run_dir, resume: bool = False, show_progress: bool = True) -> dict[str, Any]:
    """Train with analytic policy gradients; returns a summary (steps, wall time, metrics).

    Args:
        cfg: a training config with ``trainer: apg`` (a mapping or a loaded config).
        run_dir: the run folder; must be new or empty unless ``resume``.
        resume: continue the run's newest checkpoint (weights and observation statistics;
            the optimisers restart).
        show_progress: draw the progress bar.
    """
    from quadjax.training.policy import brax_from_bytes, brax_networks, brax_to_bytes

    run = start_run(cfg, run_dir, resume, "apg")
    cfg, a = run.cfg, run.cfg.apg
    env = make_env(cfg)
    meta = run.meta_for(env.observation_size, env.action_size, env.params)
    nets = brax_networks(env.observation_size, env.action_size, meta["network"])
    plan = _plan(a)
    updates = plan.chunks * plan.iterations_per_chunk
    done = 0
    restore = None
    if run.ckpt is not None:
        restore = brax_from_bytes(run.meta, read_file(run.ckpt, "policy.msgpack"), str(run.ckpt))
        done = run.meta["step"]
    if plan.total - done <= 0:
        out = {"steps": done, "wall_s": 0.0, "message": "budget already trained"}
        return {**out, **finish_run(run, None, fresh=False)}
    logger = run.logger(plan.total, done, show_progress)
    notes = gradient_notes(env.config.plant, env.params)
    try:
        if show_progress:
            print("apg: the gradient, part by part:", flush=True)
            for part, note in notes.items():
                print(f"  {part}: {note}", flush=True)
        with compile_cache():
            run.clock.setup()
            if a.method == "bptt":
                fns = BPTTFunctions(
                    _training_env(env, a), nets, a, updates, plan.iterations_per_chunk
                )
            else:
                fns = _Functions(env, nets, a, plan)
            state = fns.start(jax.random.PRNGKey(cfg.seed + done), restore)
            run.clock.training()
            chunk = compile_training(fns.chunk, state, *fns.chunk_inputs(state))
            while done < plan.total:
                t_chunk = time.time()
                state, metrics = chunk(state, *fns.chunk_inputs(state))
                metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
                sps = plan.steps_per_chunk / max(1e-9, time.time() - t_chunk)
                done += plan.steps_per_chunk
                bad = sorted(k for k, v in metrics.items() if not np.isfinite(v))
                if bad:
                    raise DivergedError(
                        f"apg: training diverged in the updates ending at step {done}: "
                        f"non-finite {', '.join(bad)}; {last_good(run.run_dir)}"
                    )
                files = {"policy.msgpack": brax_to_bytes(fns.params(state))}
                write_checkpoint(run.run_dir, done, files, {**meta, "wall_s": run.elapsed()})
                logger.log(done, {**metrics, "training/sps": sps, "wall_clock_s": run.elapsed()})
    finally:
        logger.close()
    extra = {**finish_run(run, None), "gradient": notes}
    return logger.summary("apg", cfg.task, run.t_start, extra)


def gradient_notes(plant, params) -> dict[str, str]:
    """What the window gradient passes through, part by part of the loop, and where it stops.

    One entry per part the env has (``plant``: its
    :class:`~quadjax.plant.config.PlantConfig`, ``params``: its vehicle): ``"exact"``
    where the simulator's gradient is the derivative of what it computes, else what the
    gradient does not see. The trainers print it at the start and write it into
    ``train_summary.json`` (``gradient``); ``tests/training/test_apg.py`` measures the
    claims over three control periods against finite differences.
    """
    from quadjax.plant.actuators import battery_of

    out = {
        "dynamics": "exact (RK4 through the seed model and the terms the vehicle has)",
        "limits": "zero where an action, torque or rotor speed is clipped at its limit "
        "(the derivative of the clip)",
        "crashes": "events without a gradient: BPTT does not terminate inside a window, "
        "SHAC cuts the return there",
    }
    if plant.action_mode in ("ctbr", "attitude", "velocity"):
        out["onboard loops"] = (
            "exact through the PIDs; zero through an integral while it is held at its clamp"
        )
    act = plant.actuator
    if act is not None and act.latency[1] > 0:
        out["latency"] = (
            "exact with respect to the actions in the queue; the episode's latency is a "
            "draw, and where it switches between sub-steps is not differentiated"
        )
    if act is not None and act.action_history > 0:
        out["action history"] = "exact (observed actions are the policy's own outputs)"
    if act is not None and act.motor_noise[1] > 0:
        out["motor noise"] = "exact (additive, drawn independently of the policy)"
    if params.motor_dynamics:
        out["motor lag"] = "exact (a first-order filter of the rotor speeds)"
    if plant.powertrain is not None:
        out["powertrain"] = "exact through the thrust curve"
        if battery_of(plant) is not None:
            out["battery"] = (
                "the loaded voltage is solved by bisection and carries no gradient: the "
                "rotors' battery-limited speed does not respond to the command (exact "
                "where the battery does not limit them); the discharge is exact"
            )
    if plant.wind is not None and plant.wind.active:
        out["wind"] = (
            "exact with respect to the drone's state (the drag of the air speed); the "
            "wind itself is a draw"
        )
    if plant.disturbance is not None and plant.disturbance.active:
        out["pushes"] = "exact with respect to the state; when and how hard is a draw"
    if plant.sensors is not None:
        out["sensors"] = (
            "exact through the readings and the estimator; a delayed frame is a stored "
            "past reading (exact), a dropped one repeats the last (exact), noise is a draw"
        )
    return out


def _training_env(env, a):
    """The env trained on: ``env`` with ``apg.train_substeps`` physics sub-steps if set."""
    if a.train_substeps is None or a.train_substeps == env.config.plant.substeps:
        return env
    out = copy.copy(env)
    out.config = env.config.replace(substeps=a.train_substeps)
    return out


class _Plan(NamedTuple):
    iterations_per_chunk: int
    chunks: int
    steps_per_iteration: int

    @property
    def steps_per_chunk(self) -> int:
        return self.iterations_per_chunk * self.steps_per_iteration

    @property
    def total(self) -> int:
        return self.chunks * self.steps_per_chunk


def _plan(a) -> _Plan:
    """Iterations per checkpoint: the budget rounded up to whole, equal chunks."""
    per_iteration = a.num_envs * a.horizon
    iterations = math.ceil(a.num_timesteps / per_iteration)
    per_chunk = math.ceil(iterations / a.num_checkpoints)
    return _Plan(per_chunk, a.num_checkpoints, per_iteration)


class _Functions:
    """The pure functions of one run (env, networks and settings bound)."""

    def __init__(self, env, nets, a, plan: _Plan):
        self.env, self.nets, self.a, self.plan = env, nets, a, plan
        self.dist = nets.parametric_action_distribution
        total = plan.chunks * plan.iterations_per_chunk

        def optimizer(lr):
            rate = learning_rate(a, lr, total)
            return optax.chain(
                optax.zero_nans(),
                optax.clip_by_global_norm(a.max_grad_norm),
                optax.adam(rate, b1=0.7, b2=0.95),
            )

        self.actor_tx = optimizer(a.learning_rate)
        self.critic_tx = optimizer(a.critic_learning_rate)

    # -- set-up ------------------------------------------------------------------------
    def init(self, key, restore=None) -> _State:
        require("brax", "the APG trainer")
        from brax.training.acme import running_statistics, specs

        k_pol, k_val, k_env, key = jax.random.split(key, 4)
        policy = self.nets.policy_network.init(k_pol)
        value = self.nets.value_network.init(k_val)
        norm = running_statistics.init_state(
            specs.Array((self.env.observation_size,), jnp.float32)
        )
        if restore is not None:
            norm, policy, value = restore
        obs, env_state = self.reset_all(k_env)
        return _State(
            norm=norm,
            policy=policy,
            value=value,
            target_value=jax.tree_util.tree_map(jnp.array, value),  # (not aliased: donated)
            actor_opt=self.actor_tx.init(policy),
            critic_opt=self.critic_tx.init(value),
            obs=obs,
            env=env_state,
            key=key,
        )

    def reset_all(self, key):
        return jax.vmap(self.env.reset)(jax.random.split(key, self.a.num_envs))

    def start(self, key, restore=None) -> _State:
        """:meth:`init`, compiled."""
        return jax.jit(self.init)(key, restore)

    def chunk_inputs(self, st: _State):
        """What :meth:`chunk` takes besides the state: nothing (it draws its own starts)."""
        del st
        return ()

    @staticmethod
    def params(st: _State):
        """What a checkpoint stores: ``(normaliser, policy, value)``."""
        return st.norm, st.policy, st.value

    # -- one window ----------------------------------------------------------------------
    def rollout(self, policy, st: _State, key, fresh):
        """Fly one window; returns (loss, (window data, next obs, next env states)).

        The loss is minus the window's mean discounted return per step, bootstrapped by
        the target critic; values are computed after the flight in two batched calls.
        """
        a, gamma = self.a, self.a.discounting

        def step(carry, k):
            obs, env_state = carry
            k_act, k_env = jax.random.split(k)
            logits = self.nets.policy_network.apply(st.norm, policy, obs)
            raw = self.dist.sample_no_postprocessing(logits, k_act)
            out = jax.vmap(self.env.step)(
                jax.random.split(k_env, a.num_envs), env_state, self.dist.postprocess(raw)
            )
            ended = out.terminated | out.truncated
            nxt = auto_reset(ended, (out.obs, out.state), fresh)
            per_step = (
                jax.lax.stop_gradient(obs),
                out.reward * a.reward_scaling,
                out.terminated,
                ended,
                out.final_obs,  # the next observation of the same episode
            )
            return nxt, per_step

        (obs_end, env_end), (obs, reward, terminated, ended, final_obs) = jax.lax.scan(
            step, (st.obs, st.env), jax.random.split(key, a.horizon)
        )

        def value_of(o):
            return self.nets.value_network.apply(st.norm, st.target_value, o)

        v_next = jnp.where(terminated, 0.0, value_of(final_obs))  # (horizon, num_envs)
        # gamma^k, k = steps since the drone's episode began in this window (no gradient).
        disc_end, disc = jax.lax.scan(
            lambda d, e: (jnp.where(e, 1.0, d * gamma), d), jnp.ones(a.num_envs), ended
        )
        # A step that ends its episode adds its bootstrap (0 after a crash); the window's
        # last step bootstraps every drone whose episode goes on.
        ret = jnp.sum(disc * (reward + gamma * jnp.where(ended, v_next, 0.0)), axis=0)
        ret = ret + jnp.where(ended[-1], 0.0, disc_end * value_of(obs_end))
        loss = -jnp.mean(ret) / a.horizon
        window = _Window(
            obs=obs,
            reward=jax.lax.stop_gradient(reward),
            done=ended,
            next_value=jax.lax.stop_gradient(v_next),
        )
        return loss, (window, jax.lax.stop_gradient(obs_end), jax.lax.stop_gradient(env_end))

    # -- the critic ------------------------------------------------------------------------
    def td_lambda(self, w: _Window):
        """TD(lambda) value targets of a window, last step first (time-major)."""
        gamma, lam = self.a.discounting, self.a.gae_lambda

        def back(nxt, x):
            r, done, v_next = x
            target = r + gamma * jnp.where(done, v_next, (1 - lam) * v_next + lam * nxt)
            return target, target

        last = w.reward[-1] + gamma * w.next_value[-1]
        _, targets = jax.lax.scan(
            back, last, (w.reward[:-1], w.done[:-1], w.next_value[:-1]), reverse=True
        )
        return jnp.concatenate([targets, last[None]])

    def critic_update(self, st: _State, w: _Window, key):
        a = self.a
        obs = w.obs.reshape(-1, w.obs.shape[-1])
        targets = self.td_lambda(w).reshape(-1)
        n = obs.shape[0]

        def loss(value, idx):
            v = self.nets.value_network.apply(st.norm, value, obs[idx])
            return jnp.mean((v - targets[idx]) ** 2)

        def epoch(carry, k):
            value, opt = carry
            batches = jax.random.permutation(k, n).reshape(a.critic_minibatches, -1)

            def minibatch(carry, idx):
                value, opt = carry
                lv, g = jax.value_and_grad(loss)(value, idx)
                updates, opt = self.critic_tx.update(g, opt, value)
                return (optax.apply_updates(value, updates), opt), lv

            (value, opt), lv = jax.lax.scan(minibatch, (value, opt), batches)
            return (value, opt), lv

        (value, opt), lv = jax.lax.scan(
            epoch, (st.value, st.critic_opt), jax.random.split(key, a.critic_epochs)
        )
        alpha = a.target_critic_alpha
        target = jax.tree_util.tree_map(
            lambda t, v: alpha * t + (1 - alpha) * v, st.target_value, value
        )
        return value, opt, target, lv[-1].mean(), jnp.mean(targets)

    # -- one iteration, one chunk ----------------------------------------------------------
    def iteration(self, st: _State, _):
        require("brax", "the APG trainer")
        from brax.training.acme import running_statistics

        key, k_fresh, k_roll, k_critic = jax.random.split(st.key, 4)
        fresh = self.reset_all(k_fresh)
        (loss, (window, obs, env_state)), grad = jax.value_and_grad(self.rollout, has_aux=True)(
            st.policy, st, k_roll, fresh
        )
        grad_norm = _global_norm(grad)
        updates, actor_opt = self.actor_tx.update(grad, st.actor_opt, st.policy)
        policy = optax.apply_updates(st.policy, updates)
        st = st._replace(policy=policy, actor_opt=actor_opt, obs=obs, env=env_state, key=key)
        value, critic_opt, target, v_loss, v_mean = self.critic_update(st, window, k_critic)
        norm = running_statistics.update(
            st.norm, window.obs.reshape(-1, window.obs.shape[-1]), until_count=None
        )
        st = st._replace(value=value, critic_opt=critic_opt, target_value=target, norm=norm)
        metrics = {
            "training/actor_loss": loss,
            "training/grad_norm": grad_norm,
            "training/v_loss": v_loss,
            "training/value_mean": v_mean,
            "training/reward_mean": jnp.mean(window.reward),
            "training/episode_end_rate": jnp.mean(window.done),
        }
        return st, metrics

    def chunk(self, st: _State):
        st, metrics = jax.lax.scan(self.iteration, st, None, length=self.plan.iterations_per_chunk)
        return st, jax.tree_util.tree_map(jnp.mean, metrics)


def _global_norm(tree):
    leaves = jax.tree_util.tree_leaves(tree)
    return jnp.sqrt(sum(jnp.sum(jnp.where(jnp.isfinite(x), x, 0.0) ** 2) for x in leaves))
