import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.controllers import mpc, reference_states
from quadjax.tasks.track import figure_eight, reference

P = qj.load_params("crazyflie_x")


def test_mpc_tracks_the_figure_eight_in_closed_loop():
    H, dt, steps = 20, 0.05, 60  # 1 s look-ahead, 3 s of flight
    ts = jnp.arange(steps + H + 1) * dt
    pos, vel, _ = jax.vmap(lambda t: reference(figure_eight(), t))(ts)
    x_ref = reference_states(pos, vel)
    x0 = x_ref[0].at[0:3].add(jnp.array([0.1, -0.1, 0.05]))
    res = mpc(x0, x_ref, P, H, dt, steps, iters=3)
    assert res.xs.shape == (steps + 1, 13) and np.all(np.isfinite(res.xs))
    err = jnp.linalg.norm(res.xs[:, 0:3] - pos[: steps + 1], axis=-1)
    assert float(jnp.sqrt(jnp.mean(err[20:] ** 2))) < 0.03  # after the first second
    assert float(res.us.max()) <= float(P.omega_max)


def test_mpc_bad_input():
    x = qj.hover_state(P)
    with pytest.raises(ValueError, match="x_ref: expected shape"):
        mpc(x, jnp.zeros((5, 13)), P, 10, 0.05, 20)
    with pytest.raises(ValueError, match="steps"):
        mpc(x, jnp.zeros((5, 13)), P, 10, 0.05, 0)
