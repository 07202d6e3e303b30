"""Discrete-time simulation: one step, whole rollouts, multi-device rollouts, linearisation."""

from __future__ import annotations

import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.dynamics import (
    Forcing,
    batch_of,
    check_forcing,
    check_inputs,
    coefficients,
    dynamics,
    forcing_components,
    pack,
)
from quadjax.integrators import INTEGRATORS
from quadjax.params import QuadParams
from quadjax.rotations import unstack

__all__ = ["step", "step_guarded", "rollout", "rollout_sharded", "linearize", "METHODS"]

METHODS = tuple(INTEGRATORS)


def _integrator(method: str):
    try:
        return INTEGRATORS[method]
    except (KeyError, TypeError):
        raise ValueError(
            f"method: unknown integrator {method!r}; expected one of {METHODS}"
        ) from None


def _check_dt(dt) -> None:
    """Validate a concrete step length of any array type; a traced one passes through."""
    if isinstance(dt, jax.core.Tracer):
        return
    if not isinstance(dt, numbers.Real | np.ndarray | np.generic | jax.Array):
        raise ValueError(f"dt: expected a positive number of seconds, got {dt!r}")
    arr = np.asarray(dt)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise ValueError(f"dt: expected a positive real number of seconds, got {dt!r}")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise ValueError(f"dt: time step must be finite and > 0 s, got {arr.tolist()}")


def _renormalise(xs: tuple) -> tuple:
    """Project the quaternion components (indices 3..6) back onto the unit sphere."""
    q = xs[3:7]
    inv = jax.lax.rsqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (*xs[:3], *(c * inv for c in q), *xs[7:])


def step(
    x,
    u,
    params: QuadParams,
    dt,
    method: str = "rk4",
    *,
    wind=None,
    ext_force=None,
    ext_torque=None,
):
    """Advance the state by one step of length ``dt`` with the input held constant.

    Args:
        x: state (..., 13) (or (..., 13 + n) with motor dynamics).
        u: rotor speeds (..., n), rad/s.
        params: :class:`QuadParams`, batch shape broadcasting with x and u.
        dt: step length, s (> 0; may be a traced array).
        method: "euler", "semi_implicit_euler" or "rk4".
        wind: air velocity (..., 3), world frame, m/s, held over the step (None: still).
        ext_force: force (..., 3) at the centre of mass, world frame, N, held.
        ext_torque: torque (..., 3), body frame, N m, held.

    Returns:
        The next state, quaternion renormalised.
    """
    integrator = _integrator(method)
    _check_dt(dt)
    x = jnp.asarray(x)
    u = jnp.asarray(u)
    check_inputs(x, u, params)
    check_forcing(batch_of(x, u, params), wind=wind, ext_force=ext_force, ext_torque=ext_torque)
    c = coefficients(params)
    forcing = forcing_components(wind, ext_force, ext_torque, x.dtype)
    xs = integrator(unstack(x), u, c, params.model_terms, dt, forcing)
    return pack(_renormalise(xs))


def step_guarded(x, u, params: QuadParams, dt, method: str = "rk4"):
    """:func:`step` that keeps one diverged drone from poisoning batched gradients.

    A drone whose next state would be non-finite keeps its current state (it is frozen)
    and passes no gradient to its input or to the parameters (shared or its own); its
    state's cotangent passes through unchanged, as for the identity it now is. Healthy
    drones step and differentiate exactly as with :func:`step`. Without the guard, a
    NaN drone makes the gradient with respect to a shared parameter NaN even when the
    loss uses only the other drones (``0 * NaN`` in the backward pass).

    Reverse mode only (a ``jax.custom_vjp``); ``jax.jacfwd`` needs :func:`step`. Batch
    shapes as :func:`step`.
    """
    _integrator(method)
    _check_dt(dt)
    x = jnp.asarray(x)
    u = jnp.asarray(u)
    check_inputs(x, u, params)
    pb = params.batch_shape
    batch = jnp.broadcast_shapes(x.shape[:-1], u.shape[:-1], pb)
    size = math.prod(batch)
    xb = jnp.broadcast_to(x, batch + x.shape[-1:]).reshape(size, x.shape[-1])
    ub = jnp.broadcast_to(u, batch + u.shape[-1:]).reshape(size, u.shape[-1])
    if pb:
        params = jax.tree_util.tree_map(
            lambda a: jnp.broadcast_to(a, batch + a.shape[len(pb) :]).reshape(
                (size,) + a.shape[len(pb) :]
            ),
            params,
        )
    out = _guarded(method, not pb)(xb, ub, params, jnp.asarray(dt))
    return out.reshape(batch + x.shape[-1:])


