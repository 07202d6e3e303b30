"""Fit physical parameters to a flight log by gradient descent through the model (optax).

Method: filtered equation error. Over each sampling interval the rotor speeds are held, so
the measured change of body velocity and body rates (and rotor speeds, if logged) divided
by dt is matched by ``quadjax.dynamics`` at the interval's midpoint state; both sequences
are smoothed by the same Savitzky-Golay filter (noise reduction, no lag between them).
The loss is the mean squared difference, each group of rows (velocity, rates, rotor
speeds) scaled by the largest spread of its measured derivatives. Parameters are
optimised as logarithms (positivity, and relative steps for values from 1e-10 to 1) with
L-BFGS (optax, zoom line search), in float64.

Why this and not multiple shooting: the loss needs no integration and no nuisance
initial states per window, is nearly quadratic in log-parameters (L-BFGS converges in
tens of iterations), and the smoothing makes 200 Hz data with realistic noise fit to well
under 1 %. The kinematic rows (position, attitude) carry no parameters and are left out.

Uncertainty: Gauss-Newton / Fisher information of the residuals, computed on samples one
filter window apart (nearly independent), gives a relative standard deviation per
parameter. Directions of the information matrix with a large standard deviation are
reported as non-identifiable combinations (e.g. yaw motion alone fixes only
k_drag / Izz).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from typing import Annotated, Any, NamedTuple

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
from pydantic import Field

from quadjax.dynamics import dynamics
from quadjax.params import QuadParams
from quadjax.schema import Count, Positive, check
from quadjax.sysid.data import Flight, check_flight

__all__ = [
    "FITTABLE",
    "FitReport",
    "IdentifiabilityWarning",
    "fit",
    "loss_function",
    "savgol_kernels",
]

FITTABLE = (
    "k_thrust",
    "k_drag",
    "inertia",
    "mass",
    "rotor_inertia",
    "motor_tau",
    "motor_tau_down",
    "rotor_drag",
    "parasitic_drag",
    "k_flap",
    "k_lift",
    "products_of_inertia",
)
SIGNED = ("products_of_inertia",)
"""Fitted linearly, in units of the guess's mean principal moment (they change sign);
every other parameter is fitted as its logarithm."""
AERO_FITTABLE = ("rotor_drag", "parasitic_drag", "k_flap", "k_lift")
"""Aerodynamic coefficients: fitted in the model with ``aero`` on (params0's)."""
ABSURD_LOSS = 0.5
"""A final loss above this (residuals half the spread of the measured derivatives, or
more) means the model does not explain the data: the fit is not usable."""
ABSURD_RATIO = 1e3
"""A fitted value more than this factor from its initial guess is not believed."""
_NAMES = {
    "inertia": ("Ixx", "Iyy", "Izz"),
    "rotor_drag": ("k_d", "k_z"),
    "parasitic_drag": ("c_Dx", "c_Dy", "c_Dz"),
    "products_of_inertia": ("Ixy", "Ixz", "Iyz"),
}


class IdentifiabilityWarning(UserWarning):
    """The data do not determine a parameter, or only a combination of parameters."""


@dataclasses.dataclass
class FitReport:
    """What :func:`fit` did and how well the data determine the result."""

    fitted: dict[str, Any]
    """Fitted values (floats; inertia as [Ixx, Iyy, Izz])."""
    initial: dict[str, Any]
    """Initial guesses, same layout."""
    relative_change: dict[str, Any]
    """fitted / initial - 1 (products of inertia: their change over the mean principal
    moment)."""
    relative_std: dict[str, Any]
    """1-sigma relative uncertainty from the Fisher information (log-parameter space;
    products of inertia: over the mean principal moment);
    ``None`` where the data do not determine the parameter on its own."""
    identifiable: dict[str, Any]
    """Per parameter (a list for inertia): ``"yes"``; ``"combination"`` (the data fix it
    only together with others, see ``warnings``; the fitted value is kept); or ``"no"``
    (no information, or an absurd value: it keeps its initial guess)."""
    initial_loss: float
    final_loss: float
    iterations: int
    converged: bool
    message: str
    wall_time_s: float
    samples_used: int
    samples_dropped: int
    """Rows with non-finite values, and samples whose filter window touches them."""
    warnings: list[str] = dataclasses.field(default_factory=list)
    loss_history: list[float] = dataclasses.field(default_factory=list)
    """Loss at the initial guess and after every iteration."""
    param_history: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    """Parameter values at the initial guess and after every iteration."""
    method: str = "savitzky-golay equation error, L-BFGS on log-parameters"

    @property
    def usable(self) -> bool:
        """Whether the result may be used.

        True when the model explains the data and at least one parameter was identified
        (the CLI refuses to write anything else).
        """
        flat = []
        for st in self.identifiable.values():
            flat += st if isinstance(st, list) else [st]
        return self.final_loss <= ABSURD_LOSS and any(v != "no" for v in flat)

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python view (JSON-serialisable)."""
        return dataclasses.asdict(self)


def savgol_kernels(half_window: int, order: int, dt: float):
    """Savitzky-Golay smoothing and first-derivative kernels (2k+1 taps, centred).

    ``scipy.signal.savgol_coeffs`` in dot-product order: ``kernel @ window`` with the
    window's samples from ``-k`` to ``k``.
    """
    from scipy.signal import savgol_coeffs

    taps = 2 * half_window + 1
    smooth = savgol_coeffs(taps, order, use="dot")
    return smooth, savgol_coeffs(taps, order, deriv=1, delta=dt, use="dot")


def _filter(cols, kernel):
    """Centred FIR filter of each column of (T, m) -> (T, m) ('same' length), in JAX."""
    kern = jnp.asarray(kernel[::-1], dtype=cols.dtype)
    return jax.vmap(lambda c: jnp.convolve(c, kern, mode="same"), in_axes=1, out_axes=1)(cols)


def _inertia_scale(params0: QuadParams) -> float:
    """The unit of the signed (product-of-inertia) parameters: the mean principal moment."""
    return float(np.mean(np.asarray(params0.inertia, dtype=np.float64)))


def _value(name, theta_k, scale):
    """A parameter's value from its fit coordinate (log, or linear for ``SIGNED``)."""
    return theta_k * scale if name in SIGNED else jnp.exp(theta_k)


def _unpack(theta: dict, params0: QuadParams, scale: float) -> QuadParams:
    return params0.replace(**{k: _value(k, v, scale) for k, v in theta.items()})


def _labels(fit_names):
    out = []
    for name in fit_names:
        out += list(_NAMES.get(name, (name,)))
    return out


def _as_py(theta, fit_names, scale=1.0):
    out = {}
    for k in fit_names:
        v = np.asarray(theta[k], dtype=np.float64)
        out[k] = (v * scale if k in SIGNED else np.exp(v)).tolist()
    return out


def fit(
    t,
    xs,
    us,
    params0: QuadParams,
    fit: tuple[str, ...] = ("k_thrust", "k_drag", "inertia"),
    **kwargs: Any,
) -> tuple[QuadParams, FitReport]:
    """Identify physical parameters from a flight log.

    Args:
        t: (T,) sample times, s, uniform.
        xs: (T, 13) logged states ([p, q_wxyz, v_body, w_body]), or (T, 13 + n) with
            measured rotor speeds (needed to fit ``motor_tau``).
        us: (T, n) rotor speeds (commands with motor dynamics), rad/s, held between samples.
        params0: initial guess; parameters not in ``fit`` are taken as known.
        fit: names among ``FITTABLE`` ("inertia" = the three diagonal entries; the
            aerodynamic ``rotor_drag``, ``parasitic_drag``, ``k_flap``, ``k_lift`` need
            params0 with ``aero`` on and guesses > 0).
        **kwargs: ``half_window`` (Savitzky-Golay half window in samples, default ~40 ms),
            ``poly_order`` (3), ``max_iter`` (200), ``tol`` (1e-12: stop when the loss
            changes by less than this, relative, over 5 iterations), ``warn`` (True: emit
            :class:`IdentifiabilityWarning` for poorly determined directions), ``wind``
            (the known wind during the flight, world frame, m/s: (T, 3) per sample or
            (3,) constant). The method is deterministic.

    The fit always runs in float64 (weakly identified directions move the loss by less
    than float32 resolves); the returned parameters have ``params0``'s dtype.

    Returns:
        ``(params, report)``: the fitted :class:`QuadParams` and a :class:`FitReport`.

    Raises:
        ValueError: bad data (see :func:`quadjax.sysid.check_flight`), unknown names in
            ``fit``, a guess of 0 for a fitted parameter, or data that do not fit params0.
    """
    unknown_kw = set(kwargs) - {"half_window", "poly_order", "max_iter", "tol", "warn", "wind"}
    if unknown_kw:
        raise ValueError(f"fit: unknown options {sorted(unknown_kw)}")
    _check_options(**kwargs)
    if not isinstance(params0, QuadParams):
        raise ValueError(f"params0: expected QuadParams, got {type(params0).__name__}")
    try:
        params0.validate()
    except ValueError as err:
        raise ValueError(f"params0.{err}") from None
    dtype = params0.mass.dtype
    with jax.enable_x64(True):
        p64 = jax.tree_util.tree_map(lambda a: jnp.asarray(np.asarray(a), jnp.float64), params0)
        fitted, report = _fit64(t, xs, us, p64, fit, **kwargs)
        fitted = jax.tree_util.tree_map(np.asarray, fitted)
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), fitted), report


