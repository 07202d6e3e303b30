"""Model-predictive control: receding-horizon iLQR, warm-started, on the simulator."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from quadjax.controllers.ilqr import (
    QuadraticCost,
    check_problem,
    make_solver,
)
from quadjax.controllers.rotor_limits import rotor_limits, squash, unsquash
from quadjax.dynamics import hover_omega
from quadjax.params import QuadParams
from quadjax.schema import Count, check
from quadjax.sim import step as sim_step

__all__ = ["MPCResult", "make_mpc", "mpc"]


class MPCResult(NamedTuple):
    """A closed-loop MPC flight."""

    xs: jax.Array
    """Flown states (steps + 1, nx)."""
    us: jax.Array
    """Applied rotor speeds (steps, n), rad/s."""
    plan_cost: jax.Array
    """Cost of each step's plan (steps,)."""
    iterations: jax.Array
    """iLQR iterations each step used (steps,)."""


def make_mpc(
    params: QuadParams,
    horizon: int,
    dt: float,
    steps: int,
    cost: QuadraticCost | None = None,
    u_limits=None,
    iters: int = 2,
    *,
    plant: QuadParams | None = None,
    sim_substeps: int = 4,
    substeps: int = 1,
    warm_start: bool = True,
):
    """A jitted closed-loop flight ``run(x0, x_ref) -> MPCResult`` (vmap it for batches).

    Arguments as :func:`mpc`; validated once here.
    """
    check("steps", steps, Count)
    check("sim_substeps", sim_substeps, Count)
    plant = params if plant is None else plant
    lo, hi = rotor_limits(params, u_limits)
    solve = make_solver(params, horizon, dt, cost, u_limits, iters, substeps)
    n = params.num_rotors
    w0 = unsquash(jnp.broadcast_to(hover_omega(params), (horizon, n)), lo, hi)
    h = dt / sim_substeps

    def run(x0, x_ref):
        def body(carry, k):
            x, w = carry
            ref = jax.lax.dynamic_slice_in_dim(x_ref, k, horizon + 1)
            plan = solve(x, ref, w)
            u = squash(plan.w[0], lo, hi)
            for _ in range(sim_substeps):
                x = sim_step(x, u, plant, h)
            w_next = jnp.concatenate([plan.w[1:], plan.w[-1:]]) if warm_start else w0
            return (x, w_next), (x, u, plan.cost, plan.iterations)

        _, (xs, us, c, it) = jax.lax.scan(body, (x0, w0), jnp.arange(steps))
        return MPCResult(jnp.concatenate([x0[None], xs]), us, c, it)

    return jax.jit(run)


def mpc(
    x0,
    x_ref,
    params: QuadParams,
    horizon: int,
    dt: float,
    steps: int,
    cost: QuadraticCost | None = None,
    u_limits=None,
    iters: int = 2,
    *,
    plant: QuadParams | None = None,
    sim_substeps: int = 4,
    substeps: int = 1,
    warm_start: bool = True,
) -> MPCResult:
    """Fly ``steps`` control periods of receding-horizon iLQR from ``x0``.

    At each step the planner solves an iLQR problem over the next ``horizon`` knots of
    ``x_ref`` (``iters`` iterations, warm-started from the previous plan shifted by one
    knot), applies the first rotor command for ``dt`` on the simulator (``sim_substeps``
    RK4 steps, on ``plant`` physics if given, e.g. a mismatched vehicle) and re-plans.
    The whole closed loop is one jit-compiled ``lax.scan``, compiled anew by each call;
    :func:`make_mpc` gives the compiled function itself, to fly it again without
    recompiling or to vmap it over many flights.

    Args:
        x0: initial state (nx,).
        x_ref: reference states (steps + horizon + 1, nx), see ``reference_states``.
        params: the planner's model of the vehicle.
        horizon: knots per plan, as in :func:`ilqr`.
        dt: knot spacing, s, as in :func:`ilqr`.
        cost: the stage cost, as in :func:`ilqr`.
        u_limits: rotor-speed limits, as in :func:`ilqr`.
        iters: iLQR iterations per control period.
        substeps: RK4 steps per knot, as in :func:`ilqr`.
        steps: control periods to fly.

    Raises:
        ValueError: bad sizes or limits (as :func:`ilqr`), or ``x_ref`` too short.
    """
    # make_mpc validates steps, horizon, dt, limits and cost; then the flight's own inputs.
    run = make_mpc(
        params,
        horizon,
        dt,
        steps,
        cost,
        u_limits,
        iters,
        plant=plant,
        sim_substeps=sim_substeps,
        substeps=substeps,
        warm_start=warm_start,
    )
    x_ref = jnp.asarray(x_ref, params.mass.dtype)
    need = steps + horizon + 1
    if x_ref.ndim != 2 or x_ref.shape[0] != need:
        raise ValueError(
            f"x_ref: expected shape ({need}, {params.state_dim}) (steps + horizon + 1 "
            f"states), got {x_ref.shape}"
        )
    check_problem(x0, x_ref[: horizon + 1], params, horizon, dt, substeps)
    return run(jnp.asarray(x0, params.mass.dtype), x_ref)