def _guarded(method: str, shared: bool):
    """The custom-VJP core of :func:`step_guarded` on flat (N, nx) / (N, n) batches."""
    p_axis = None if shared else 0

    def one(x, u, p, dt):
        return step(x, u, p, dt, method)

    def forward(x, u, p, dt):
        nxt = jax.vmap(one, in_axes=(0, 0, p_axis, None))(x, u, p, dt)
        ok = jnp.all(jnp.isfinite(nxt), axis=-1)
        return jnp.where(ok[:, None], nxt, x), ok

    @jax.custom_vjp
    def guarded(x, u, p, dt):
        return forward(x, u, p, dt)[0]

    def fwd(x, u, p, dt):
        out, ok = forward(x, u, p, dt)
        return out, (x, u, p, dt, ok)

    def bwd(res, g):
        x, u, p, dt, ok = res

        def per_drone(x1, u1, p1, g1):
            _, vjp = jax.vjp(lambda a, b, c: one(a, b, c, dt), x1, u1, p1)
            return vjp(g1)

        cx, cu, cp = jax.vmap(per_drone, in_axes=(0, 0, p_axis, 0))(x, u, p, g)
        cx = jnp.where(ok[:, None], cx, g)  # a frozen drone is the identity
        cu = jnp.where(ok[:, None], cu, 0.0)

        def zero_frozen(c):
            c = jnp.where(ok.reshape((-1,) + (1,) * (c.ndim - 1)), c, 0.0)
            return c.sum(axis=0) if shared else c

        cp = jax.tree_util.tree_map(zero_frozen, cp)
        return cx, cu, cp, jnp.zeros_like(dt)

    guarded.defvjp(fwd, bwd)
    return guarded


def _flat_batch(leaf, batch_shape, size):
    """Broadcast a coefficient to the rollout batch and flatten it (scalars stay scalars)."""
    if jnp.ndim(leaf) == 0:
        return leaf
    return jnp.broadcast_to(leaf, batch_shape).reshape(size)


def _rollout_forcing(batch, T, size, dtype, **fields):
    """Forcing for a rollout: per step ``(T, *batch, 3)`` or constant ``(..., 3)``.

    Returns ``(constant, per_step)``: a :class:`Forcing` of flat (size,) components (or
    scalars) closed over by the scan, and a dict of (T, size) components scanned over.
    """
    constant, per_step = {}, {}
    for name, value in fields.items():
        if value is None:
            constant[name] = None
            continue
        value = jnp.asarray(value, dtype)
        if value.ndim == len(batch) + 2:  # one row per step
            if value.shape[0] != T:
                raise ValueError(
                    f"{name}: per-step values need {T} rows (one per input), got {value.shape}"
                )
            check_forcing(batch, **{name: value[0]})
            flat = jnp.broadcast_to(value, (T, *batch, 3)).reshape(T, size, 3)
            per_step[name] = tuple(flat[..., k] for k in range(3))
            constant[name] = None
        else:
            check_forcing(batch, **{name: value})
            flat = jnp.broadcast_to(value, (*batch, 3)).reshape(size, 3)
            constant[name] = tuple(flat[:, k] for k in range(3))
    return Forcing(**constant), per_step


