import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.controllers import ilqr, make_solver, quadratic_cost, reference_states
from quadjax.tasks.track import figure_eight, reference

P = qj.load_params("crazyflie_x")
H, DT = 40, 0.05  # 2 s at 20 Hz: small enough for fast tests


def _start():
    x0 = qj.hover_state(P).at[0:3].set(jnp.array([0.6, -0.4, 0.3]))
    return x0.at[3:7].set(qj.quat_from_euler(0.4, -0.3, 0.5))


def _monotone(hist):
    hist = np.asarray(hist)
    return np.all(np.diff(hist) <= 1e-6 * np.abs(hist[:-1]))


def test_point_to_point_converges_monotonically_and_replays():
    r = ilqr(_start(), qj.hover_state(P), P, H, DT, iters=100)
    assert bool(r.converged) and int(r.iterations) < 100
    assert _monotone(r.cost_history) and float(r.cost_history[-1]) < 0.5 * float(r.cost_history[0])
    assert float(jnp.linalg.norm(r.xs[-1, 0:3])) < 0.02
    assert float(r.us.min()) >= float(P.omega_min) and float(r.us.max()) <= float(P.omega_max)
    # The plan is the simulator's own trajectory: replaying it open loop reproduces it.
    replay = qj.rollout(_start(), r.us, P, DT)
    np.testing.assert_allclose(replay, r.xs[1:], atol=2e-4)
    assert r.K.shape == (H, 4, 12) and np.all(np.isfinite(r.K))


def test_tight_rotor_limits_are_respected_in_an_aggressive_manoeuvre():
    lo, hi = 0.6 * 1788.55, 1.25 * 1788.55  # +-~50 % thrust around hover
    x0 = qj.hover_state(P).at[0].set(1.0)  # 1 m sideways in 2 s: wants saturation
    r = ilqr(x0, qj.hover_state(P), P, H, DT, u_limits=(lo, hi), iters=100)
    assert float(r.us.min()) >= lo - 1e-3 and float(r.us.max()) <= hi + 1e-3
    assert float(r.us.max()) > hi - 0.05 * (hi - lo)  # the limit is actually used
    assert _monotone(r.cost_history) and np.all(np.isfinite(r.xs))
    assert float(jnp.linalg.norm(r.xs[-1, 0:3])) < 0.1


def test_converges_on_the_figure_eight():
    ref = figure_eight()
    ts = jnp.arange(H + 1) * DT
    pos, vel, _ = jax.vmap(lambda t: reference(ref, t))(ts)
    x_ref = reference_states(pos, vel)
    r = ilqr(x_ref[0], x_ref, P, H, DT, iters=100)
    assert bool(r.converged) and _monotone(r.cost_history)
    rmse = float(jnp.sqrt(jnp.mean(jnp.sum((r.xs[:, 0:3] - pos) ** 2, -1))))
    assert rmse < 0.02, rmse


@pytest.mark.slow
def test_vmapped_over_initial_states():
    solve = make_solver(P, H, DT, iters=40)
    keys = jax.random.split(jax.random.PRNGKey(0), 6)
    x0 = jax.vmap(
        lambda k: (
            qj.hover_state(P).at[0:3].set(jax.random.uniform(k, (3,), minval=-0.5, maxval=0.5))
        )
    )(keys)
    x_ref = jnp.broadcast_to(qj.hover_state(P), (6, H + 1, 13))
    w0 = jnp.zeros((6, H, 4)) + jnp.arctanh(2 * (1788.55 - 0) / 2500.0 - 1)
    r = jax.vmap(solve)(x0, x_ref, w0)
    assert r.xs.shape == (6, H + 1, 13)
    assert np.all(np.isfinite(r.xs)) and np.all(r.cost_history[:, -1] < r.cost_history[:, 0])
    assert float(jnp.linalg.norm(r.xs[:, -1, 0:3], axis=-1).max()) < 0.05


def test_unconverged_solve_says_so_and_returns_finite_best_iterate():
    r = ilqr(_start(), qj.hover_state(P), P, H, DT, iters=1)
    assert not bool(r.converged) and int(r.iterations) == 1
    assert np.all(np.isfinite(r.xs)) and np.all(np.isfinite(r.us))
    assert float(r.cost) <= float(r.cost_history[0])