def _check_options(half_window=None, poly_order=3, max_iter=200, tol=1e-12, warn=True, wind=None):
    """Validate :func:`fit`'s keyword options, naming the bad one."""
    check("half_window", half_window, Annotated[int, Field(ge=1, le=10_000)] | None)
    check("poly_order", poly_order, Annotated[int, Field(ge=1, le=6)])
    if half_window is not None and 2 * half_window + 1 <= poly_order:
        raise ValueError(f"half_window: {half_window} is too short for poly_order {poly_order}")
    check("max_iter", max_iter, Count)
    check("tol", tol, Positive)
    check("warn", warn, bool)


class _Data(NamedTuple):
    """The arrays a fit's loss reads: arguments of its compiled solver, not constants."""

    X: Any
    """(T-1, 13 [+ n]) interval midpoint states."""
    W: Any
    """(T-1, 3) known wind at the midpoints, m/s, or None."""
    measured: Any
    """(T-1, rows) filtered measured derivatives."""
    weight: Any
    """(T-1, rows) 1 / scale per row, 0 on unusable intervals."""
    smooth: Any
    """The Savitzky-Golay smoothing kernel."""
    scale: Any
    """The unit of the signed parameters (:func:`_inertia_scale`)."""
    count: Any
    """Usable intervals times rows: the mean's denominator."""