def rollout(
    x0,
    us,
    params: QuadParams,
    dt,
    method: str = "rk4",
    *,
    trajectory: bool = True,
    wind=None,
    ext_force=None,
    ext_torque=None,
):
    """Simulate an input sequence with ``lax.scan`` and return every visited state.

    Internally the batch is laid out last (structure of arrays: one contiguous array per
    state component), which lets XLA fuse a whole step over all drones into one loop.

    Args:
        x0: initial states (..., 13) with any batch shape.
        us: inputs (T, ..., n): one row of rotor speeds per step (rad/s).
        params: :class:`QuadParams`, one set or a batch broadcasting with x0's batch.
        dt: step length, s.
        method: "euler", "semi_implicit_euler" or "rk4".
        trajectory: if False, return only the final state (..., 13): same computation
            without writing T states to memory (faster for large batches).
        wind: air velocity, world frame, m/s: per step ``(T, *batch, 3)`` (the full
            batch shape after time) or constant ``(..., 3)``; None: still air.
        ext_force: force at the centre of mass, world frame, N; shapes as ``wind``.
        ext_torque: torque, body frame, N m; shapes as ``wind``.

    Returns:
        States after each step, shape (T, ..., 13) (x0 itself is not included), or the
        final state when ``trajectory`` is False.
    """
    integrator = _integrator(method)
    _check_dt(dt)
    x0 = jnp.asarray(x0)
    us = jnp.asarray(us)
    if us.ndim < 2:
        raise ValueError(f"us: expected shape (T, ..., n), got {us.shape}")
    check_inputs(x0, jnp.zeros(us.shape[1:], us.dtype), params)
    T, n, nx = us.shape[0], us.shape[-1], x0.shape[-1]
    batch = jnp.broadcast_shapes(x0.shape[:-1], us.shape[1:-1], params.batch_shape)
    size = math.prod(batch)
    # Promote as step does (so the scan carry keeps one dtype): x0, us, dt, parameters.
    dtype = jnp.result_type(x0, us, params.mass, dt)
    x0, us = x0.astype(dtype), us.astype(dtype)
    if T == 0:  # no steps: no states visited (or the initial state as the final one)
        x0 = jnp.broadcast_to(x0, batch + (nx,))
        return x0 if not trajectory else jnp.zeros((0,) + batch + (nx,), dtype)
    xs0 = tuple(jnp.broadcast_to(x0, batch + (nx,)).reshape(size, nx).T)
    us = jnp.broadcast_to(us, (T,) + batch + (n,)).reshape(T, size, n)
    c = jax.tree_util.tree_map(lambda a: _flat_batch(a, batch, size), coefficients(params))
    model = params.model_terms
    constant, per_step = _rollout_forcing(
        batch, T, size, dtype, wind=wind, ext_force=ext_force, ext_torque=ext_torque
    )

    def body(xs, inputs):
        u_t, f_t = inputs
        forcing = constant._replace(**f_t)
        xs = _renormalise(integrator(xs, u_t, c, model, dt, forcing))
        # Written straight into the (T, batch, state) layout: no transpose pass at the end.
        return xs, (jnp.stack(xs, axis=-1) if trajectory else None)

    final, traj = jax.lax.scan(body, xs0, (us, per_step))
    if not trajectory:
        return jnp.stack(final, axis=-1).reshape(batch + (nx,))
    return traj.reshape((T,) + batch + (nx,))


def rollout_sharded(
    x0, us, params: QuadParams, dt, method: str = "rk4", *, trajectory: bool = True, devices=None
):
    """:func:`rollout` with the drone batch split across devices (``jax.sharding``).

    The first batch axis of ``x0`` (and of ``us`` after time, and of batched params) is
    sharded over a 1-D mesh of ``devices`` (default: all local devices); the result is
    sharded the same way. Its length must be divisible by the number of devices.
    """
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    devices = list(jax.local_devices() if devices is None else devices)
    x0 = jnp.asarray(x0)
    us = jnp.asarray(us)
    if x0.ndim < 2:
        raise ValueError(f"x0: needs a batch axis to shard, got shape {x0.shape}")
    if x0.shape[0] % len(devices):
        raise ValueError(
            f"x0: batch of {x0.shape[0]} drones does not split evenly over {len(devices)} devices"
        )
    mesh = Mesh(np.asarray(devices), ("batch",))

    def shard(a, spec):
        return jax.device_put(a, NamedSharding(mesh, spec))

    x0 = shard(x0, P("batch"))
    us = shard(us, P(None, "batch"))
    nb = len(params.batch_shape)
    params = jax.tree_util.tree_map(
        lambda a: shard(a, P("batch") if nb and jnp.ndim(a) >= 1 else P()), params
    )
    fn = jax.jit(rollout, static_argnames=("method", "trajectory"))
    return fn(x0, us, params, dt, method=method, trajectory=trajectory)


def linearize(x, u, params: QuadParams, dt=None, method: str = "rk4"):
    """Jacobians (A, B) of the model about (x, u), by forward-mode autodiff.

    Continuous time (``dt=None``): A = df/dx, B = df/du of :func:`dynamics`. Discrete time:
    A = dx'/dx, B = dx'/du of :func:`step`. Batch dimensions of x and u are mapped over.

    Returns:
        A with shape (..., nx, nx) and B with shape (..., nx, n).
    """
    x = jnp.asarray(x)
    u = jnp.asarray(u)
    check_inputs(x, u, params)
    if params.batch_shape:
        raise ValueError("params: linearize takes one parameter set; vmap it for a batch")
    if dt is None:

        def f(x_, u_):
            return dynamics(x_, u_, params)
    else:
        _check_dt(dt)

        def f(x_, u_):
            return step(x_, u_, params, dt, method)

    jac = jnp.vectorize(
        lambda x_, u_: (jax.jacfwd(f, 0)(x_, u_), jax.jacfwd(f, 1)(x_, u_)),
        signature="(a),(b)->(a,a),(a,b)",
    )
    return jac(x, u)
