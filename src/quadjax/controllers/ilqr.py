"""Iterative LQR trajectory optimisation on the multicopter model, with rotor-speed limits.

``ilqr(x0, x_ref, params, horizon, dt, cost, u_limits, iters)`` minimises

    J = sum_t 1/2 e_t' Q e_t + 1/2 (u_t - u_ref)' R (u_t - u_ref)  +  1/2 e_T' Qf e_T

over the rotor speeds u_0..u_{T-1}, where ``e_t = difference(x_ref_t, x_t)`` is the
12-dimensional tangent-space error (:mod:`quadjax.controllers.tangent`) and
``x_{t+1} = step^s(x_t, u_t)`` is ``substeps`` RK4 steps of the simulator, so a plan
replayed open-loop through :func:`quadjax.rollout` (same dt and substeps) reproduces it.

Design choices:

- **Tangent space.** Jacobians ``A_t, B_t`` are taken of
  ``dx -> difference(xbar_{t+1}, f(retract(xbar_t, dx), u))`` at 0 by forward-mode
  autodiff: the quaternion stays unit norm and the Riccati recursion works in 12
  dimensions. Cost gradients and Hessians are the exact ones in the same coordinates,
  not a Gauss-Newton approximation: ``E' Q E`` plus the curvature of the log map, which
  only the attitude block has (a 3 x 3 ``jax.hessian``), and the tanh's curvature for the
  controls (:func:`stage_derivatives`, checked against ``jax.hessian`` in the tests).
- **Speed on a CPU.** The small matrix products of the Riccati recursion are written as
  broadcast-multiply-sums and Q_uu is factorised by an unrolled Cholesky: XLA:CPU fuses
  these into vectorised loops, where batched ``dot``/LAPACK calls of 12 x 12 and 4 x 4
  matrices ran 2-3x slower (single problem and ``vmap``-ed batches alike).
- **Rotor limits by a smooth change of variables.** The optimiser works on w with
  ``u = lo + (hi - lo) (1 + tanh w) / 2``: every iterate, and every line-search trial,
  respects the limits exactly; there is no active set to manage inside ``jit`` and the
  problem stays smooth, so it vmaps over thousands of problems unchanged. The price:
  controls sitting on a limit converge more slowly (the squashing flattens there), which
  a box-QP backward pass would avoid at the cost of branching. An unconstrained
  quadratic barrier was rejected because it lets trial points leave the box.
- **Globalisation.** Levenberg-Marquardt regularisation of ``Q_uu`` (raised when a
  backward pass fails or no step decreases the cost, lowered after success) and a
  parallel line search over step sizes with an Armijo test against the expected
  reduction: the accepted cost never increases. A trial with a non-finite cost is
  rejected, so the result is the best iterate found and never NaN.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.controllers.tangent import difference, quat_exp, quat_log, retract
from quadjax.dynamics import hover_omega, hover_state
from quadjax.params import QuadParams
from quadjax.rotations import quat_conjugate, quat_mul
from quadjax.sim import step as sim_step

__all__ = [
    "ILQRResult",
    "QuadraticCost",
    "ilqr",
    "quadratic_cost",
    "reference_states",
    "stage_derivatives",
]

_ALPHAS = (1.0, 0.5, 0.25, 0.1, 0.03, 0.01)
_REG_MAX = 1e6


class QuadraticCost(NamedTuple):
    """Weights of the iLQR cost (tangent-space state error, rotor-speed deviation)."""

    Q: jax.Array
    """Stage weight on the tangent error (d, d), d = 12 (+ n with motor dynamics)."""
    R: jax.Array
    """Weight on ``u - u_ref`` (n, n), (s/rad)^2."""
    Qf: jax.Array
    """Terminal weight on the tangent error (d, d)."""
    u_ref: jax.Array
    """Rotor speeds the R term pulls towards (n,), rad/s (default: hover)."""


def _check_psd(name, M, definite=False):
    M = np.asarray(M, dtype=np.float64)
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name}: contains non-finite entries")
    if not np.allclose(M, M.T, rtol=1e-6, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise ValueError(f"{name}: must be symmetric")
    low = np.linalg.eigvalsh(M).min()
    if definite and not low > 0:
        raise ValueError(f"{name}: must be positive definite (smallest eigenvalue {low:.3g})")
    if not definite and low < -1e-9 * max(1.0, np.abs(M).max()):
        raise ValueError(f"{name}: must be positive semi-definite (smallest eigenvalue {low:.3g})")


def quadratic_cost(params: QuadParams, Q=None, R=None, Qf=None, u_ref=None) -> QuadraticCost:
    """Validated iLQR cost weights; defaults suit tracking and point-to-point manoeuvres.

    Defaults: Q = diag(position 20, attitude 1, velocity 1, rates 0.1 [, rotor speeds 0]),
    R = I / omega_hover^2 (relative rotor-speed deviations), Qf = 10 Q, u_ref = hover.

    Raises:
        ValueError: wrong shapes, Q / Qf not symmetric PSD, R not symmetric PD.
    """
    n = params.num_rotors
    d = 12 + (n if params.motor_dynamics else 0)
    dtype = params.mass.dtype
    u0 = hover_omega(params)
    if Q is None:
        Q = np.diag([20.0] * 3 + [1.0] * 3 + [1.0] * 3 + [0.1] * 3 + [0.0] * (d - 12))
    if R is None:
        R = np.eye(n) / float(u0[0]) ** 2
    if Qf is None:
        Qf = 10.0 * np.asarray(Q)
    for name, M, shape in (("Q", Q, (d, d)), ("R", R, (n, n)), ("Qf", Qf, (d, d))):
        if np.shape(M) != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {np.shape(M)}")
    _check_psd("Q", Q)
    _check_psd("Qf", Qf)
    _check_psd("R", R, definite=True)
    u_ref = u0 if u_ref is None else jnp.asarray(u_ref, dtype)
    if u_ref.shape != (n,):
        raise ValueError(f"u_ref: expected shape ({n},), got {u_ref.shape}")
    return QuadraticCost(
        Q=jnp.asarray(Q, dtype), R=jnp.asarray(R, dtype), Qf=jnp.asarray(Qf, dtype), u_ref=u_ref
    )


class ILQRResult(NamedTuple):
    """A plan and its convergence report."""

    xs: jax.Array
    """Planned states (T + 1, nx)."""
    us: jax.Array
    """Planned rotor speeds (T, n), rad/s, inside the limits."""
    K: jax.Array
    """Time-varying feedback gains (T, n, d): ``du = K_t difference(xs_t, x)``."""
    w: jax.Array
    """The optimiser's unconstrained variables (T, n): pass as ``w_init`` to warm-start."""
    cost: jax.Array
    """Cost of the plan."""
    cost_history: jax.Array
    """Accepted cost after each iteration (iters + 1,), non-increasing."""
    iterations: jax.Array
    """Iterations run."""
    converged: jax.Array
    """True when a step gained, or the local model predicted, less than ``tol`` (relative).
    False when ``iters`` ran out or the line search stalled; the plan is then the best
    iterate found."""
    reg: jax.Array
    """Final Levenberg-Marquardt regularisation of Q_uu."""


