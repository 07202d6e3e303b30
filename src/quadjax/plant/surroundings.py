"""Wind and pushes around an episode: drawn per episode and per drone, carried in its state.

Three wind models add up, all in the world frame, m/s (:class:`WindConfig`):

- a **mean wind**, horizontal, of a speed drawn per episode from a range, blowing from a
  uniformly random direction;
- **sinusoidal gusts** along the mean wind's direction (or a random one in calm air),
  with an amplitude and a period drawn per episode and a random phase;
- **Dryden turbulence** (MIL-F-8785C / MIL-HDBK-1797, the low-altitude form RotorPy's
  ``DrydenGust`` uses): along-wind, cross-wind and vertical components with the
  standard's spectra, as a linear filter on white noise whose state lives in the
  episode. The turbulence field is frozen and carried past the drone at the airspeed
  V = max(mean wind speed, 1 m/s) (Taylor's hypothesis; a hovering drone has no airspeed
  of its own). Each filter is discretised exactly for the control period, so the
  variance and the correlation are the standard's at any step length (not only as dt
  -> 0): the along-wind component is the Gauss-Markov process with autocorrelation
  sigma_u^2 exp(-V tau / L_u), the other two have sigma^2 (1 - V tau / (2 L)) exp(-V tau / L).

**Pushes** (:class:`DisturbanceConfig`): a force at the centre of mass (world frame) and
a torque (body frame), each of a random direction and a magnitude drawn from a range,
arriving at random times (Poisson, ``rate`` per second) and held for ``duration``
seconds (short: an impulse; long: a step).

Everything is off by default; off, the episode state carries nothing (``None``) and the
physics sees no wind and no wrench.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, NamedTuple

import jax
import jax.numpy as jnp
from pydantic import Field

from quadjax.schema import NonNegative, Positive, config_dataclass, section, value_range

__all__ = [
    "DisturbanceConfig",
    "PushState",
    "Surroundings",
    "WindConfig",
    "WindState",
    "dryden_scales",
    "new_surroundings",
    "step_surroundings",
    "surroundings_forcing",
]


Range = value_range(NonNegative)
"""``[low, high]``, 0 <= low <= high: drawn uniformly per episode."""
PositiveRange = value_range(Positive)
"""``[low, high]``, 0 < low <= high."""

FT = 0.3048
"""One foot, m (MIL-F-8785C states its scales in feet)."""


Altitude = Annotated[float, Field(ge=0.1, le=304.8, allow_inf_nan=False)]
"""Height for MIL-F-8785C's low-altitude Dryden model, m."""


@config_dataclass
class WindConfig:
    """Wind of an episode (world frame); every part off (0) by default."""

    speed: Range = (0.0, 0.0)
    """Mean horizontal wind speed range, m/s; the direction is uniform in azimuth."""
    gust_amplitude: Range = (0.0, 0.0)
    """Amplitude range of the sinusoidal gust along the mean wind, m/s."""
    gust_period: PositiveRange = (2.0, 5.0)
    """Period range of the sinusoidal gust, s."""
    turbulence: NonNegative = 0.0
    """Dryden vertical intensity sigma_w, m/s (0: none). The horizontal intensities follow
    from the low-altitude rule sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    (h in feet): 1.98 sigma_w at 2 m. MIL-F-8785C's light turbulence is sigma_w = 0.1 W20
    (W20: the wind at 20 ft)."""
    altitude: Altitude = 2.0
    """Flight height for the Dryden length scales and intensity ratio, m (RotorPy's
    default): L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (in feet). From 0.1 m
    (shorter length scales than an airframe mean nothing) to 1000 ft (304.8 m), where the
    low-altitude model ends."""

    @property
    def active(self) -> bool:
        """Whether any wind is drawn at all."""
        return self.speed[1] > 0 or self.gust_amplitude[1] > 0 or self.turbulence > 0


