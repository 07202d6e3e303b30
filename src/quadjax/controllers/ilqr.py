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

from quadjax.controllers.rotor_limits import rotor_limits, squash, squash_derivative, unsquash
from quadjax.controllers.tangent import difference, quat_exp, quat_log, retract
from quadjax.dynamics import hover_omega, hover_state
from quadjax.params import QuadParams
from quadjax.rotations import quat_conjugate, quat_mul
from quadjax.schema import Count, NonNegativeInt, Positive, check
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
    s1 = squash_derivative(w, lo, hi)
    s2 = -2.0 * jnp.tanh(w) * s1  # d2u/dw2
    Rdu = _mm(cost.R, squash(w, lo, hi) - cost.u_ref)
    luu = s1[:, None] * cost.R * s1[None, :] + jnp.diag(s2 * Rdu)
    return lx, s1 * Rdu, lxx, luu


def check_problem(x0, x_ref, params, horizon, dt, substeps):
    """Validate an iLQR problem's sizes; returns x_ref as (horizon + 1, nx)."""
    if params.batch_shape:
        raise ValueError("params: one vehicle; vmap the solver for a batch")
    check("horizon", horizon, Count)
    check("substeps", substeps, Count)
    check("dt", dt, Positive)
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
        lo, hi = rotor_limits(params, u_limits)
        u = hover_omega(params) if u_init is None else jnp.asarray(u_init, params.mass.dtype)
        u = jnp.broadcast_to(u, (horizon, params.num_rotors))
        w_init = unsquash(u, lo, hi)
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
    check("iters", iters, NonNegativeInt)
    cost = quadratic_cost(params) if cost is None else cost
    if not isinstance(cost, QuadraticCost):
        raise ValueError("cost: expected a QuadraticCost (see quadratic_cost)")
    cost = quadratic_cost(params, cost.Q, cost.R, cost.Qf, cost.u_ref)  # validates shapes
    lo, hi = rotor_limits(params, u_limits)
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


class _Problem(NamedTuple):
    """What one solve is about (a pytree inside the trace; ``substeps`` a Python int)."""

    params: QuadParams
    cost: QuadraticCost
    lo: jax.Array
    hi: jax.Array
    x_ref: jax.Array
    h: float
    substeps: int


class _Iterate(NamedTuple):
    """The state of the iLQR loop between iterations."""

    i: jax.Array
    """Iterations done."""
    xs: jax.Array
    """States (horizon + 1, nx) of the current plan."""
    w: jax.Array
    """Unconstrained controls (horizon, n) of the current plan."""
    K: jax.Array
    """Feedback gains (horizon, n, d) in w-space of the last accepted step."""
    J: jax.Array
    """Cost of the current plan."""
    reg: jax.Array
    """Regularisation of Q_uu."""
    hist: jax.Array
    """Cost after each iteration (iters + 1,)."""
    status: jax.Array
    """0 running, 1 converged, 2 stalled."""


def _transition(p: _Problem, x, w):
    u = squash(w, p.lo, p.hi)
    for _ in range(p.substeps):
        x = sim_step(x, u, p.params, p.h)
    return x


def _stage_cost(p: _Problem, x, w, xr):
    e = difference(xr, x)
    du = squash(w, p.lo, p.hi) - p.cost.u_ref
    return 0.5 * e @ p.cost.Q @ e + 0.5 * du @ p.cost.R @ du


def _final_cost(p: _Problem, x, xr):
    e = difference(xr, x)
    return 0.5 * e @ p.cost.Qf @ e


def _rollout(p: _Problem, x0, w):
    """States (horizon + 1, nx) and total cost of the open-loop controls ``w``."""

    def body(x, inp):
        w_t, xr = inp
        return _transition(p, x, w_t), (x, _stage_cost(p, x, w_t, xr))

    xT, (xs, ls) = jax.lax.scan(body, x0, (w, p.x_ref[:-1]))
    xs = jnp.concatenate([xs, xT[None]], axis=0)
    return xs, jnp.sum(ls) + _final_cost(p, xT, p.x_ref[-1])


def _derivatives(p: _Problem, xs, w):
    """Tangent-space dynamics Jacobians and cost derivatives at every knot."""
    d = xs.shape[-1] - 1

    def per_knot(xbar, xnext, w_t, xr):
        def fz(z):
            # The barrier stops XLA from fusing the whole RK4 step into each element
            # of the log map's output (it recomputed the step per element: 35x slower).
            x = jax.lax.optimization_barrier(_transition(p, retract(xbar, z[:d]), w_t + z[d:]))
            return difference(xnext, x)

        J = jax.jacfwd(fz)(jnp.zeros(d + w_t.shape[0], xs.dtype))
        lx, lu, lxx, luu = stage_derivatives(xbar, w_t, xr, p.cost, p.lo, p.hi)
        return J[:, :d], J[:, d:], lx, lu, lxx, luu

    out = jax.vmap(per_knot)(xs[:-1], xs[1:], w, p.x_ref[:-1])
    vT, VT = tracking_derivatives(p.x_ref[-1], xs[-1], p.cost.Qf)
    return out, vT, VT


