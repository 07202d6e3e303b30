import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.controllers import geometric_control


@pytest.mark.parametrize("name", ["crazyflie_x", "quad450_x", "firefly_hex"])
def test_geometric_controller_recovers_to_hover(name, fly, random_states):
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


def _discrete(params, dt=0.01):
    from quadjax.controllers.baseline import tangent_linearization

    A, B, _ = tangent_linearization(params)
    n = B.shape[1]
    M = jnp.zeros((12 + n, 12 + n), A.dtype).at[:12, :12].set(A).at[:12, 12:].set(B)
    Md = jax.scipy.linalg.expm(M * dt)
    return Md[:12, :12], Md[:12, 12:]


@pytest.mark.parametrize("name", ["crazyflie_x", "quad450_x", "firefly_hex"])
def test_lqr_closed_loop_is_stable_and_solves_the_riccati_equation(x64, name):
    from quadjax.controllers import lqr_hover

    p = qj.load_params(name)
    g = lqr_hover(p)
    Ad, Bd = _discrete(p)
    assert np.abs(np.linalg.eigvals(Ad - Bd @ g.K)).max() < 1.0
    # open loop is not (hover is unstable in attitude/position)
    assert np.abs(np.linalg.eigvals(Ad)).max() >= 1.0 - 1e-12
    Q = jnp.diag(jnp.array([10.0] * 3 + [1.0] * 6 + [0.1] * 3))
    R = jnp.eye(p.num_rotors) / g.u_hover[0] ** 2
    from quadjax.controllers import solve_dare

    P = solve_dare(Ad, Bd, Q, R)
    resid = (
        Ad.T @ P @ Ad - P - Ad.T @ P @ Bd @ jnp.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad) + Q
    )
    assert float(jnp.abs(resid).max()) < 1e-8 * float(jnp.abs(P).max())


def test_lqr_recovers_hover_from_perturbations():
    from quadjax.controllers import lqr_control, lqr_hover
    from quadjax.rotations import quat_from_euler

    p = qj.load_params("crazyflie_x")
    g = lqr_hover(p)
    x0 = qj.hover_state(p).at[0:3].set(jnp.array([0.1, -0.1, 0.05]))
    x0 = x0.at[3:7].set(quat_from_euler(0.3, -0.2, 0.5)).at[10:13].set(jnp.array([1.0, -1, 0.5]))

    def body(x, _):
        u = lqr_control(x, p, gains=g)
        for _ in range(4):
            x = qj.step(x, u, p, 0.0025)
        return x, x

    xs = jax.lax.scan(body, x0, None, length=400)[1]
    assert (
        float(jnp.linalg.norm(xs[-1, 0:3])) < 1e-3 and float(jnp.linalg.norm(xs[-1, 7:13])) < 1e-3
    )
    assert float(jnp.abs(qj.euler_from_quat(xs[-1, 3:7])).max()) < 1e-3


def test_lqr_bad_weights():
    from quadjax.controllers import lqr_hover

    p = qj.load_params("crazyflie_x")
    with pytest.raises(ValueError, match="Q: expected shape"):
        lqr_hover(p, Q=jnp.eye(13))
    with pytest.raises(ValueError, match="R: expected shape"):
        lqr_hover(p, R=jnp.eye(6))
    with pytest.raises(ValueError, match="Q: must be symmetric positive semi-definite"):
        lqr_hover(p, Q=-jnp.eye(12))
    with pytest.raises(ValueError, match="R: must be symmetric positive definite"):
        lqr_hover(p, R=jnp.zeros((4, 4)))


def test_error_state_is_sign_invariant_and_small_angle(x64):
    from quadjax.controllers import error_state
    from quadjax.rotations import quat_from_axis_angle

    q = quat_from_axis_angle(jnp.array([0.0, 1.0, 0.0]), 0.4)
    x = jnp.zeros(13).at[3:7].set(q)
    np.testing.assert_allclose(error_state(x)[3:6], [0, 0.4, 0], atol=1e-12)
    np.testing.assert_allclose(error_state(x.at[3:7].set(-q)), error_state(x), atol=1e-12)
    g = jax.jacfwd(error_state)(qj.hover_state(qj.load_params("crazyflie_x")))
    assert np.all(np.isfinite(g))