@config_dataclass
class DisturbanceConfig:
    """Random pushes of an episode; off (rate 0) by default."""

    rate: NonNegative = 0.0
    """Mean pushes per second (Poisson arrivals; one at a time)."""
    force: Range = (0.0, 0.0)
    """Force magnitude range, in units of the vehicle's weight m g (0.3: 30 %)."""
    torque: Range = (0.0, 0.0)
    """Torque magnitude range, N m (body frame)."""
    duration: Annotated[float, Field(gt=0, le=3600.0, allow_inf_nan=False)] = 0.1
    """How long each push is held, s (about one control period: an impulse)."""
    until: Positive | None = None
    """Latest time into the episode a push may start, s (None: any time); e.g. to leave
    the hold window at an episode's end for judging the recovery."""

    @property
    def active(self) -> bool:
        """Whether pushes happen at all."""
        return self.rate > 0 and (self.force[1] > 0 or self.torque[1] > 0)


WindSection = section(WindConfig)
DisturbanceSection = section(DisturbanceConfig)


class WindState(NamedTuple):
    """One drone's wind for its episode (world frame)."""

    mean: jax.Array
    """Mean wind (3,), m/s."""
    gust: jax.Array
    """Gust amplitude vector (3,), m/s: the gust is ``gust * sin(omega t + phase)``."""
    gust_omega: jax.Array
    """Gust angular frequency, rad/s."""
    gust_phase: jax.Array
    """Gust phase, rad."""
    along: jax.Array
    """Along-wind unit vector (3,) (world), the turbulence's u axis."""
    turb_u: jax.Array
    """Along-wind turbulence filter state (1,), m/s."""
    turb_vw: jax.Array
    """Cross-wind and vertical filter states (2, 2): per component two states, m/s."""
    coeffs: jax.Array
    """The episode's exact-discretisation coefficients (:func:`_filters`), (17,)."""


class PushState(NamedTuple):
    """One drone's current push."""

    force: jax.Array
    """Force (3,), world frame, N (zero between pushes)."""
    torque: jax.Array
    """Torque (3,), body frame, N m."""
    steps_left: jax.Array
    """Control steps the current push still holds (int32)."""


class Surroundings(NamedTuple):
    """Wind and push of one drone's episode (each None when off)."""

    wind: WindState | None = None
    push: PushState | None = None


def dryden_scales(altitude: float) -> tuple[float, float, float]:
    """``(L_u, L_w, sigma_u / sigma_w)`` of MIL-F-8785C's low-altitude model (h in m).

    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_u / sigma_w = 1 / (0.177 +
    0.000823 h)^0.4, with h in feet inside the brackets; lengths returned in metres.
    """
    h_ft = altitude / FT
    k = 0.177 + 0.000823 * h_ft
    return (h_ft / k**1.2) * FT, altitude, 1.0 / k**0.4


def _filters(V, L_u, L_w, dt):
    """Exact discretisations of the Dryden filters for a step ``dt`` at airspeed ``V``.

    Along-wind: u' = a u + sqrt(1 - a^2) e, a = exp(-V dt / L_u), on unit variance.
    Cross-wind and vertical: sigma sqrt(L / (pi V)) (1 + sqrt(3) T s) / (1 + T s)^2 with
    T = L / V, realised as the critically damped pair s = (y, y'), y'' = -2 y' / T - y / T^2
    + white noise, with output y + sqrt(3) T y'. Its stationary covariance is
    diag(1/4, 1/(4 T^2)) for unit output variance; the step's transition is exp(A dt) =
    e^(-x) [[1 + x, dt], [-x / T, 1 - x]] (x = dt / T) and its noise covariance Q = P -
    Phi P Phi^T (stationarity), applied through its Cholesky factor.

    Returns (17,): a_u, then per transverse component (L_v = L_u, then L_w) the transition
    (p11, p12, p21, p22), the Cholesky factor (c11, c21, c22) and the output weight
    sqrt(3) T.
    """
    a_u = jnp.exp(-V * dt / L_u)
    out = [a_u]
    for L in (L_u, L_w):
        T = L / V
        x = dt / T
        e = jnp.exp(-x)
        p11, p12, p21, p22 = e * (1 + x), e * dt, -e * x / T, e * (1 - x)
        P11, P22 = 0.25, 0.25 / (T * T)
        Q11 = P11 - (p11 * p11 * P11 + p12 * p12 * P22)
        Q12 = -(p11 * p21 * P11 + p12 * p22 * P22)
        Q22 = P22 - (p21 * p21 * P11 + p22 * p22 * P22)
        c11 = jnp.sqrt(jnp.maximum(Q11, 0.0))
        c21 = Q12 / jnp.where(c11 > 0, c11, 1.0)
        c22 = jnp.sqrt(jnp.maximum(Q22 - c21 * c21, 0.0))
        out += [p11, p12, p21, p22, c11, c21, c22, math.sqrt(3.0) * T]
    return jnp.stack(jnp.broadcast_arrays(*out))


