import jax
import jax.numpy as jnp
import numpy as np

import quadjax as qj
from quadjax.controllers.tangent import difference, quat_exp, quat_log, retract


def test_exp_log_round_trip_and_unit_norm(x64):
    th = jax.random.uniform(jax.random.PRNGKey(0), (64, 3), minval=-2.0, maxval=2.0)
    q = quat_exp(th)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_log(q), th, atol=1e-10)
    np.testing.assert_allclose(quat_log(-q), th, atol=1e-10)  # q and -q: same rotation


def test_retract_difference_inverse_and_gradients_finite_at_zero(x64):
    p = qj.load_params("crazyflie_x")
    xbar = qj.hover_state(p).at[3:7].set(qj.quat_from_euler(0.3, -0.4, 1.0))
    dx = jnp.linspace(-0.3, 0.3, 12)
    x = retract(xbar, dx)
    assert abs(float(jnp.linalg.norm(x[3:7])) - 1.0) < 1e-12
    np.testing.assert_allclose(difference(xbar, x), dx, atol=1e-12)
    J = jax.jacfwd(lambda d: difference(xbar, retract(xbar, d)))(jnp.zeros(12))
    np.testing.assert_allclose(J, np.eye(12), atol=1e-12)
    assert np.all(np.isfinite(jax.jacrev(quat_log)(jnp.array([1.0, 0, 0, 0]))))


def test_log_of_small_rotation_matches_axis_angle(x64):
    axis = jnp.array([0.0, 0.6, 0.8])
    for angle in (1e-8, 1e-3, 0.5, 3.0):
        q = qj.rotations.quat_from_axis_angle(axis, angle)
        np.testing.assert_allclose(quat_log(q), angle * axis, rtol=1e-9, atol=1e-15)
