"""Pieces shared by the tasks: episode state, action mapping, physics advance, checks."""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.dynamics import hover_omega
from quadjax.params import QuadParams
from quadjax.sim import step as sim_step

__all__ = [
    "EnvState",
    "action_to_omega",
    "omega_to_action",
    "sanitize_action",
    "advance",
    "check_number",
    "config_from_dict",
]


class EnvState(NamedTuple):
    """State of one episode of any quadjax task (a pytree; vmap it for a batch)."""

    x: jax.Array
    """Simulator state (13,), or (13 + n,) with motor dynamics."""
    params: QuadParams
    """The physics this drone flies in this episode (domain randomisation samples it)."""
    last_action: jax.Array
    """Previous action (n,), part of the observation."""
    t: jax.Array
    """Control steps taken in this episode (int32)."""
    ref: Any
    """Task reference: the target position (hover) or the trajectory's coefficients."""
    u_hover: jax.Array
    """Rotor speeds (n,) that action 0 commands: hover of the NOMINAL vehicle (rad/s).

    With domain randomisation the true physics in ``params`` differ; the action mapping,
    like a real flight controller's, only knows the nominal vehicle."""


def sanitize_action(action, dtype):
    """Non-finite entries -> 0 (hover), the rest clipped to [-1, 1]."""
    a = jnp.asarray(action, dtype)
    return jnp.clip(jnp.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)


def action_to_omega(action, params: QuadParams, thrust_range: float = 1.0, u_hover=None):
    """Map actions in [-1, 1]^n to rotor speeds around hover.

    Rotor i produces thrust ``(1 + thrust_range * a_i) m g / n``: ``omega_i =
    u_hover * sqrt(1 + thrust_range * a_i)``, clipped to [omega_min, omega_max]. a = 0
    hovers. Non-finite entries count as 0. ``u_hover`` defaults to ``hover_omega(params)``.
    """
    a = sanitize_action(action, params.mass.dtype)
    u_hover = hover_omega(params) if u_hover is None else u_hover
    w = u_hover * jnp.sqrt(1.0 + thrust_range * a)
    return jnp.clip(w, params.omega_min[..., None], params.omega_max[..., None])


def omega_to_action(omega, params: QuadParams, thrust_range: float = 1.0, u_hover=None):
    """Inverse of :func:`action_to_omega` (to drive an env with a classical controller)."""
    u_hover = hover_omega(params) if u_hover is None else u_hover
    ratio = (omega / u_hover) ** 2
    return jnp.clip((ratio - 1.0) / thrust_range, -1.0, 1.0)


def advance(x, u, params: QuadParams, control_dt: float, substeps: int):
    """Hold rotor command u for one control period, with ``substeps`` RK4 steps."""
    dt = control_dt / substeps

    def body(x, _):
        return sim_step(x, u, params, dt), None

    # A loop, not unrolled Python: its result is materialised once, so XLA does not
    # re-derive the whole RK4 chain inside every observation and reward kernel.
    return jax.lax.scan(body, x, None, length=substeps)[0]


def check_number(name: str, value, *, low=None, high=None, strict_low=False, integer=False):
    """Validate one configuration number, raising ``ValueError`` that names it."""
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{name}: must be {kind}, got {value!r}")
    if low is not None and (value <= low if strict_low else value < low):
        raise ValueError(f"{name}: must be {'>' if strict_low else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name}: must be <= {high}, got {value!r}")


def config_from_dict(cls, data: dict[str, Any], what: str):
    """Build a config dataclass from a mapping; unknown keys raise ``ValueError``."""
    if not isinstance(data, dict):
        raise ValueError(f"{what} config: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{what} config: unknown options {sorted(unknown)}")
    return cls(**data)