def _residuals(theta, params0: QuadParams, data: _Data, U, rows: tuple):
    """Weighted equation-error residuals (T-1, rows) of log-parameters ``theta``."""
    p = _unpack(theta, params0, data.scale)
    model = dynamics(data.X, U, p, wind=data.W)[:, list(rows)]
    return (data.measured - _filter(model, data.smooth)) * data.weight


@functools.partial(jax.jit, static_argnames=("rows",))
def _loss(theta, params0: QuadParams, data: _Data, U, rows: tuple):
    """The mean squared residual (jitted: the optimiser traces it once, not per use)."""
    r = _residuals(theta, params0, data, U, rows)
    return jnp.sum(r * r) / data.count


class _Problem(NamedTuple):
    flight: Flight
    fit: tuple
    params0: QuadParams
    data: _Data
    U: Any
    """(T-1, n) the held rotor inputs per interval."""
    theta0: dict
    mask: np.ndarray
    rows: tuple
    noise_kernel: np.ndarray
    n_used: int
    scale: float
    """The unit of the signed parameters (:func:`_inertia_scale`)."""

    @property
    def weight(self):
        return self.data.weight

    def residuals(self, theta):
        return _residuals(theta, self.params0, self.data, self.U, self.rows)

    def loss(self, theta):
        return _loss(theta, self.params0, self.data, self.U, self.rows)