def _backward_knot(reg, carry, inp):
    """One knot of the backward pass: the gains and the value function before it."""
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


def _backward(derivs, vT, VT, reg):
    """Feed-forward ``k``, gains ``K``, success and the expected decrease terms."""
    z = jnp.zeros((), vT.dtype)
    (_, _, ok, dV1, dV2), (k, K) = jax.lax.scan(
        functools.partial(_backward_knot, reg),
        (vT, VT, jnp.array(True), z, z),
        derivs,
        reverse=True,
    )
    return k, K, ok, dV1, dV2


def _forward(p: _Problem, x0, xs, w, k, K, alpha):
    """Closed-loop rollout of a step of size ``alpha``: states, controls, cost."""

    def body(x, inp):
        xbar, w_t, k_t, K_t, xr = inp
        w_new = w_t + alpha * k_t + _mm(K_t, difference(xbar, x))
        return _transition(p, x, w_new), (x, w_new, _stage_cost(p, x, w_new, xr))

    xT, (xs_new, w_new, ls) = jax.lax.scan(body, x0, (xs[:-1], w, k, K, p.x_ref[:-1]))
    J = jnp.sum(ls) + _final_cost(p, xT, p.x_ref[-1])
    J = jnp.where(jnp.isfinite(J) & jnp.all(jnp.isfinite(xT)), J, jnp.inf)
    return jnp.concatenate([xs_new, xT[None]], 0), w_new, J


def _iteration(p: _Problem, x0, it: _Iterate, tol: float) -> _Iterate:
    """One iLQR iteration: derivatives, backward pass, line search, regularisation."""
    alphas = jnp.asarray(_ALPHAS, it.xs.dtype)
    derivs, vT, VT = _derivatives(p, it.xs, it.w)
    k, K, ok, dV1, dV2 = _backward(derivs, vT, VT, it.reg)
    xs_t, w_t, J_t = jax.vmap(lambda a: _forward(p, x0, it.xs, it.w, k, K, a))(alphas)
    expected = -(alphas * dV1 + alphas**2 * dV2)
    accept = ok & (J_t < it.J) & ((it.J - J_t) >= 0.1 * jnp.maximum(expected, 0.0))
    j = jnp.argmin(jnp.where(accept, J_t, jnp.inf))
    take = accept[j]
    J_new = jnp.where(take, J_t[j], it.J)
    rel = (it.J - J_new) / jnp.maximum(jnp.abs(it.J), 1e-12)
    # Converged: an accepted step gained less than tol, or the model predicts less
    # than tol from a full step (a stationary point). Stalled: no step decreases the
    # cost even with heavy regularisation (rounding at the optimum, or a bad model).
    predicted = -(dV1 + dV2) / jnp.maximum(jnp.abs(it.J), 1e-12)
    converged = (take & (rel < tol)) | (ok & (predicted < tol))
    stuck = ~take & (it.reg >= _REG_MAX)
    return _Iterate(
        i=it.i + 1,
        xs=jnp.where(take, xs_t[j], it.xs),
        w=jnp.where(take, w_t[j], it.w),
        K=jnp.where(take, K, it.K),
        J=J_new,
        reg=jnp.where(take, jnp.maximum(it.reg / 3.0, 1e-8), it.reg * 10.0),
        hist=jnp.where(jnp.arange(it.hist.shape[0]) > it.i, J_new, it.hist),
        status=jnp.where(converged, 1, jnp.where(stuck, 2, 0)),
    )


@functools.partial(jax.jit, static_argnames=("horizon", "substeps", "iters", "tol"))
def _solve(x0, x_ref, w0, *, params, cost, lo, hi, dt, reg_init, horizon, substeps, iters, tol):
    p = _Problem(params, cost, lo, hi, x_ref, dt / substeps, substeps)
    xs, J = _rollout(p, x0, w0)
    n, d = w0.shape[-1], xs.shape[-1] - 1
    start = _Iterate(
        i=jnp.array(0),
        xs=xs,
        w=w0,
        K=jnp.zeros((horizon, n, d), xs.dtype),
        J=J,
        reg=jnp.asarray(reg_init, xs.dtype),
        hist=jnp.full((iters + 1,), J),
        status=jnp.array(0),
    )
    end = jax.lax.while_loop(
        lambda it: (it.i < iters) & (it.status == 0),
        lambda it: _iteration(p, x0, it, tol),
        start,
    )
    # Gains in rotor-speed units: du/dw times the w-space gains.
    return ILQRResult(
        xs=end.xs,
        us=squash(end.w, lo, hi),
        K=squash_derivative(end.w, lo, hi)[..., None] * end.K,
        w=end.w,
        cost=end.J,
        cost_history=end.hist,
        iterations=end.i,
        converged=end.status == 1,
        reg=end.reg,
    )