def test_bad_input_names_the_problem():
    x0, xr = qj.hover_state(P), qj.hover_state(P)
    with pytest.raises(ValueError, match="horizon"):
        ilqr(x0, xr, P, 0, DT)
    with pytest.raises(ValueError, match=r"x_ref: expected shape \(41, 13\)"):
        ilqr(x0, jnp.zeros((10, 13)), P, H, DT)
    with pytest.raises(ValueError, match="x0"):
        ilqr(jnp.zeros(12), xr, P, H, DT)
    with pytest.raises(ValueError, match="dt"):
        ilqr(x0, xr, P, H, 0.0)
    with pytest.raises(ValueError, match=r"Q: expected shape \(12, 12\)"):
        quadratic_cost(P, Q=np.eye(13))
    with pytest.raises(ValueError, match="Q: must be positive semi-definite"):
        quadratic_cost(P, Q=-np.eye(12))
    with pytest.raises(ValueError, match="R: must be positive definite"):
        quadratic_cost(P, R=np.zeros((4, 4)))
    with pytest.raises(ValueError, match="R: must be symmetric"):
        quadratic_cost(P, R=np.eye(4) + np.triu(np.ones((4, 4)), 1))
    with pytest.raises(ValueError, match="infeasible"):
        ilqr(x0, xr, P, H, DT, u_limits=(2000.0, 1000.0))
    with pytest.raises(ValueError, match="hover needs"):
        ilqr(x0, xr, P, H, DT, u_limits=(0.0, 1000.0))
    with pytest.raises(ValueError, match="motor limits"):
        ilqr(x0, xr, P, H, DT, u_limits=(0.0, 5000.0))


def test_hessians_of_dynamics_and_cost_match_finite_differences(x64):
    # Second derivatives are available by autodiff, like the Jacobians.
    P = qj.load_params("crazyflie_x")  # float64 inside the x64 fixture
    x, u = qj.hover_state(P).at[10:13].set(jnp.array([0.3, -0.2, 0.1])), qj.hover_omega(P) * 1.05
    H_uu = jax.jit(jax.hessian(lambda u: qj.dynamics(x, u, P)[10:13]))(u)  # (3, 4, 4)
    jac = jax.jit(jax.jacfwd(lambda u: qj.dynamics(x, u, P)[10:13]))
    h = 1e-2
    fd = jnp.stack([(jac(u + h * e) - jac(u - h * e)) / (2 * h) for e in jnp.eye(4)], axis=-1)
    np.testing.assert_allclose(H_uu, fd, rtol=1e-6, atol=1e-12)
    cost = quadratic_cost(P)
    from quadjax.controllers.tangent import difference

    def c(x):
        e = difference(qj.hover_state(P), x)
        return 0.5 * e @ cost.Q @ e

    xq = x.at[3:7].set(qj.quat_from_euler(0.2, 0.1, -0.3))
    Hx = jax.jit(jax.hessian(c))(xq)
    g = jax.jit(jax.grad(c))
    fd = jnp.stack([(g(xq + 1e-5 * e) - g(xq - 1e-5 * e)) / 2e-5 for e in jnp.eye(13)], -1)
    np.testing.assert_allclose(Hx, fd, rtol=1e-5, atol=1e-7)


def test_solver_cost_derivatives_are_exact(x64):
    # The closed-form tangent-space gradient and Hessian the solver uses (E'QE plus the log
    # map's and the tanh's curvature) equal jax.grad / jax.hessian of the stage cost, far
    # from the reference attitude where the curvature terms matter.
    from quadjax.controllers.ilqr import stage_derivatives
    from quadjax.controllers.rotor_limits import rotor_limits, squash
    from quadjax.controllers.tangent import difference, retract

    P = qj.load_params("crazyflie_x")  # float64 inside the x64 fixture
    rng = np.random.default_rng(3)
    A = rng.normal(size=(12, 12))
    cost = quadratic_cost(P, Q=A @ A.T / 12 + np.eye(12), R=np.diag([1e-6, 2e-6, 3e-6, 4e-6]))
    lo, hi = rotor_limits(P, None)
    xr = qj.hover_state(P).at[3:7].set(qj.quat_from_euler(0.3, -0.2, 1.0))
    x = jnp.asarray(rng.normal(size=13)).at[3:7].set(qj.quat_from_euler(-0.9, 0.6, -2.0))
    w = jnp.asarray(rng.normal(size=4))

    def stage(z):
        e = difference(xr, retract(x, z[:12]))
        du = squash(w + z[12:], lo, hi) - cost.u_ref
        return 0.5 * e @ cost.Q @ e + 0.5 * du @ cost.R @ du

    z0 = jnp.zeros(16)
    g, Hs = jax.jit(jax.grad(stage))(z0), jax.jit(jax.hessian(stage))(z0)
    lx, lu, lxx, luu = jax.jit(stage_derivatives)(x, w, xr, cost, lo, hi)
    np.testing.assert_allclose(lx, g[:12], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lu, g[12:], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(lxx, Hs[:12, :12], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(luu, Hs[12:, 12:], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(Hs[12:, :12], 0.0, atol=1e-14)  # no cross term
    # ...and a Gauss-Newton E'QE alone would not be: the curvature term matters here.
    E = jax.jit(jax.jacfwd(lambda z: difference(xr, retract(x, z))))(jnp.zeros(12))
    gauss_newton = E.T @ cost.Q @ E
    assert np.abs(gauss_newton - lxx).max() > 1e-3 * np.abs(lxx).max()