def _check_fit(flight: Flight, fit, params0: QuadParams):
    """The names to fit and the model to fit them in: ``(fit, params0, rotor_states)``."""
    fit = tuple(fit)
    unknown = [f for f in fit if f not in FITTABLE]
    if unknown or not fit or len(set(fit)) != len(fit):
        raise ValueError(
            f"fit: unknown or repeated names {unknown or list(fit)}; choose from {FITTABLE}"
        )
    if params0.batch_shape:
        raise ValueError("params0: give one parameter set")
    n = params0.num_rotors
    if flight.us.shape[1] != n:
        raise ValueError(f"us: {flight.us.shape[1]} rotor columns but params0 has {n} rotors")
    rotor_states = flight.xs.shape[1] == 13 + n
    for name in ("motor_tau", "motor_tau_down"):
        if name in fit and not rotor_states:
            raise ValueError(f"fit: {name} needs logged rotor speeds (xs with 13 + n columns)")
    params0 = dataclasses.replace(params0, motor_dynamics=rotor_states)
    if "motor_tau_down" in fit and params0.motor_tau_down is None:
        raise ValueError(
            "motor_tau_down: params0 has symmetric motors (no fall time constant); give "
            "a guess, e.g. QuadParams.create(..., motor_tau_down=...)"
        )
    aero = [f for f in fit if f in AERO_FITTABLE]
    if aero and not params0.aero:
        raise ValueError(
            f"{aero[0]}: fitting an aerodynamic coefficient needs params0 with aero on "
            "(QuadParams.create(..., aero=True) or nonzero guesses)"
        )
    if "products_of_inertia" in fit and not params0.full_inertia:
        raise ValueError(
            "products_of_inertia: fitting them needs params0 with full_inertia on "
            "(QuadParams.create(..., full_inertia=True) or a 3x3 inertia)"
        )
    for name in fit:
        if name in SIGNED:
            continue
        if not np.all(np.asarray(getattr(params0, name)) > 0):
            raise ValueError(f"{name}: the initial guess must be > 0 to be fitted")
    return fit, params0, rotor_states


def _usable_intervals(flight: Flight, k: int, n_fit: int) -> np.ndarray:
    """Sampling intervals whose whole filter window holds finite samples (a mask)."""
    bad = ~flight.valid
    bad_iv = bad[:-1] | bad[1:]
    window_bad = np.convolve(bad_iv.astype(float), np.ones(2 * k + 1), mode="same") > 0
    mask = ~window_bad
    mask[:k] = False
    mask[-k:] = False
    if mask.sum() < 10 * n_fit:
        raise ValueError(f"xs: only {mask.sum()} usable samples after dropping non-finite rows")
    return mask


def _interval_data(flight: Flight, rows):
    """Midpoint states, held inputs and measured (unfiltered) derivatives per interval.

    Rotor speeds are held over an interval, so the exact state change over it is
    matched by the model at the interval midpoint (a model evaluated at the samples
    would pair each state with the wrong half of the input's zero-order hold and bias
    weakly identified parameters).
    """
    x_clean = np.where(flight.valid[:, None], flight.xs, 0.0)
    x_clean[~flight.valid, 3] = 1.0  # a harmless unit quaternion in dropped rows
    x_mid = 0.5 * (x_clean[:-1] + x_clean[1:])
    x_mid[:, 3:7] /= np.linalg.norm(x_mid[:, 3:7], axis=1, keepdims=True)
    u_clean = np.where(flight.valid[:, None], flight.us, 0.0)
    diffs = np.diff(x_clean[:, rows], axis=0) / flight.dt
    return x_mid, u_clean[:-1], diffs


def _row_weights(measured, mask, n: int, rotor_states: bool):
    """1 / scale per residual row, 0 on unusable intervals: (T-1, rows).

    One scale per group of rows (velocity, rates, rotor speeds): the largest spread of the
    measured derivative in the group, so an axis the flight did not excite is not blown
    up into a well-determined one. A floor per group (m/s^2, rad/s^2, rad/s^2) keeps a
    group the flight did not move at all (e.g. rates in pure hover) from blowing
    rounding noise up into "information".
    """
    spread = np.std(np.where(mask[:, None], measured, 0.0), axis=0)
    groups = [slice(0, 3), slice(3, 6)] + ([slice(6, 6 + n)] if rotor_states else [])
    floors = (1e-3, 1e-2, 1.0)
    scale = np.concatenate(
        [
            np.full(g.stop - g.start, max(spread[g].max(), floor))
            for g, floor in zip(groups, floors, strict=False)
        ]
    )
    return mask[:, None] / scale[None, :]


