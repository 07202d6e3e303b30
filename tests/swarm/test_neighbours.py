"""The grid's pairs are all pairs within the cutoff, as all-pairs finds them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.swarm import SwarmConfig, all_pairs, grid_pairs, interaction_force


def _pair_set(idx, valid):
    idx, valid = np.asarray(idx), np.asarray(valid)
    return {(i, int(j)) for i in range(idx.shape[0]) for j in idx[i][valid[i]]}


def test_all_pairs_lists_every_other_drone():
    idx, valid = all_pairs(4)
    assert _pair_set(idx, valid) == {(i, j) for i in range(4) for j in range(4) if i != j}


@pytest.mark.parametrize("n,box", [(40, 3.0), pytest.param(200, 6.0, marks=pytest.mark.slow)])
def test_grid_finds_every_pair_within_the_cutoff(n, box):
    pos = jax.random.uniform(jax.random.PRNGKey(n), (n, 3), minval=-box / 2, maxval=box / 2)
    idx, valid, overflow = grid_pairs(pos, 0.5, per_cell=16)
    assert not bool(overflow)
    d = np.linalg.norm(np.asarray(pos)[:, None] - np.asarray(pos)[None], axis=-1)
    near = {(i, j) for i in range(n) for j in range(n) if i != j and d[i, j] < 0.5}
    found = _pair_set(idx, valid)
    assert near <= found  # every close pair; the rest are beyond the cutoff
    assert all(d[i, j] < 2 * np.sqrt(3) * 0.5 for i, j in found)
    cfg = SwarmConfig(contact=True, downwash=True, cutoff=0.5)
    vel = jnp.zeros_like(pos)
    a = interaction_force(pos, vel, cfg, all_pairs(n))
    dense = interaction_force(pos, vel, cfg)  # every pair, without the index table
    np.testing.assert_allclose(np.asarray(dense), np.asarray(a), rtol=1e-5, atol=1e-6)
    b = interaction_force(pos, vel, cfg, (idx, valid))
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    # the compact neighbour list (each drone's nearest 12) gives the same forces
    idx, valid, overflow = grid_pairs(pos, 0.5, per_cell=16, keep=12)
    assert idx.shape == (n, 12) and not bool(overflow)
    c = interaction_force(pos, vel, cfg, (idx, valid))
    np.testing.assert_allclose(np.asarray(a), np.asarray(c), rtol=1e-5, atol=1e-6)


def test_a_crowded_cell_says_so():
    pos = jnp.zeros((10, 3)) + 0.01 * jnp.arange(10)[:, None]
    assert bool(grid_pairs(pos, 1.0, per_cell=4)[2])
    assert bool(grid_pairs(pos, 1.0, per_cell=16, keep=5)[2])  # 9 others within reach
    with pytest.raises(ValueError, match="span >= 3, per_cell >= 1 and keep >= 1"):
        grid_pairs(pos, 1.0, span=2)