def _unit(key, dtype):
    v = jax.random.normal(key, (3,), dtype)
    return v / jnp.maximum(jnp.linalg.norm(v), 1e-12)


def _draw(key, bounds, dtype):
    return jax.random.uniform(key, (), dtype, bounds[0], bounds[1])


def new_wind(key, cfg: WindConfig, dt: float, dtype) -> WindState:
    """Draw one episode's wind; its turbulence starts in its stationary distribution."""
    k_speed, k_dir, k_amp, k_per, k_phase, k_gdir, k_u, k_vw = jax.random.split(key, 8)
    speed = _draw(k_speed, cfg.speed, dtype)
    psi = jax.random.uniform(k_dir, (), dtype, -jnp.pi, jnp.pi)
    horizontal = jnp.stack([jnp.cos(psi), jnp.sin(psi), jnp.zeros_like(psi)])
    along = jnp.where(speed > 0, horizontal, _unit(k_gdir, dtype))
    period = jax.random.uniform(k_per, (), dtype, *cfg.gust_period)
    L_u, L_w, _ = dryden_scales(cfg.altitude)
    V = jnp.maximum(speed, 1.0)
    T = jnp.stack([L_u / V, L_w / V])
    z = jax.random.normal(k_vw, (2, 2), dtype)
    return WindState(
        mean=speed * horizontal,
        gust=_draw(k_amp, cfg.gust_amplitude, dtype) * along,
        gust_omega=2 * jnp.pi / period,
        gust_phase=jax.random.uniform(k_phase, (), dtype, 0.0, 2 * jnp.pi),
        along=along,
        turb_u=jax.random.normal(k_u, (1,), dtype),
        turb_vw=jnp.stack([0.5 * z[:, 0], 0.5 * z[:, 1] / T], axis=-1).astype(dtype),
        coeffs=_filters(V, L_u, L_w, dt).astype(dtype),
    )


def turbulence_velocity(w: WindState, cfg: WindConfig):
    """The turbulence's velocity (3,), world frame, m/s, from the filter states."""
    _, _, ratio = dryden_scales(cfg.altitude)
    sigma_u = cfg.turbulence * ratio
    c = w.coeffs
    u = sigma_u * w.turb_u[0]
    v = sigma_u * (w.turb_vw[0, 0] + c[8] * w.turb_vw[0, 1])
    vert = cfg.turbulence * (w.turb_vw[1, 0] + c[16] * w.turb_vw[1, 1])
    cross = jnp.stack([-w.along[1], w.along[0], jnp.zeros_like(u)])
    up = jnp.array([0.0, 0.0, 1.0], w.mean.dtype)
    return u * w.along + v * cross + vert * up


def wind_velocity(w: WindState, cfg: WindConfig, t_seconds):
    """Wind (3,), world frame, m/s, at ``t_seconds`` into the episode."""
    out = w.mean + w.gust * jnp.sin(w.gust_omega * t_seconds + w.gust_phase)
    if cfg.turbulence > 0:
        out = out + turbulence_velocity(w, cfg)
    return out