def _interval_wind(wind, n_samples: int, dtype):
    """The known wind at each interval's midpoint, (T-1, 3), or None."""
    if wind is None:
        return None
    w = np.asarray(wind, dtype=np.float64)
    if w.shape == (3,):
        w = np.broadcast_to(w, (n_samples, 3))
    if w.shape != (n_samples, 3) or not np.all(np.isfinite(w)):
        raise ValueError(
            f"wind: expected finite (3,) or ({n_samples}, 3) m/s (world frame), got {w.shape}"
        )
    return jnp.asarray(0.5 * (w[:-1] + w[1:]), dtype)


def _setup(t, xs, us, params0, fit, half_window, poly_order, wind=None) -> _Problem:
    """Validate inputs and build the (jit-able) residual and loss of the fit."""
    flight = t if isinstance(t, Flight) else check_flight(t, xs, us)
    fit, params0, rotor_states = _check_fit(flight, fit, params0)
    n, dt, dtype = params0.num_rotors, flight.dt, params0.mass.dtype
    k = half_window if half_window is not None else max(3, int(round(0.04 / dt)))
    if 2 * k + 1 > len(flight.t) // 4:
        raise ValueError(f"half_window: {k} samples is too long for {len(flight.t)} samples")
    smooth, _ = savgol_kernels(k, poly_order, dt)
    # The measurement noise reaches the residual through (smoothing * first difference).
    noise_kernel = np.convolve(smooth, [1.0, -1.0]) / dt
    mask = _usable_intervals(flight, k, len(fit))
    rows = tuple(range(7, 13)) + (tuple(range(13, 13 + n)) if rotor_states else ())
    X, U, diffs = _interval_data(flight, list(rows))
    W = _interval_wind(wind, len(flight.t), dtype)
    measured = np.stack([np.convolve(c, smooth[::-1], mode="same") for c in diffs.T], axis=1)
    weight = _row_weights(measured, mask, n, rotor_states)
    n_used = int(mask.sum())
    scale = _inertia_scale(params0)
    data = _Data(*(
        None if a is None else jnp.asarray(a, dtype)
        for a in (X, W, measured, weight, smooth, scale, n_used * len(rows))
    ))  # fmt: skip
    U = jnp.asarray(U, dtype)
    theta0 = {
        name: jnp.asarray(getattr(params0, name), dtype) / scale
        if name in SIGNED
        else jnp.log(jnp.asarray(getattr(params0, name), dtype))
        for name in fit
    }
    return _Problem(flight, fit, params0, data, U, theta0, mask, rows, noise_kernel, n_used, scale)


def loss_function(
    t, xs, us, params0, fit=("k_thrust", "k_drag", "inertia"), half_window=None, poly_order=3
):
    """The fit's loss as a function of log-parameters, and the initial log-parameters.

    ``loss(theta)`` with ``theta = {name: log(value)}``: for gradient checks, custom
    optimisers or plotting the loss landscape. Same validation as :func:`fit`.
    """
    prob = _setup(t, xs, us, params0, tuple(fit), half_window, poly_order)
    return prob.loss, prob.theta0


class _Optimum(NamedTuple):
    """What the optimiser found."""

    theta: dict
    initial_loss: float
    final_loss: float
    history: list
    param_history: list
    iterations: int
    converged: bool
    message: str
    wall_s: float


_RUNNING, _DIVERGED, _CONVERGED, _VANISHED = 0, 1, 2, 3
_MESSAGES = {
    _RUNNING: "iteration limit reached",
    _DIVERGED: "diverged: the loss or parameters became non-finite; best iterate kept",
    _CONVERGED: "loss converged",
    _VANISHED: "gradient vanished",
}


