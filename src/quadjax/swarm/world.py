"""The world step: ``N`` drones of one world advanced together, interactions included.

``step(x, u, params, dt, config)`` takes states ``(..., N, 13)`` (or ``13 + n`` with
motor dynamics), rotor speeds ``(..., N, n)`` and one :class:`~quadjax.params.QuadParams`
per drone or shared (any batch shape broadcasting with ``(..., N)``); the leading axes
are worlds. RK4 with the input held, the interaction forces recomputed from each stage's
positions and velocities, the quaternions renormalised, as :func:`quadjax.sim.step`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from quadjax.dynamics import dynamics
from quadjax.params import QuadParams
from quadjax.rotations import quat_rotate
from quadjax.sim import step as sim_step
from quadjax.swarm.interactions import SwarmConfig, interaction_force
from quadjax.swarm.neighbours import all_pairs, grid_pairs

__all__ = ["forces", "step"]


def forces(x, config: SwarmConfig):
    """Interaction force on each drone, ``(..., N, 3)``, world frame, N."""
    pos = x[..., 0:3]
    vel = quat_rotate(x[..., 3:7], x[..., 7:10])

    def one_world(pos, vel):
        if config.neighbours == "grid":
            idx, valid, _ = grid_pairs(pos, config.cutoff, config.per_cell)
        else:
            idx, valid = all_pairs(pos.shape[0])
        return interaction_force(pos, vel, config, (idx, valid))

    batch = pos.shape[:-2]
    flat = jax.vmap(one_world)(
        pos.reshape((-1,) + pos.shape[-2:]), vel.reshape((-1,) + pos.shape[-2:])
    )
    return flat.reshape(batch + pos.shape[-2:])


def step(x, u, params: QuadParams, dt, config: SwarmConfig | None = None):
    """Advance every drone of every world by ``dt``, s.

    Args:
        x: states ``(..., N, 13)`` or ``(..., N, 13 + n)``.
        u: rotor speeds ``(..., N, n)``, rad/s.
        params: vehicles broadcasting with ``(..., N)``.
        dt: step length, s.
        config: the interactions; None or none on: :func:`quadjax.sim.step` itself.

    Returns:
        The next states, shaped as ``x``.
    """
    x = jnp.asarray(x)
    if x.ndim < 2:
        raise ValueError(f"x: expected states (..., N, 13), got shape {x.shape}")
    if config is None or not config.active:
        return sim_step(x, u, params, dt)

    def f(s):
        return dynamics(s, u, params, ext_force=forces(s, config))

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    out = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    q = out[..., 3:7]
    q = q * jax.lax.rsqrt(jnp.sum(q * q, axis=-1, keepdims=True))
    return out.at[..., 3:7].set(q)
