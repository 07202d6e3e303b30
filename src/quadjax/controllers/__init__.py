"""All of quadjax's control code: classical baselines, LQR, iLQR and MPC (pure JAX).

- :func:`geometric_control` — SE(3) tracking (Lee, Leok & McClamroch 2010), any layout.
- :func:`lqr_hover` / :func:`lqr_control` — infinite-horizon LQR about hover on the
  12-dimensional tangent-space error state.
- :func:`ilqr` — iterative LQR trajectory optimisation with rotor-speed limits.
- :func:`mpc` — receding-horizon iLQR closing the loop on the simulator.
- :mod:`quadjax.controllers.tangent` — the error-state coordinates they share.

Jacobians of the model: :func:`quadjax.linearize` (autodiff, continuous or discrete).
"""

from quadjax.controllers.baseline import (
    GeometricGains,
    LQRGains,
    error_state,
    geometric_control,
    geometric_wrench,
    lqr_control,
    lqr_hover,
    solve_dare,
)
from quadjax.controllers.ilqr import (
    ILQRResult,
    QuadraticCost,
    ilqr,
    make_solver,
    quadratic_cost,
    reference_states,
)
from quadjax.controllers.mpc import MPCResult, make_mpc, mpc

__all__ = [
    "GeometricGains",
    "ILQRResult",
    "LQRGains",
    "MPCResult",
    "QuadraticCost",
    "error_state",
    "geometric_control",
    "geometric_wrench",
    "ilqr",
    "lqr_control",
    "lqr_hover",
    "make_mpc",
    "make_solver",
    "mpc",
    "quadratic_cost",
    "reference_states",
    "solve_dare",
]