def _lbfgs(theta0, params0, data: _Data, U, tol, rows: tuple, max_iter: int):
    """L-BFGS (optax) on the log-parameters in one ``lax.while_loop``; keeps the best iterate.

    Stops when the loss changes by at most ``tol`` (relative) over 5 iterations, when the
    gradient vanishes, when the loss or the parameters become non-finite (that step is
    dropped), or after ``max_iter`` iterations. Returns the best iterate's flat
    parameters and loss, the initial loss, the histories (``max_iter + 1`` rows, NaN past
    the last), the iteration count and the stop reason.
    """

    def loss(theta):
        return _loss(theta, params0, data, U, rows)

    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(loss)
    flat0, unravel = jax.flatten_util.ravel_pytree(theta0)
    dtype = flat0.dtype
    initial = loss(theta0)
    hist = jnp.full(max_iter + 1, jnp.nan, dtype).at[0].set(initial)
    phist = jnp.full((max_iter + 1, flat0.size), jnp.nan, dtype).at[0].set(flat0)

    def running(c):
        return (c["status"] == _RUNNING) & (c["it"] < max_iter)

    def body(c):
        theta, state = unravel(c["flat"]), c["state"]
        value, grad = value_and_grad(theta, state=state)
        updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
        new = jax.flatten_util.ravel_pytree(optax.apply_updates(theta, updates))[0]
        bad = ~jnp.isfinite(value) | ~jnp.all(jnp.isfinite(new))
        better = ~bad & (value < c["best"])
        it = c["it"] + 1
        hist = c["hist"].at[it].set(jnp.where(bad, jnp.nan, value))
        changed = jnp.abs(hist[jnp.maximum(it - 5, 0)] - value) <= tol * jnp.maximum(value, 1e-30)
        status = jnp.where(
            bad,
            _DIVERGED,
            jnp.where((it >= 6) & changed, _CONVERGED, jnp.where(
                optax.tree.norm(grad) < 1e-12, _VANISHED, _RUNNING
            )),
        )  # fmt: skip
        return {
            "it": it,
            "flat": jnp.where(bad, c["flat"], new),
            "state": state,
            "best": jnp.where(better, value, c["best"]),
            "best_flat": jnp.where(better, c["flat"], c["best_flat"]),
            "hist": hist,
            "phist": c["phist"].at[it].set(jnp.where(bad, jnp.nan, new)),
            "status": status,
        }

    carry = {
        "it": jnp.asarray(0),
        "flat": flat0,
        "state": opt.init(theta0),
        "best": initial,
        "best_flat": flat0,
        "hist": hist,
        "phist": phist,
        "status": jnp.asarray(_RUNNING),
    }
    c = jax.lax.while_loop(running, body, carry)
    last = loss(unravel(c["flat"]))  # the last iterate, whose loss no step evaluated
    take = jnp.isfinite(last) & (last < c["best"])
    return {
        "flat": jnp.where(take, c["flat"], c["best_flat"]),
        "final_loss": jnp.where(take, last, c["best"]),
        "initial_loss": initial,
        "history": c["hist"],
        "param_history": c["phist"],
        "iterations": c["it"],
        "status": c["status"],
    }


@functools.lru_cache(maxsize=16)
def _solver(rows: tuple, max_iter: int):
    """The compiled :func:`_lbfgs`: one compile per problem layout, the data as arguments.

    Fits of logs of one length and one set of names (a latency search's candidates, a
    batch of flights) reuse it instead of compiling their own optimiser.
    """
    return jax.jit(functools.partial(_lbfgs, rows=rows, max_iter=max_iter))


def _optimize(prob: _Problem, max_iter: int, tol: float) -> _Optimum:
    """L-BFGS (optax) on the log-parameters; keeps the best iterate."""
    t0 = time.perf_counter()
    solve = _solver(prob.rows, max_iter)
    out = solve(prob.theta0, prob.params0, prob.data, prob.U, jnp.asarray(tol, prob.U.dtype))
    out = jax.tree_util.tree_map(np.asarray, out)
    unravel = jax.flatten_util.ravel_pytree(prob.theta0)[1]
    status, iterations = int(out["status"]), int(out["iterations"])
    n_hist = iterations + (0 if status == _DIVERGED else 1)
    history = [float(v) for v in out["history"][:n_hist]]
    param_history = [
        _as_py(unravel(jnp.asarray(f)), prob.fit, prob.scale)
        for f in out["param_history"][:n_hist]
    ]
    initial_loss, final_loss = float(out["initial_loss"]), float(out["final_loss"])
    converged = status in (_CONVERGED, _VANISHED)
    message = _MESSAGES[status]
    if final_loss > initial_loss:
        converged, message = False, "diverged: no iterate improved on the initial guess"
    return _Optimum(
        unravel(jnp.asarray(out["flat"])), initial_loss, final_loss, history, param_history,
        iterations, converged, message, time.perf_counter() - t0,
    )  # fmt: skip