def reference_states(pos, vel=None, yaw=None, params: QuadParams | None = None):
    """Reference states (T, 13) at level attitude from positions (T, 3) (and velocities).

    Velocities are world-frame (equal to body-frame at level attitude, yaw 0); rates are
    zero. With ``yaw`` (T,) the heading follows it. With motor dynamics, hover rotor speeds
    are appended.
    """
    pos = jnp.asarray(pos)
    vel = jnp.zeros_like(pos) if vel is None else jnp.asarray(vel, pos.dtype)
    T = pos.shape[0]
    yaw = jnp.zeros(T, pos.dtype) if yaw is None else jnp.asarray(yaw, pos.dtype)
    q = jnp.stack([jnp.cos(yaw / 2), 0 * yaw, 0 * yaw, jnp.sin(yaw / 2)], axis=-1)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    v_body = jnp.stack(
        [c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1], vel[:, 2]], -1
    )
    x = jnp.concatenate([pos, q, v_body, jnp.zeros_like(pos)], axis=-1)
    if params is not None and params.motor_dynamics:
        x = jnp.concatenate([x, jnp.broadcast_to(hover_omega(params), (T, params.num_rotors))], -1)
    return x


def _limits(params: QuadParams, u_limits):
    n = params.num_rotors
    lo_m = np.broadcast_to(np.asarray(params.omega_min, np.float64), (n,))
    hi_m = np.broadcast_to(np.asarray(params.omega_max, np.float64), (n,))
    if u_limits is None:
        lo, hi = lo_m, hi_m
    else:
        if len(u_limits) != 2:
            raise ValueError("u_limits: expected (low, high), scalars or (n,) arrays, rad/s")
        lo = np.broadcast_to(np.asarray(u_limits[0], np.float64), (n,))
        hi = np.broadcast_to(np.asarray(u_limits[1], np.float64), (n,))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("u_limits: must be finite")
    if np.any(lo >= hi):
        raise ValueError(f"u_limits: infeasible, low {lo} must be below high {hi}")
    if np.any(lo < lo_m - 1e-6) or np.any(hi > hi_m + 1e-6):
        raise ValueError(
            f"u_limits: must lie within the motor limits [{lo_m.min()}, {hi_m.max()}] rad/s"
        )
    u_h = np.asarray(hover_omega(params), np.float64)
    if np.any(u_h <= lo) or np.any(u_h >= hi):
        raise ValueError(
            f"u_limits: infeasible, hover needs {u_h.max():.1f} rad/s, limits are [{lo}, {hi}]"
        )
    dtype = params.mass.dtype
    return jnp.asarray(lo, dtype), jnp.asarray(hi, dtype)


