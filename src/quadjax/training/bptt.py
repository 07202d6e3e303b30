"""Backpropagation through time: a deterministic policy trained on the simulator's gradient.

The ``apg.method: bptt`` recipe of :mod:`quadjax.training.apg`. One update, for
``num_envs`` drones from where the last window left them:

1. Fly ``horizon`` control steps with the deterministic policy ``tanh(mlp(obs))`` and
   descend the window's mean discounted cost ``sum_k gamma^k c_k`` (:func:`step_cost`),
   differentiated exactly through the dynamics, the observations and the policy. There
   is no termination inside a window, so no crash cuts the gradient: a drone that
   leaves the box keeps flying, and paying, until the window ends.
2. Between windows, a drone whose position error exceeds the task's ``max_pos_error``,
   whose state is not finite, or that has flown ``redraw_steps`` control steps, takes a
   fresh start from the task's own start distribution. Short lives keep the hard starts
   (the recoveries) in most windows.
3. The observation statistics (the policy normalises its input, as Brax PPO's does) are
   updated from the window.

The whole chunk of updates between two checkpoints is one ``lax.scan`` under one
``jit``. Evaluation flies the task's own env (its sub-steps, its termination, its
success rule); training may integrate with fewer physics sub-steps
(``apg.train_substeps``).

The cost is smooth and bounded in its gradient: squared position error plus an L1 term
``sqrt(|e|^2 + eps^2)`` (its constant pull removes the last centimetres of offset that
a squared error alone leaves), squared velocity error and body rates, the tilt
``1 - R_zz``, and the squared action and action change. Sources of the recipe: "Learning
Quadrotor Control From Visual Features Using Differentiable Simulation" (Heeg, Song and
Scaramuzza, ICRA 2025) and crazyflow's experiments (short windows of small deterministic
policies at high learning rates).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from quadjax.dynamics import QUAT, RATE, VEL
from quadjax.envs.autoreset import auto_reset, where_rows
from quadjax.optional import require
from quadjax.rotations import quat_to_rotmat

__all__ = ["BPTTFunctions", "step_cost"]

LAST_LAYER_SCALE = 0.01
"""Factor on the policy's initial output-layer weights: the untrained policy hovers."""
STARTS_KEY = 1
"""Folded into a chunk's key for its fresh starts."""
STD_EPS = 1e-4
"""Floor under the observation normaliser's variance (its std is at least 0.01): a
feature that barely varies is not blown up."""
L1_EPS = 0.01
"""Smoothing length of the L1 position term, m: its gradient is ``e / sqrt(|e|^2 + eps^2)``."""


def step_cost(x, action, prev_action, pos_ref, vel_ref, w) -> jax.Array:
    """Cost of one control step of one drone (the quantity BPTT descends).

    Args:
        x: the drone state after the step (13+,; body-frame velocity at ``x[7:10]``).
        action: the action just flown.
        prev_action: the action flown before it.
        pos_ref: the task's reference position (world frame, m).
        vel_ref: the task's reference velocity (world frame, m/s).
        w: the weights (:class:`~quadjax.training.config.BPTTCost`).
    """
    R = quat_to_rotmat(x[QUAT])
    e = x[0:3] - pos_ref
    e2 = jnp.sum(e**2)
    v_err = R @ x[VEL] - vel_ref
    return (
        w.pos * e2
        + w.pos_l1 * jnp.sqrt(e2 + L1_EPS**2)
        + w.vel * jnp.sum(v_err**2)
        + w.rate * jnp.sum(x[RATE] ** 2)
        + w.tilt * (1.0 - R[2, 2])
        + w.action * jnp.sum(action**2)
        + w.action_rate * jnp.sum((action - prev_action) ** 2)
    )


class _State(NamedTuple):
    norm: Any
    policy: Any
    value: Any
    """Untrained (BPTT has no critic); kept so the checkpoint has Brax PPO's layout."""
    opt: Any
    obs: jax.Array
    env: Any
    key: jax.Array


