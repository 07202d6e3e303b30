"""The plant's state between control steps, and the onboard hover-thrust estimate."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.dynamics import hover_omega, specific_force
from quadjax.params import QuadParams
from quadjax.plant.actions import action_size, inner_loop_scales
from quadjax.plant.actuators import new_actuator_state
from quadjax.plant.config import PlantConfig
from quadjax.plant.sensors import new_sensor_state
from quadjax.plant.surroundings import new_surroundings

__all__ = [
    "ACTUATOR_KEY",
    "SENSORS_KEY",
    "SURROUNDINGS_KEY",
    "PlantState",
    "action_hover",
    "estimate_hover_scale",
    "new_plant",
]

SURROUNDINGS_KEY = 0x5EED
"""Folded into a reset's or step's key for the wind and pushes (their draws leave the
task's own draws as they were without them)."""
ACTUATOR_KEY = 0xAC7
"""Folded into a reset's or step's key for the latency, battery and motor noise."""
SENSORS_KEY = 0x5E45
"""Folded into a reset's or step's key for the sensors' noise, biases and dropouts."""


class PlantState(NamedTuple):
    """What the plant carries from one control step to the next (a pytree; one drone)."""

    last_action: jax.Array
    """Previous action (n,), as the policy gave it after sanitising (part of the
    observation)."""
    u_hover: jax.Array
    """Rotor speeds (n,) that action 0 commands: hover of the NOMINAL vehicle (rad/s).

    With domain randomisation the true physics differ; the action mapping, like a real
    flight controller's, only knows the nominal vehicle."""
    hover_scale: jax.Array
    """Online estimate of the hover thrust over the nominal vehicle's (dimensionless, 1 at
    the start); with ``hover_estimator_tau`` the action mapping is centred on it
    (:func:`action_hover`), else it stays 1."""
    last_omega: jax.Array
    """Rotor speed commands (n,) of the previous control period, rad/s (the hover
    command at the start): what the accelerometer reading is taken under."""
    surroundings: Any = None
    """Wind and push of the episode (:class:`~quadjax.plant.surroundings.Surroundings`),
    or None when there are neither (then nothing is carried or computed)."""
    actuator: Any = None
    """Action queue, latency and battery of the episode
    (:class:`~quadjax.plant.actuators.ActuatorState`), or None when all are off."""
    controller: Any = None
    """The onboard PID loops' memory in the "ctbr" and "attitude" action modes
    (:class:`~quadjax.plant.actions.InnerLoop`), else None."""
    sensors: Any = None
    """IMU, motion capture and the estimate a policy observes through
    (:class:`~quadjax.plant.sensors.SensorState`), or None (the true state is observed)."""


def new_plant(
    key, x, params: QuadParams, nominal: QuadParams | None, config: PlantConfig
) -> PlantState:
    """The plant at an episode's start: no previous action, action mapping on ``nominal``.

    ``key`` draws the episode's wind, pushes, latency, battery and sensor biases (each
    from its own fold of it); ``nominal`` defaults to ``params``.
    """
    nominal = params if nominal is None else nominal
    u_hover = hover_omega(nominal)
    n_act = action_size(config, params.num_rotors)
    sensors = None
    if config.sensors is not None:
        sensors = new_sensor_state(
            jax.random.fold_in(key, SENSORS_KEY), x, u_hover, params, config
        )
    return PlantState(
        last_action=jnp.zeros(n_act, dtype=x.dtype),
        u_hover=u_hover,
        hover_scale=jnp.ones((), dtype=x.dtype),
        last_omega=u_hover,
        surroundings=new_surroundings(
            jax.random.fold_in(key, SURROUNDINGS_KEY), config, params, x.dtype
        ),
        actuator=new_actuator_state(jax.random.fold_in(key, ACTUATOR_KEY), config, n_act, x.dtype),
        controller=inner_loop_scales(x, nominal, config),
        sensors=sensors,
    )


def action_hover(plant: PlantState):
    """Rotor speeds (n,) that action 0 commands now: nominal hover x sqrt(hover estimate)."""
    return plant.u_hover * jnp.sqrt(plant.hover_scale)


_HOVER_SCALE_LIMITS = (0.5, 2.0)
"""Clip of the hover-thrust estimate, in nominal hover thrusts."""


def estimate_hover_scale(plant: PlantState, x, params: QuadParams, config) -> jax.Array:
    """One update of the hover-thrust estimate from the accelerometer (cf. PX4's).

    The body-z specific force under the last rotor command, over what the nominal vehicle
    would give under it (``g * mean((omega / u_hover)^2)``, as ``u_hover`` hovers the
    nominal vehicle), is the true thrust per unit mass relative to nominal, rho, whatever
    the attitude; hover then needs ``1 / rho`` times the nominal thrust. A first-order
    filter with time constant ``config.hover_estimator_tau`` follows it; readings under
    less than a third of the nominal hover thrust (rotors near idle) are skipped.
    """
    omega = plant.last_omega
    f_z = specific_force(x, omega, params)[2]
    predicted = params.gravity * jnp.mean((omega / plant.u_hover) ** 2)
    valid = (predicted > params.gravity / 3.0) & (f_z > 0.0)
    # A non-finite state fails `valid` (NaN > 0 is false): the estimate is kept as it was.
    target = jnp.clip(predicted / jnp.where(valid, f_z, 1.0), *_HOVER_SCALE_LIMITS)
    gain = config.control_dt / config.hover_estimator_tau
    new = plant.hover_scale + jnp.where(valid, gain * (target - plant.hover_scale), 0.0)
    return new.astype(plant.hover_scale.dtype)