def _squash(w, lo, hi):
    return lo + (hi - lo) * 0.5 * (1.0 + jnp.tanh(w))


def _dsquash(w, lo, hi):
    """du/dw of :func:`_squash`."""
    t = jnp.tanh(w)
    return (hi - lo) * 0.5 * (1.0 - t * t)


def _unsquash(u, lo, hi):
    r = jnp.clip((u - lo) / (hi - lo), 1e-4, 1.0 - 1e-4)
    return jnp.arctanh(2.0 * r - 1.0)


def _mm(a, b):
    """``a @ b`` for small matrices (b a matrix or a vector) as a fused multiply-sum."""
    if b.ndim == 1:
        return jnp.sum(a * b[None, :], axis=-1)
    return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)


def _tmm(a, b):
    """``a.T @ b`` for small matrices (b a matrix or a vector)."""
    if b.ndim == 1:
        return jnp.sum(a * b[:, None], axis=0)
    return jnp.sum(a[:, :, None] * b[:, None, :], axis=0)


def _cholesky_solve(M, rhs):
    """Solve ``M X = rhs`` for a small symmetric ``M`` (n, n) by an unrolled Cholesky.

    Returns ``(X, ok)``; ``ok`` is False when ``M`` is not positive definite (X is then
    finite but meaningless).
    """
    n = M.shape[0]
    L = [[None] * n for _ in range(n)]
    ok = jnp.array(True)
    for j in range(n):
        s = M[j, j] - sum(L[j][k] * L[j][k] for k in range(j))
        ok = ok & (s > 0)
        L[j][j] = jnp.sqrt(jnp.where(s > 0, s, 1.0))
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = []
    for i in range(n):
        y.append((rhs[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x), ok


def tracking_derivatives(x_ref, xbar, Q):
    """Gradient and exact Hessian of a tangent-space tracking cost: ``(g (d,), H (d, d))``.

    The cost is ``1/2 e' Q e`` with ``e = difference(x_ref, retract(xbar, dx))``, derived
    with respect to the tangent ``dx`` at 0.
    ``e`` is affine in ``dx`` except for the attitude (the log map), so the Hessian is
    ``E' Q E`` plus the attitude block's curvature weighted by ``(Q e)``.
    """
    d = Q.shape[0]
    q_rel = quat_mul(quat_conjugate(x_ref[3:7]), xbar[3:7])

    def e_att(theta):
        return quat_log(quat_mul(q_rel, quat_exp(theta)))

    th0 = jnp.zeros(3, xbar.dtype)
    e = difference(x_ref, xbar)
    E = jnp.eye(d, dtype=xbar.dtype).at[3:6, 3:6].set(jax.jacfwd(e_att)(th0))
    Qe = _mm(Q, e)
    H_att = jax.hessian(lambda th: Qe[3:6] @ e_att(th))(th0)
    H = _tmm(E, _mm(Q, E)).at[3:6, 3:6].add(H_att)
    return _tmm(E, Qe), H


def stage_derivatives(x, w, x_ref, cost: QuadraticCost, lo, hi):
    """Exact derivatives of the iLQR stage cost in the solver's coordinates.

    The cost is ``1/2 e' Q e + 1/2 du' R du`` with the tangent error ``e`` at ``x`` and
    ``du = squash(w) - u_ref`` (rotor speeds through the tanh limits). Returns
    ``(l_x (d,), l_u (n,), l_xx (d, d), l_uu (n, n))``; the cross term is zero.
    """
    lx, lxx = tracking_derivatives(x_ref, x, cost.Q)
    s1 = _dsquash(w, lo, hi)
    s2 = -2.0 * jnp.tanh(w) * s1  # d2u/dw2
    Rdu = _mm(cost.R, _squash(w, lo, hi) - cost.u_ref)
    luu = s1[:, None] * cost.R * s1[None, :] + jnp.diag(s2 * Rdu)
    return lx, s1 * Rdu, lxx, luu


def check_problem(x0, x_ref, params, horizon, dt, substeps):
    """Validate an iLQR problem's sizes; returns x_ref as (horizon + 1, nx)."""
    if params.batch_shape:
        raise ValueError("params: one vehicle; vmap the solver for a batch")
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon: expected an integer >= 1 (knots), got {horizon!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps: expected an integer >= 1, got {substeps!r}")
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not dt > 0:
        raise ValueError(f"dt: expected a number > 0 (s), got {dt!r}")
    nx = params.state_dim
    if jnp.shape(x0) != (nx,):
        raise ValueError(f"x0: expected shape ({nx},), got {jnp.shape(x0)}")
    x_ref = jnp.asarray(x_ref, params.mass.dtype)
    if x_ref.shape == (nx,):
        x_ref = jnp.broadcast_to(x_ref, (horizon + 1, nx))
    if x_ref.shape != (horizon + 1, nx):
        raise ValueError(
            f"x_ref: expected shape ({horizon + 1}, {nx}) (horizon + 1 states) or ({nx},), "
            f"got {x_ref.shape}"
        )
    return x_ref


def ilqr(
    x0,
    x_ref,
    params: QuadParams,
    horizon: int,
    dt: float,
    cost: QuadraticCost | None = None,
    u_limits=None,
    iters: int = 50,
    *,
    substeps: int = 1,
    u_init=None,
    w_init=None,
    tol: float = 1e-5,
    reg_init: float = 1e-3,
) -> ILQRResult:
    """Plan rotor speeds from ``x0`` that follow ``x_ref`` (iLQR, jit-compiled inside).

    Args:
        x0: initial state (nx,).
        x_ref: reference states (horizon + 1, nx), or one (nx,) target for all knots
            (see :func:`reference_states`).
        params: the vehicle (one parameter set).
        horizon: number of control intervals (knots), >= 1.
        dt: knot spacing, s; each interval integrates ``substeps`` RK4 steps.
        cost: :func:`quadratic_cost` weights (default ones when None).
        u_limits: ``(low, high)`` rotor speeds, rad/s (default: the motor limits).
        iters: maximum iterations.
        substeps: RK4 steps per interval.
        u_init: initial rotor speeds (horizon, n) (default: hover).
        w_init: initial unconstrained variables (warm start from ``ILQRResult.w``).
        tol: stop when the relative cost decrease of an iteration is below this.
        reg_init: initial regularisation of Q_uu.

    Raises:
        ValueError: bad sizes, infeasible limits, bad cost matrices.

    Vmap a solver for many problems with :func:`make_solver` (validation happens once,
    outside the traced code).
    """
    solve = make_solver(params, horizon, dt, cost, u_limits, iters, substeps, tol, reg_init)
    x_ref = check_problem(x0, x_ref, params, horizon, dt, substeps)
    if w_init is None:
        lo, hi = _limits(params, u_limits)
        u = hover_omega(params) if u_init is None else jnp.asarray(u_init, params.mass.dtype)
        u = jnp.broadcast_to(u, (horizon, params.num_rotors))
        w_init = _unsquash(u, lo, hi)
    elif jnp.shape(w_init) != (horizon, params.num_rotors):
        raise ValueError(f"w_init: expected shape ({horizon}, {params.num_rotors})")
    return solve(jnp.asarray(x0, params.mass.dtype), x_ref, jnp.asarray(w_init))


def make_solver(
    params: QuadParams,
    horizon: int,
    dt: float,
    cost: QuadraticCost | None = None,
    u_limits=None,
    iters: int = 50,
    substeps: int = 1,
    tol: float = 1e-5,
    reg_init: float = 1e-3,
):
    """A jitted ``solve(x0, x_ref, w_init) -> ILQRResult`` for one problem size.

    Validates the static parts once; the returned function vmaps over ``x0``, ``x_ref``
    and ``w_init`` (``jax.vmap(solve)``) for batches of problems.
    """
    check_problem(hover_state(params), hover_state(params), params, horizon, dt, substeps)
    if isinstance(iters, bool) or not isinstance(iters, int) or iters < 0:
        raise ValueError(f"iters: expected an integer >= 0, got {iters!r}")
    cost = quadratic_cost(params) if cost is None else cost
    if not isinstance(cost, QuadraticCost):
        raise ValueError("cost: expected a QuadraticCost (see quadratic_cost)")
    cost = quadratic_cost(params, cost.Q, cost.R, cost.Qf, cost.u_ref)  # validates shapes
    lo, hi = _limits(params, u_limits)
    return functools.partial(
        _solve,
        params=params,
        cost=cost,
        lo=lo,
        hi=hi,
        dt=float(dt),
        reg_init=float(reg_init),
        horizon=horizon,
        substeps=substeps,
        iters=iters,
        tol=float(tol),
    )


@functools.partial(jax.jit, static_argnames=("horizon", "substeps", "iters", "tol"))
def _solve(x0, x_ref, w0, *, params, cost, lo, hi, dt, reg_init, horizon, substeps, iters, tol):
    h = dt / substeps

    def f(x, w):
        u = _squash(w, lo, hi)
        for _ in range(substeps):
            x = sim_step(x, u, params, h)
        return x

    def stage(x, w, xr):
        e = difference(xr, x)
        du = _squash(w, lo, hi) - cost.u_ref
        return 0.5 * e @ cost.Q @ e + 0.5 * du @ cost.R @ du

    def final(x, xr):
        e = difference(xr, x)
        return 0.5 * e @ cost.Qf @ e

    def rollout_cost(x0, w, x_ref):
        def body(x, inp):
            w_t, xr = inp
            return f(x, w_t), (x, stage(x, w_t, xr))

        xT, (xs, ls) = jax.lax.scan(body, x0, (w, x_ref[:-1]))
        xs = jnp.concatenate([xs, xT[None]], axis=0)
        return xs, jnp.sum(ls) + final(xT, x_ref[-1])

    def derivatives(xs, w, x_ref):
        d = xs.shape[-1] - 1

        def per_knot(xbar, xnext, w_t, xr):
            def fz(z):
                # The barrier stops XLA from fusing the whole RK4 step into each element
                # of the log map's output (it recomputed the step per element: 35x slower).
                x = jax.lax.optimization_barrier(f(retract(xbar, z[:d]), w_t + z[d:]))
                return difference(xnext, x)

            J = jax.jacfwd(fz)(jnp.zeros(d + w_t.shape[0], xs.dtype))
            lx, lu, lxx, luu = stage_derivatives(xbar, w_t, xr, cost, lo, hi)
            return J[:, :d], J[:, d:], lx, lu, lxx, luu

        out = jax.vmap(per_knot)(xs[:-1], xs[1:], w, x_ref[:-1])
        vT, VT = tracking_derivatives(x_ref[-1], xs[-1], cost.Qf)
        return out, vT, VT

    def backward(derivs, vT, VT, reg):
        def body(carry, inp):
            Vx, Vxx, ok, dV1, dV2 = carry
            A_t, B_t, lx_t, lu_t, lxx_t, luu_t = inp
            Qx = lx_t + _tmm(A_t, Vx)
            Qu = lu_t + _tmm(B_t, Vx)
            VA = _mm(Vxx, A_t)
            Qxx = lxx_t + _tmm(A_t, VA)
            Quu = luu_t + _tmm(B_t, _mm(Vxx, B_t))
            Qux = _tmm(B_t, VA)  # the stage cost has no u-x cross term
            Quu = 0.5 * (Quu + Quu.T)
            n = Quu.shape[0]
            X, ok_t = _cholesky_solve(
                Quu + reg * jnp.eye(n, dtype=Quu.dtype), jnp.concatenate([Qu[:, None], Qux], 1)
            )
            ok = ok & ok_t & jnp.all(jnp.isfinite(X))
            k, K = -X[:, 0], -X[:, 1:]
            Quu_k = _mm(Quu, k)
            Vx = Qx + _tmm(K, Quu_k) + _tmm(K, Qu) + _tmm(Qux, k)
            Vxx = Qxx + _tmm(K, _mm(Quu, K)) + _tmm(K, Qux) + _tmm(Qux, K)
            Vxx = 0.5 * (Vxx + Vxx.T)
            return (Vx, Vxx, ok, dV1 + k @ Qu, dV2 + 0.5 * k @ Quu_k), (k, K)

        z = jnp.zeros((), vT.dtype)
        (_, _, ok, dV1, dV2), (k, K) = jax.lax.scan(
            body, (vT, VT, jnp.array(True), z, z), derivs, reverse=True
        )
        return k, K, ok, dV1, dV2

    def forward(x0, xs, w, k, K, x_ref, alpha):
        def body(x, inp):
            xbar, w_t, k_t, K_t, xr = inp
            w_new = w_t + alpha * k_t + _mm(K_t, difference(xbar, x))
            return f(x, w_new), (x, w_new, stage(x, w_new, xr))

        xT, (xs_new, w_new, ls) = jax.lax.scan(body, x0, (xs[:-1], w, k, K, x_ref[:-1]))
        J = jnp.sum(ls) + final(xT, x_ref[-1])
        J = jnp.where(jnp.isfinite(J) & jnp.all(jnp.isfinite(xT)), J, jnp.inf)
        return jnp.concatenate([xs_new, xT[None]], 0), w_new, J

    alphas = jnp.asarray(_ALPHAS, params.mass.dtype)

    xs, J = rollout_cost(x0, w0, x_ref)
    n = w0.shape[-1]
    d = xs.shape[-1] - 1
    K0 = jnp.zeros((horizon, n, d), xs.dtype)
    hist = jnp.full((iters + 1,), J)

    def cond(c):
        i, *_, status = c
        return (i < iters) & (status == 0)

    def body(c):
        i, xs, w, K_prev, J, reg, hist, status = c
        derivs, vT, VT = derivatives(xs, w, x_ref)
        k, K, ok, dV1, dV2 = backward(derivs, vT, VT, reg)
        trial = jax.vmap(lambda a: forward(x0, xs, w, k, K, x_ref, a))(alphas)
        xs_t, w_t, J_t = trial
        expected = -(alphas * dV1 + alphas**2 * dV2)
        accept = ok & (J_t < J) & ((J - J_t) >= 0.1 * jnp.maximum(expected, 0.0))
        J_best = jnp.where(accept, J_t, jnp.inf)
        j = jnp.argmin(J_best)
        take = accept[j]
        J_new = jnp.where(take, J_t[j], J)
        xs = jnp.where(take, xs_t[j], xs)
        w = jnp.where(take, w_t[j], w)
        K_prev = jnp.where(take, K, K_prev)
        rel = (J - J_new) / jnp.maximum(jnp.abs(J), 1e-12)
        # Converged: an accepted step gained less than tol, or the model predicts less
        # than tol from a full step (a stationary point). Stalled: no step decreases the
        # cost even with heavy regularisation (rounding at the optimum, or a bad model).
        predicted = -(dV1 + dV2) / jnp.maximum(jnp.abs(J), 1e-12)
        converged = (take & (rel < tol)) | (ok & (predicted < tol))
        stuck = ~take & (reg >= _REG_MAX)
        reg = jnp.where(take, jnp.maximum(reg / 3.0, 1e-8), reg * 10.0)
        hist = jnp.where(jnp.arange(iters + 1) > i, J_new, hist)
        status = jnp.where(converged, 1, jnp.where(stuck, 2, 0))
        return i + 1, xs, w, K_prev, J_new, reg, hist, status

    init = (0, xs, w0, K0, J, jnp.asarray(reg_init, xs.dtype), hist, jnp.array(0))
    i, xs, w, K, J, reg, hist, status = jax.lax.while_loop(cond, body, init)
    converged = status == 1
    us = _squash(w, lo, hi)
    # Gains in rotor-speed units: du/dw times the w-space gains.
    return ILQRResult(
        xs=xs,
        us=us,
        K=_dsquash(w, lo, hi)[..., None] * K,
        w=w,
        cost=J,
        cost_history=hist,
        iterations=i,
        converged=converged,
        reg=reg,
    )