def learning_rate(a, lr: float, updates: int):
    """``lr`` under the ``apg.lr_schedule`` of section ``a`` over ``updates`` updates."""
    if a.lr_schedule == "cosine":
        return optax.cosine_decay_schedule(lr, updates)
    if a.lr_schedule == "linear":
        return optax.linear_schedule(lr, 0.0, updates)
    return lr


class BPTTFunctions:
    """The pure functions of one BPTT run (env, networks and settings bound).

    Args:
        env: the env trained on (maybe with fewer sub-steps than the evaluated one).
        nets: Brax PPO networks (the policy's mean is flown, through ``tanh``).
        a: the config's ``apg`` section.
        updates: updates over the whole run (the learning-rate schedule's length).
        updates_per_chunk: updates per compiled call (between checkpoints).
    """

    def __init__(self, env, nets, a, updates: int, updates_per_chunk: int):
        self.env, self.nets, self.a = env, nets, a
        self.updates_per_chunk = updates_per_chunk
        self.tx = optax.chain(
            optax.zero_nans(),
            optax.clip_by_global_norm(a.max_grad_norm),
            optax.adam(learning_rate(a, a.learning_rate, updates)),
        )

    def start(self, key, restore=None) -> _State:
        """First state: fresh networks (or ``restore``'s), a batch of starts."""
        k_nets, k_env, key = jax.random.split(key, 3)
        norm, policy, value = jax.jit(self._networks)(k_nets) if restore is None else restore
        obs, env_state = jax.tree_util.tree_map(lambda x: x[0], self._draw(k_env))
        return _State(norm, policy, value, jax.jit(self.tx.init)(policy), obs, env_state, key)

    def _networks(self, key):
        require("brax", "the BPTT trainer")
        from brax.training.acme import running_statistics, specs

        k_pol, k_val = jax.random.split(key)
        policy = _scale_last_layer(self.nets.policy_network.init(k_pol), LAST_LAYER_SCALE)
        norm = running_statistics.init_state(
            specs.Array((self.env.observation_size,), jnp.float32), std_eps=STD_EPS
        )
        return norm, policy, self.nets.value_network.init(k_val)

    @functools.cached_property
    def _draw(self):
        """Compiled: fresh starts ``(obs, states)`` for every update of a chunk.

        Shaped ``(updates_per_chunk, num_envs, ...)``; the only compiled env reset of a run.
        """
        shape = (self.updates_per_chunk, self.a.num_envs)

        def draw(key):
            keys = jax.random.split(key, math.prod(shape)).reshape(shape + (-1,))
            return jax.vmap(jax.vmap(self.fresh_start))(keys)

        return jax.jit(draw)

    def fresh_start(self, key):
        """One drone's fresh start ``(obs, state)``; with ``random_phase`` at a random step."""
        k_reset, k_phase = jax.random.split(key)
        obs, s = self.env.reset(k_reset)
        if not self.a.random_phase:
            return obs, s
        env = self.env
        k = jax.random.randint(k_phase, (), 0, self.a.redraw_steps).astype(s.t.dtype)
        p0, v0, _ = env.reference(s, s.t)
        p1, v1, _ = env.reference(s, s.t + k)
        R = quat_to_rotmat(s.x[QUAT])
        x = s.x.at[0:3].add(p1 - p0).at[VEL].add(R.T @ (v1 - v0))
        s = s._replace(x=x, t=s.t + k)
        return env.task.observation(s, env.config), s

    def chunk_inputs(self, st: _State):
        """The fresh starts the next chunk draws from (one per drone and update)."""
        return (self._draw(jax.random.fold_in(st.key, STARTS_KEY)),)

    def act(self, norm, policy, obs):
        """The deterministic action: ``tanh`` of the policy's mean."""
        logits = self.nets.policy_network.apply(norm, policy, obs)
        return jnp.tanh(logits[..., : self.env.action_size])

    def window_loss(self, policy, st: _State, key):
        """Mean discounted cost of one window; aux: (observations, last obs, last states).

        A drone that flies far out (:func:`_far_out`) is frozen where it was, without a
        gradient, and keeps paying that state's cost: no non-finite value can arise
        downstream, and leaving is never cheaper than staying.
        """
        a, env, n = self.a, self.env, self.a.num_envs
        sg = jax.lax.stop_gradient

        def body(carry, k):
            obs, s, out_before, disc = carry
            act = self.act(st.norm, policy, obs)
            out = jax.vmap(env.step)(jax.random.split(k, n), s, act)
            pos_ref, vel_ref, _ = jax.vmap(env.reference)(out.state, out.state.t)
            out_now = out_before | _far_out(out.state.x, pos_ref, env.config.max_pos_error)
            new, obs_new = where_rows(out_now, sg((s, obs)), (out.state, out.obs))
            cost = jax.vmap(step_cost, in_axes=(0, 0, 0, 0, 0, None))(
                new.x, act, s.plant.last_action, pos_ref, vel_ref, a.cost
            )
            cost = jnp.where(out_now, sg(cost), cost)
            return (obs_new, new, out_now, disc * a.discounting), (disc * cost, obs)

        start = (st.obs, st.env, jnp.zeros(n, bool), jnp.float32(1.0))
        (obs, s, _, _), (costs, seen) = jax.lax.scan(body, start, jax.random.split(key, a.horizon))
        return jnp.mean(costs), (seen, obs, s)

    def update(self, st: _State, fresh):
        """One window: gradient step, redraws (from ``fresh``), observation statistics."""
        require("brax", "the BPTT trainer")
        from brax.training.acme import running_statistics

        key, k_win = jax.random.split(st.key)
        (loss, (seen, obs, s)), grad = jax.value_and_grad(self.window_loss, has_aux=True)(
            st.policy, st, k_win
        )
        updates, opt = self.tx.update(grad, st.opt, st.policy)
        policy = optax.apply_updates(st.policy, updates)
        obs, s = jax.lax.stop_gradient((obs, s))
        pos_ref = jax.vmap(self.env.reference)(s, s.t)[0]
        far = jnp.max(jnp.abs(s.x[:, 0:3] - pos_ref), axis=1) > self.env.config.max_pos_error
        broken = ~jnp.all(jnp.isfinite(s.x), axis=1)
        redraw = far | broken | (s.t >= self.a.redraw_steps)
        # (with random_phase a start at step k lives redraw_steps - k steps)
        obs, s = auto_reset(redraw, (obs, s), fresh)
        seen = jax.lax.stop_gradient(seen).reshape(-1, obs.shape[-1])
        norm = running_statistics.update(st.norm, seen)
        metrics = {
            "training/loss": loss,
            "training/grad_norm": optax.tree.norm(grad),
            "training/left_box_rate": jnp.mean(far | broken),
        }
        return _State(norm, policy, st.value, opt, obs, s, key), metrics

    def chunk(self, st: _State, starts):
        """``updates_per_chunk`` updates in one ``lax.scan``; metrics averaged."""
        st, metrics = jax.lax.scan(self.update, st, starts)
        return st, jax.tree_util.tree_map(jnp.mean, metrics)

    @staticmethod
    def params(st: _State):
        """What a checkpoint stores: ``(normaliser, policy, value)``, Brax PPO's layout."""
        return st.norm, st.policy, st.value


FAR_OUT_FACTOR = 4.0
"""A drone this many ``max_pos_error`` from its reference is frozen in its window."""
FAR_OUT_RATE = 100.0
"""A drone spinning faster than this (rad/s, any axis) is frozen in its window."""


def _far_out(x, pos_ref, max_pos_error: float):
    """Per drone: flown far beyond the task's box, spinning out, or not finite."""
    far = jnp.max(jnp.abs(x[:, 0:3] - pos_ref), axis=1) > FAR_OUT_FACTOR * max_pos_error
    spin = jnp.max(jnp.abs(x[:, RATE]), axis=1) > FAR_OUT_RATE
    return far | spin | ~jnp.all(jnp.isfinite(x), axis=1)


def _scale_last_layer(policy, scale: float):
    """The policy's parameters with its output layer's kernel times ``scale``."""
    layers = policy["params"]
    last = sorted(layers, key=lambda name: int(name.rsplit("_", 1)[-1]))[-1]
    out = dict(layers)
    out[last] = {**layers[last], "kernel": layers[last]["kernel"] * scale}
    return {**policy, "params": out}
