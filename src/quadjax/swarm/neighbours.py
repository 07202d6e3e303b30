"""Which pairs of drones in one world can interact: all pairs, or a sort-based grid.

Both return a candidate table ``(idx, valid)`` of shape ``(N, K)``: row ``i`` lists
drones ``idx[i, k]`` that may be within the cutoff of drone ``i`` where ``valid[i, k]``
(never ``i`` itself). Pair terms are then evaluated on ``(N, K)`` rows: ``K = N - 1`` for
all pairs (cost ``O(N^2)``), ``K = 27 * per_cell`` for the grid (cost ``O(N)`` at a
bounded density).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["all_pairs", "grid_pairs"]


def all_pairs(n: int):
    """Every other drone for every drone: ``(idx (n, n - 1), valid (n, n - 1))``."""
    j = jnp.arange(n - 1)[None, :]
    i = jnp.arange(n)[:, None]
    idx = j + (j >= i)  # skip i itself
    return idx, jnp.ones((n, n - 1), bool)


def _cells(pos, cell: float):
    return jnp.floor(pos / cell).astype(jnp.int32)


def _key(c, span: int):
    """One integer per cell (the grid wraps at ``span`` cells per axis: a hash, checked)."""
    c = jnp.mod(c, span)
    return (c[..., 0] * span + c[..., 1]) * span + c[..., 2]


def grid_pairs(pos, cell: float, per_cell: int = 8, span: int = 1024, keep: int | None = None):
    """Candidate pairs from a uniform grid of cell size ``cell`` (>= the cutoff).

    The drones are sorted by cell; each looks in its own and the 26 neighbouring cells
    and takes up to ``per_cell`` drones from each. Cells are hashed modulo ``span`` per
    axis, so drones ``span`` cells apart may share a bucket: they become candidates, and
    the pair terms, which look at the true distance, give them nothing. With ``keep``,
    only each drone's ``keep`` nearest candidates within ``cell`` stay (a neighbour
    list the pair terms then evaluate, several times per step at little cost).

    Args:
        pos: positions ``(N, 3)``, m.
        cell: cell size, m: at least the largest interaction distance.
        per_cell: most drones taken from one cell.
        span: cells per axis before the hash wraps (at least 3, so the 27 cells
            around a drone are 27 buckets).
        keep: most neighbours per drone (None: every candidate).

    Returns:
        ``(idx (N, K), valid, overflow)`` with ``K = 27 per_cell`` or ``keep``:
        ``overflow`` is True when a cell held more than ``per_cell`` drones, or a drone
        had more than ``keep`` within ``cell`` (some pairs were then left out).
    """
    if span < 3 or per_cell < 1 or (keep is not None and keep < 1):
        raise ValueError(
            f"grid_pairs: span >= 3, per_cell >= 1 and keep >= 1, got {span}, {per_cell}, {keep}"
        )
    n = pos.shape[0]
    key = _key(_cells(pos, cell), span)
    order = jnp.argsort(key)
    sorted_key = key[order]
    offsets = jnp.stack(jnp.meshgrid(*(jnp.arange(-1, 2),) * 3, indexing="ij"), axis=-1).reshape(
        27, 3
    )
    neighbour_key = _key(_cells(pos, cell)[:, None, :] + offsets[None], span)  # (N, 27)
    start = jnp.searchsorted(sorted_key, neighbour_key, side="left")
    stop = jnp.searchsorted(sorted_key, neighbour_key, side="right")
    slot = start[..., None] + jnp.arange(per_cell)  # (N, 27, per_cell)
    inside = slot < stop[..., None]
    idx = order[jnp.clip(slot, 0, n - 1)].reshape(n, -1)
    valid = inside.reshape(n, -1) & (idx != jnp.arange(n)[:, None])
    overflow = jnp.any(stop - start > per_cell)
    if keep is None or keep >= idx.shape[1]:
        return idx, valid, overflow
    d2 = jnp.sum((pos[idx] - pos[:, None, :]) ** 2, axis=-1)
    d2 = jnp.where(valid & (d2 < cell * cell), d2, jnp.inf)
    near, pick = jax.lax.top_k(-d2, keep)
    overflow = overflow | jnp.any(jnp.sum(jnp.isfinite(d2), axis=1) > keep)
    return jnp.take_along_axis(idx, pick, axis=1), jnp.isfinite(near), overflow