@functools.partial(jax.jit, static_argnames=("rows",))
def _residuals_and_jacobian(theta, params0, data: _Data, U, rows: tuple):
    """Residuals (T-1, rows) and their Jacobian (T-1, rows, p) in flat-parameter order."""
    r = _residuals(theta, params0, data, U, rows)
    jac = jax.jacfwd(_residuals)(theta, params0, data, U, rows)
    leaves = jax.tree_util.tree_leaves(jac)  # sorted names: ravel_pytree's order
    return r, jnp.concatenate([j.reshape(r.shape + (-1,)) for j in leaves], axis=-1)


def _covariance(prob: _Problem, theta):
    """Information ``A = J'J`` and covariance of the flat log-parameters (sorted names).

    Gauss-Newton sandwich: the residual noise is the measurement noise passed through the
    derivative filter D (correlated over a window), so ``Cov = A^-1 B A^-1`` with
    ``B = sum_rows sigma_row^2 (D' J)' (D' J)``.
    """
    unravel = jax.flatten_util.ravel_pytree(theta)[1]
    r, J = _residuals_and_jacobian(theta, prob.params0, prob.data, prob.U, prob.rows)
    r, J = np.asarray(r, np.float64), np.asarray(J, np.float64)  # (T, rows), (T, rows, p)
    w = np.asarray(prob.weight, dtype=np.float64)
    m, kernel = prob.mask, prob.noise_kernel
    sum_d2 = float(np.sum(kernel**2))
    A = np.einsum("trp,trq->pq", J, J)
    B = np.zeros_like(A)
    for ch in range(len(prob.rows)):
        # white measurement-noise variance of this row, in the row's own units
        sigma2 = float(np.mean(r[m, ch] ** 2) / (np.mean(w[m, ch] ** 2) * sum_d2))
        WJ = w[:, ch, None] * J[:, ch, :]  # D^T W^2 J~ = D^T W J
        G = np.stack([np.convolve(WJ[:, j], kernel, mode="same") for j in range(J.shape[2])], 1)
        B += sigma2 * G.T @ G
    A_inv = np.linalg.pinv(A)
    return A, A_inv @ B @ A_inv, unravel


def _weak_directions(A, cov, labels):
    """Directions the data do not pin down: ``(vectors, notes)``.

    From the eigenvectors of the information A: information many orders of magnitude
    below the best-determined direction (true even for noise-free data), or a large
    standard deviation along the direction.
    """
    evals, evecs = np.linalg.eigh(A)
    weak_dirs, notes = [], []
    for lam, vec in zip(evals, evecs.T, strict=True):
        std = math.sqrt(max(float(vec @ cov @ vec), 0.0))
        weak = lam <= 1e-7 * evals.max()
        if not (weak or std > 0.05):
            continue
        weak_dirs.append(vec)
        parts = [(labels[i], vec[i]) for i in np.argsort(-np.abs(vec)) if abs(vec[i]) > 0.2]
        combo = " * ".join(f"{name}^{c:+.2f}" for name, c in parts)
        how = (
            f"carries {lam / evals.max():.1e} of the best direction's information"
            if weak
            else f"is only known to {100 * min(std, 1e3):.3g} % (1-sigma)"
        )
        notes.append(
            f"not identifiable from this data: the combination {combo} {how};"
            " other combinations are well fixed"
        )
    return weak_dirs, notes


