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
from quadjax.swarm.neighbours import grid_pairs

__all__ = ["forces", "neighbour_lists", "step"]


def neighbour_lists(x, config: SwarmConfig):
    """Each world's candidate pairs ``(idx, valid)``, ``(..., N, K)``, from states ``x``.

    None for all pairs (evaluated densely); with the grid, its neighbour list (cell:
    cutoff plus skin; the nearest ``max_neighbours`` of each drone).
    """
    if config.neighbours != "grid":
        return None
    pos = x[..., 0:3]
    n = pos.shape[-2]
    batch = pos.shape[:-2]

    def one_world(p):
        idx, valid, _ = grid_pairs(
            p, config.cutoff + config.skin, config.per_cell, keep=config.max_neighbours
        )
        return idx, valid

    idx, valid = jax.vmap(one_world)(pos.reshape((-1, n, 3)))
    return idx.reshape(batch + idx.shape[1:]), valid.reshape(batch + idx.shape[1:])


def forces(x, config: SwarmConfig, pairs=None):
    """Interaction force on each drone, ``(..., N, 3)``, world frame, N.

    ``pairs``: :func:`neighbour_lists` of these or nearby states (default: found now).
    """
    if pairs is None:
        pairs = neighbour_lists(x, config)
    pos = x[..., 0:3]
    vel = quat_rotate(x[..., 3:7], x[..., 7:10])
    world = pos.shape[-2:]
    flat_pos, flat_vel = pos.reshape((-1,) + world), vel.reshape((-1,) + world)
    if pairs is None:
        flat = jax.vmap(lambda p, v: interaction_force(p, v, config))(flat_pos, flat_vel)
    else:
        k = pairs[0].shape[-1]
        flat = jax.vmap(lambda p, v, i, ok: interaction_force(p, v, config, (i, ok)))(
            flat_pos,
            flat_vel,
            pairs[0].reshape((-1, world[0], k)),
            pairs[1].reshape((-1, world[0], k)),
        )
    return flat.reshape(pos.shape)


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

    pairs = neighbour_lists(x, config)  # once per step: the stages move little

    def f(s):
        return dynamics(s, u, params, ext_force=forces(s, config, pairs))

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    out = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    q = out[..., 3:7]
    q = q * jax.lax.rsqrt(jnp.sum(q * q, axis=-1, keepdims=True))
    return out.at[..., 3:7].set(q)
