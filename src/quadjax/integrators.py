"""Fixed-step integrators on structure-of-arrays state tuples.

Each integrator maps ``(xs, us, c, model, dt, forcing) -> xs_next`` where ``xs`` is a tuple
of state components, ``us`` the rotor inputs (held constant over the step, zero-order
hold), ``c`` the :class:`~quadjax.dynamics.Coefficients`, ``model`` the static switches
(:class:`~quadjax.dynamics.Model`) and ``forcing`` the wind and external wrench, also held
over the step. Quaternion renormalisation is
done by the caller (:func:`quadjax.step`), so the integrators stay textbook forms.

- ``euler``: explicit Euler, order 1.
- ``semi_implicit_euler``: symplectic Euler: velocities, body rates and rotor speeds are
  advanced first, then position and attitude with the *new* velocities; order 1, but far
  better energy behaviour than explicit Euler.
- ``rk4``: classical Runge-Kutta, order 4 (the default).
"""

from __future__ import annotations

from quadjax.dynamics import (
    NO_FORCING,
    Coefficients,
    Model,
    kinematics,
    kinetics,
    rhs_components,
    split_state,
)

__all__ = ["euler", "semi_implicit_euler", "rk4", "INTEGRATORS"]


def _axpy(a, xs, ys):
    """Componentwise ys + a * xs."""
    return tuple(y + a * x for x, y in zip(xs, ys, strict=True))


def euler(xs, us, c: Coefficients, model: Model, dt, forcing=NO_FORCING):
    """Explicit Euler step."""
    return _axpy(dt, rhs_components(xs, us, c, model, forcing), xs)


def semi_implicit_euler(xs, us, c: Coefficients, model: Model, dt, forcing=NO_FORCING):
    """Semi-implicit (symplectic) Euler: kinetics first, then kinematics with new rates."""
    p, q, v, w, rotor = split_state(xs, us.shape[-1] if model.motor_dynamics else 0)
    dv, dw, domega = kinetics(p, q, v, w, rotor, us, c, model, forcing)
    v1 = _axpy(dt, dv, v)
    w1 = _axpy(dt, dw, w)
    rotor1 = _axpy(dt, domega, rotor) if model.motor_dynamics else ()
    dp, dq = kinematics(q, v1, w1)
    return (*_axpy(dt, dp, p), *_axpy(dt, dq, q), *v1, *w1, *rotor1)


def rk4(xs, us, c: Coefficients, model: Model, dt, forcing=NO_FORCING):
    """Classical fourth-order Runge-Kutta step."""

    def f(s):
        return rhs_components(s, us, c, model, forcing)

    k1 = f(xs)
    k2 = f(_axpy(0.5 * dt, k1, xs))
    k3 = f(_axpy(0.5 * dt, k2, xs))
    k4 = f(_axpy(dt, k3, xs))
    return tuple(
        x + (dt / 6.0) * (a + 2.0 * b + 2.0 * cc + d)
        for x, a, b, cc, d in zip(xs, k1, k2, k3, k4, strict=True)
    )


INTEGRATORS = {"euler": euler, "semi_implicit_euler": semi_implicit_euler, "rk4": rk4}