def _identifiability(A, cov, labels, flat_best, flat_init):
    """Per flat parameter "yes" / "combination" / "no", and the notes explaining them.

    No information of its own (or an absurd value): "no", kept at the initial guess; on
    a poorly determined direction: "combination"; else "yes".
    """
    info_ok = bool(np.all(np.isfinite(A))) and float(np.max(np.diag(A))) > 0
    weak_dirs, notes = _weak_directions(A, cov, labels) if info_ok else ([], [])
    diag = np.diag(A) if info_ok else np.zeros(len(labels))
    status = []
    for i, label in enumerate(labels):
        moved = abs(flat_best[i] - flat_init[i])
        absurd = not math.isfinite(flat_best[i]) or moved > math.log(ABSURD_RATIO)
        if not info_ok or diag[i] <= 1e-10 * diag.max() or absurd:
            status.append("no")
            why = "moved absurdly far" if absurd and info_ok else "the data carry no information"
            notes.append(f"not identifiable from this data: {label} ({why}); kept at the guess")
        elif any(abs(v[i]) > 0.2 for v in weak_dirs):
            status.append("combination")
        else:
            status.append("yes")
    return status, notes, info_ok


def _per_name(flat: list, order, theta) -> dict[str, Any]:
    """Regroup a flat per-entry list by parameter name (a list for vector parameters)."""
    out, offset = {}, 0
    for name in order:
        size = int(np.size(theta[name]))
        vals = flat[offset : offset + size]
        out[name] = vals if np.ndim(theta[name]) else vals[0]
        offset += size
    return out


def _fit64(
    t,
    xs,
    us,
    params0: QuadParams,
    fit: tuple[str, ...],
    *,
    half_window: int | None = None,
    poly_order: int = 3,
    max_iter: int = 200,
    tol: float = 1e-12,
    warn: bool = True,
    wind=None,
) -> tuple[QuadParams, FitReport]:
    """:func:`fit` in float64 (called inside ``jax.enable_x64``)."""
    prob = _setup(t, xs, us, params0, tuple(fit), half_window, poly_order, wind)
    return _report(prob, _optimize(prob, max_iter, tol), warn)


def _report(prob: _Problem, opt: _Optimum, warn: bool) -> tuple[QuadParams, FitReport]:
    """The fitted parameters and the report of an optimum: uncertainty, identifiability."""
    A, cov, unravel = _covariance(prob, opt.theta)
    order = sorted(prob.fit)  # ravel_pytree flattens a dict in sorted-key order
    flat_best = np.asarray(jax.flatten_util.ravel_pytree(opt.theta)[0], dtype=np.float64)
    flat_init = np.asarray(jax.flatten_util.ravel_pytree(prob.theta0)[0], dtype=np.float64)
    status, notes, info_ok = _identifiability(A, cov, _labels(order), flat_best, flat_init)
    theta = unravel(jnp.asarray(np.where(np.array(status) == "no", flat_init, flat_best)))
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    std = [float(v) if st == "yes" else None for v, st in zip(std, status, strict=True)]
    converged, message = opt.converged, opt.message
    if not info_ok:
        converged, message = False, "no parameter is identifiable from this data"
    elif opt.final_loss > ABSURD_LOSS:
        converged = False
        message = (
            f"the model does not explain the data: final loss {opt.final_loss:.3g} "
            f"(> {ABSURD_LOSS}: residuals as large as the measured motion)"
        )
    if warn:
        for note in notes:
            warnings.warn(note, IdentifiabilityWarning, stacklevel=4)
    scale = prob.scale
    fitted, initial = _as_py(theta, prob.fit, scale), _as_py(prob.theta0, prob.fit, scale)

    def change(k):
        if k in SIGNED:  # in units of the mean principal moment
            return ((np.asarray(fitted[k]) - np.asarray(initial[k])) / scale).tolist()
        return (np.asarray(fitted[k]) / np.asarray(initial[k]) - 1).tolist()

    report = FitReport(
        fitted=fitted,
        initial=initial,
        relative_change={k: change(k) for k in prob.fit},
        relative_std=_per_name(std, order, theta),
        identifiable=_per_name(status, order, theta),
        initial_loss=opt.initial_loss,
        final_loss=opt.final_loss,
        iterations=opt.iterations,
        converged=converged,
        message=message,
        wall_time_s=opt.wall_s,
        samples_used=prob.n_used,
        samples_dropped=int(prob.flight.dropped),
        warnings=notes,
        loss_history=opt.history,
        param_history=opt.param_history,
    )
    fitted_params = dataclasses.replace(_unpack(theta, prob.params0, scale), motor_dynamics=False)
    return fitted_params, report