def _step_wind(key, w: WindState, cfg: WindConfig) -> WindState:
    if cfg.turbulence == 0:
        return w
    k_u, k_vw = jax.random.split(key)
    c = w.coeffs
    a = c[0]
    turb_u = a * w.turb_u + jnp.sqrt(1 - a * a) * jax.random.normal(k_u, (1,), a.dtype)
    e = jax.random.normal(k_vw, (2, 2), a.dtype)
    rows = []
    for j, base in enumerate((1, 9)):
        p11, p12, p21, p22, c11, c21, c22 = (c[base + k] for k in range(7))
        y, dy = w.turb_vw[j, 0], w.turb_vw[j, 1]
        rows.append(
            jnp.stack(
                [
                    p11 * y + p12 * dy + c11 * e[j, 0],
                    p21 * y + p22 * dy + c21 * e[j, 0] + c22 * e[j, 1],
                ]
            )
        )
    return w._replace(turb_u=turb_u, turb_vw=jnp.stack(rows))


def _new_push(key, cfg: DisturbanceConfig, weight, dt: float, dtype) -> PushState:
    k_f, k_fd, k_t, k_td = jax.random.split(key, 4)
    force = _draw(k_f, cfg.force, dtype) * weight * _unit(k_fd, dtype)
    torque = _draw(k_t, cfg.torque, dtype) * _unit(k_td, dtype)
    steps = max(1, int(round(cfg.duration / dt)))
    return PushState(force, torque, jnp.asarray(steps, jnp.int32))


def _no_push(dtype) -> PushState:
    z = jnp.zeros(3, dtype)
    return PushState(z, z, jnp.zeros((), jnp.int32))


def _step_push(key, push: PushState, cfg: DisturbanceConfig, weight, dt, dtype, t=0) -> PushState:
    """After a control step: the push holds one step less; a new one may arrive.

    ``t``: control steps into the episode (for ``until``).
    """
    left = push.steps_left - 1
    k_arrive, k_new = jax.random.split(key)
    arrives = (left <= 0) & (jax.random.uniform(k_arrive, (), dtype) < cfg.rate * dt)
    if cfg.until is not None:
        arrives = arrives & (t * dt <= cfg.until)
    ended = jax.tree_util.tree_map(
        lambda z, a: jnp.where(left > 0, a, z), _no_push(dtype), push._replace(steps_left=left)
    )
    fresh = _new_push(k_new, cfg, weight, dt, dtype)
    return jax.tree_util.tree_map(lambda f, e: jnp.where(arrives, f, e), fresh, ended)


def new_surroundings(key, config, params, dtype):
    """The surroundings at an episode's start: ``None`` when both models are off.

    ``config``: the task config (its ``wind``, ``disturbance``, ``control_dt``);
    ``params``: the physics flown (the pushes scale with its weight).
    """
    wind, disturbance, dt = config.wind, config.disturbance, config.control_dt
    weight = params.mass * params.gravity
    wind_on = wind is not None and wind.active
    push_on = disturbance is not None and disturbance.active
    if not (wind_on or push_on):
        return None
    k_wind, k_push = jax.random.split(key)
    w = new_wind(k_wind, wind, dt, dtype) if wind_on else None
    p = _step_push(k_push, _no_push(dtype), disturbance, weight, dt, dtype) if push_on else None
    return Surroundings(w, p)


def step_surroundings(key, s: Surroundings | None, config, params, t=0):
    """Advance the surroundings by one control period (after the physics used them).

    ``t``: control steps into the episode after this period.
    """
    if s is None:
        return None
    wind, disturbance, dt = config.wind, config.disturbance, config.control_dt
    weight = params.mass * params.gravity
    k_wind, k_push = jax.random.split(key)
    w = _step_wind(k_wind, s.wind, wind) if s.wind is not None else None
    p = s.push
    if p is not None:
        p = _step_push(k_push, p, disturbance, weight, dt, p.force.dtype, t)
    return Surroundings(w, p)


def surroundings_forcing(s: Surroundings | None, wind, t_seconds) -> dict[str, Any]:
    """The physics keywords (``wind``, ``ext_force``, ``ext_torque``) for this period."""
    if s is None:
        return {}
    out = {}
    if s.wind is not None:
        out["wind"] = wind_velocity(s.wind, wind, t_seconds)
    if s.push is not None:
        out["ext_force"] = s.push.force
        out["ext_torque"] = s.push.torque
    return out
