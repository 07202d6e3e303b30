"""Actions to rotor commands, and one control period of flight under them."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from quadjax.dynamics import hover_omega
from quadjax.envs.mixer import (
    omega_to_thrust_torque,
    sanitize_action,
    thrust_ratio_sqrt,
    thrust_torque_to_omega,
)
from quadjax.envs.task_config import ACTION_MODES
from quadjax.params import QuadParams
from quadjax.sim import step as sim_step

__all__ = [
    "ACTION_MODES",
    "action_size",
    "action_to_omega",
    "advance",
    "command_to_omega",
    "omega_to_action",
    "omega_to_command",
]


def action_to_omega(action, params: QuadParams, thrust_range: float = 1.0, u_hover=None):
    """Map actions in [-1, 1]^n to rotor speeds around hover.

    Rotor i produces thrust ``(1 + thrust_range * a_i) m g / n``: ``omega_i =
    u_hover * sqrt(1 + thrust_range * a_i)``, clipped to [omega_min, omega_max]. a = 0
    hovers. Non-finite entries count as 0. ``u_hover`` defaults to ``hover_omega(params)``.
    """
    a = sanitize_action(action, params.mass.dtype)
    u_hover = hover_omega(params) if u_hover is None else u_hover
    omega = u_hover * thrust_ratio_sqrt(1.0 + thrust_range * a)  # (a = -1: a rotor off)
    return jnp.clip(omega, params.omega_min[..., None], params.omega_max[..., None])


def omega_to_action(omega, params: QuadParams, thrust_range: float = 1.0, u_hover=None):
    """Inverse of :func:`action_to_omega` (to drive an env with a classical controller)."""
    u_hover = hover_omega(params) if u_hover is None else u_hover
    ratio = (omega / u_hover) ** 2
    return jnp.clip((ratio - 1.0) / thrust_range, -1.0, 1.0)


def action_size(config, num_rotors: int) -> int:
    """Length of the action vector under ``config.action_mode``."""
    return 4 if config.action_mode == "thrust_torque" else num_rotors


def command_to_omega(action, params: QuadParams, config, u_hover=None):
    """Rotor speeds for an action under ``config.action_mode`` and ``config.thrust_range``."""
    fn = thrust_torque_to_omega if config.action_mode == "thrust_torque" else action_to_omega
    return fn(action, params, config.thrust_range, u_hover)


def omega_to_command(omega, params: QuadParams, config, u_hover=None):
    """The action under ``config.action_mode`` that commands rotor speeds ``omega``."""
    fn = omega_to_thrust_torque if config.action_mode == "thrust_torque" else omega_to_action
    return fn(omega, params, config.thrust_range, u_hover)


def advance(x, u, params: QuadParams, control_dt: float, substeps: int, **forcing):
    """Hold rotor command u for one control period, with ``substeps`` RK4 steps.

    ``forcing``: ``wind``, ``ext_force``, ``ext_torque`` of :func:`quadjax.step`, held
    over the period.
    """
    dt = control_dt / substeps

    def body(x, _):
        return sim_step(x, u, params, dt, **forcing), None

    # A loop, not unrolled Python: its result is materialised once, so XLA does not
    # re-derive the whole RK4 chain inside every observation and reward kernel.
    return jax.lax.scan(body, x, None, length=substeps)[0]
