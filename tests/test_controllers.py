import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.controllers import geometric_control
from quadjax.demo import fly, random_states


@pytest.mark.parametrize("name", ["crazyflie_x", "quad450_x", "firefly_hex"])
def test_geometric_controller_recovers_to_hover(name):
    p = qj.load_params(name)
    x0 = random_states(jax.random.PRNGKey(1), p, 16)
    traj = jax.jit(fly, static_argnums=(2,))(x0, p, 4.0)
    err = jnp.linalg.norm(traj[-1, :, 0:3], axis=-1)
    assert np.all(np.isfinite(traj))
    assert float(err.max()) < 0.01


def test_geometric_controller_at_hover_commands_hover_speed(x64):
    p = qj.load_params("crazyflie_x")
    u = geometric_control(qj.hover_state(p), p)
    np.testing.assert_allclose(u, qj.hover_omega(p), rtol=1e-9)


def test_geometric_controller_is_differentiable(x64):
    p = qj.load_params("crazyflie_x")
    x = qj.hover_state(p).at[0].set(0.1)
    g = jax.grad(lambda x: jnp.sum(geometric_control(x, p)[1]))(x)
    assert np.all(np.isfinite(g)) and np.any(g != 0)
