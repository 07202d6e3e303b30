"""Between the policy and the propellers: latency, action history, motor noise, powertrain.

All of it is off by default; off, the episode state carries nothing (``None``) and a step
computes exactly what it computed without these options.

- **Latency** (:class:`ActuatorConfig`): an action takes effect ``L`` seconds after the
  policy issued it, ``L`` drawn per episode from a range. The last actions wait in a queue
  in the episode state; inside a control period, at physics sub-step ``j`` (time
  ``j h`` into the period), the action in force is the newest one issued at least ``L``
  earlier, so a latency that is not a whole number of control periods acts at sub-step
  resolution. Before the first action, the hover action (0) is in force.
- **Action history**: the observation may carry the ``H`` actions before the last one
  (newest first), as L2F / RLtools do, so a memoryless policy can see what is still in
  flight.
- **Motor noise**: Gaussian noise on the rotor speeds, rad/s, drawn per control step, as
  RotorPy's ``motor_noise_std`` (with motor dynamics it perturbs the rotor-speed state
  after each period, as RotorPy does; without, the speeds flown over the period).
- **Powertrain** (:class:`PowertrainConfig`): a motor's thrust as a function of the
  voltage it is driven with (``PWM duty x bus voltage``, the firmware's assumption),
  fitted to Bitcraze's Crazyflie 2.x thrust-stand table (:data:`CRAZYFLIE_THRUST_STAND`);
  the ``pwm`` action mode commands duties through it. With a **battery**
  (:class:`BatteryConfig`) the bus voltage is the battery's terminal voltage: state of
  charge integrated from the electrical power the motors draw (linear in thrust, fitted
  to the same table), an open-circuit-voltage curve and an internal resistance. As the
  battery sags, the thrust at full duty falls, in every action mode.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import AfterValidator, BeforeValidator

from quadjax.schema import (
    Count,
    Finite,
    NonNegative,
    NonNegativeInt,
    Positive,
    Probability,
    as_tuple,
    config_dataclass,
    section,
    value_range,
)

__all__ = [
    "CRAZYFLIE_THRUST_STAND",
    "LIPO_OCV",
    "ActuatorConfig",
    "ActuatorState",
    "BatteryConfig",
    "PowertrainConfig",
    "battery_current",
    "battery_of",
    "crazyflie_power_fit",
    "crazyflie_thrust_curve",
    "hover_endurance",
    "latency_steps",
    "motor_thrust",
    "motor_voltage_for_thrust",
    "new_actuator_state",
    "open_circuit_voltage",
]

SecondsRange = value_range(NonNegative)
"""``[low, high]`` in seconds, 0 <= low <= high: drawn uniformly per episode."""
ChargeRange = value_range(Probability)
"""``[low, high]`` state of charge, 0 <= low <= high <= 1."""


def _number_as_range(value):
    return (value, value) if isinstance(value, int | float) else value


NoiseRange = Annotated[value_range(NonNegative), BeforeValidator(_number_as_range)]
"""A noise level, or ``[low, high]`` drawn uniformly per episode (0 <= low <= high)."""

# Bitcraze, "PWM to Thrust" (crazyflie-firmware docs/functional-areas/pwm-to-thrust.md,
# measurements of 2015 on a Crazyflie 2.0): the whole vehicle on a scale, PWM stepped from
# 0 to 93.75 %, supply from a power box through its cables. Columns: current (A), thrust
# of all four motors (g), supply voltage (V), PWM duty (%).
CRAZYFLIE_THRUST_STAND = np.array(
    [
        [0.24, 0.0, 4.01, 0.0],
        [0.37, 1.6, 3.98, 6.25],
        [0.56, 4.8, 3.95, 12.5],
        [0.75, 7.9, 3.92, 18.75],
        [0.94, 10.9, 3.88, 25.0],
        [1.15, 13.9, 3.84, 31.25],
        [1.37, 17.3, 3.80, 37.5],
        [1.59, 21.0, 3.76, 43.25],
        [1.83, 24.4, 3.71, 50.0],
        [2.11, 28.6, 3.67, 56.25],
        [2.39, 32.8, 3.65, 62.5],
        [2.71, 37.3, 3.62, 68.75],
        [3.06, 41.7, 3.56, 75.0],
        [3.46, 46.0, 3.48, 81.25],
        [3.88, 51.9, 3.40, 87.5],
        [4.44, 57.9, 3.30, 93.75],
    ]
)
"""Bitcraze's Crazyflie 2.x thrust-stand table: (A, g of 4 motors, V supply, PWM %)."""

_GRAM = 9.81e-3  # N per gram-force (the table's unit)


def crazyflie_thrust_curve() -> tuple[float, float, float, float]:
    """Per-motor thrust (N) as a cubic in the motor voltage (V): (c0, c1, c2, c3).

    A least-squares fit to :data:`CRAZYFLIE_THRUST_STAND` with the motor voltage ``duty x
    supply voltage`` (the firmware's assumption, ``motors.c``) and a quarter of the
    vehicle's thrust per motor. f = c0 + c1 V + c2 V^2 + c3 V^3, clipped at 0 below the
    dead band.
    """
    t = CRAZYFLIE_THRUST_STAND
    volts = t[:, 3] / 100.0 * t[:, 2]
    thrust = t[:, 1] * _GRAM / 4.0
    c3, c2, c1, c0 = np.polyfit(volts, thrust, 3)
    return (float(c0), float(c1), float(c2), float(c3))


def crazyflie_power_fit() -> tuple[float, float]:
    """Electrical power (W) drawn as a line in the total thrust (N): (idle W, W per N).

    Fitted to :data:`CRAZYFLIE_THRUST_STAND` (power = supply voltage x current; Bitcraze
    notes that power is linear in thrust). The idle term holds the electronics.
    """
    t = CRAZYFLIE_THRUST_STAND
    slope, idle = np.polyfit(t[:, 1] * _GRAM, t[:, 0] * t[:, 2], 1)
    return float(idle), float(slope)


_IDLE_W, _W_PER_N = crazyflie_power_fit()

LIPO_OCV = (
    (0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00),
    (3.00, 3.45, 3.60, 3.68, 3.73, 3.77, 3.80, 3.85, 3.92, 4.00, 4.08, 4.20),
)
"""A generic single-cell LiPo open-circuit voltage (V) over state of charge: (SoC, V).
A typical curve of the chemistry (4.2 V full, 3.7-3.8 V plateau, steep knee below 10 %),
not a measurement of the Crazyflie's battery."""


@config_dataclass
class BatteryConfig:
    """A single-cell battery feeding the motors (defaults: the Crazyflie 2.1's)."""

    capacity_ah: Positive = 0.25
    """Capacity, A h (the Crazyflie 2.1's stock LiPo: 250 mA h)."""
    resistance: NonNegative = 0.163
    """Internal resistance of the power path, ohm: the slope of supply voltage over
    current in :data:`CRAZYFLIE_THRUST_STAND` (power box and cables, standing in for the
    cell's resistance)."""
    idle_power: NonNegative = _IDLE_W
    """Electrical power at zero thrust, W (electronics, motors' losses; fitted)."""
    power_per_thrust: Positive = _W_PER_N
    """Electrical power per newton of total thrust, W/N (fitted, linear)."""
    charge: ChargeRange = (1.0, 1.0)
    """Initial state of charge, drawn uniformly per episode from this range."""
    cutoff_voltage: Positive = 3.0
    """Terminal voltage that ends a flight's endurance, V (the firmware's
    ``DEFAULT_BAT_CRITICAL_LOW_VOLTAGE``)."""


BatterySection = section(BatteryConfig)


def _thrusting(curve: tuple[float, ...]) -> tuple[float, ...]:
    if not any(curve[1:]):
        raise ValueError(f"no thrust at any voltage (coefficients {list(curve)})")
    return curve


ThrustCurve = Annotated[
    tuple[Finite, Finite, Finite, Finite], BeforeValidator(as_tuple), AfterValidator(_thrusting)
]
"""Four finite coefficients, not all voltage terms zero."""


@config_dataclass
class PowertrainConfig:
    """Motor voltage -> thrust, the bus voltage, and optionally a battery."""

    thrust_curve: ThrustCurve = crazyflie_thrust_curve()
    """Per-motor thrust (N) as c0 + c1 V + c2 V^2 + c3 V^3 of the motor voltage V
    (default: :func:`crazyflie_thrust_curve`, the Crazyflie 2.x)."""
    voltage: Positive = 3.8
    """Bus voltage without a battery model, V (a mid-charge LiPo)."""
    battery: BatterySection = None
    """The battery (:class:`BatteryConfig`); None: a constant ``voltage``."""

    def __post_init__(self):
        c0, c1, c2, c3 = self.thrust_curve
        full = c0 + c1 * self.voltage + c2 * self.voltage**2 + c3 * self.voltage**3
        if not full > 0:
            raise ValueError(
                f"thrust_curve: {full:.3g} N per motor at full voltage ({self.voltage} V); "
                "a thrust curve must give thrust"
            )
        bat = self.battery
        if bat is not None and bat.cutoff_voltage >= float(max(LIPO_OCV[1])):
            raise ValueError(
                f"battery.cutoff_voltage: {bat.cutoff_voltage} V is at or above a full "
                f"cell's {float(max(LIPO_OCV[1])):.3g} V"
            )


@config_dataclass
class ActuatorConfig:
    """What happens to an action before the rotors: latency, history, motor noise."""

    latency: SecondsRange = (0.0, 0.0)
    """Time from an action to its effect, s, drawn uniformly per episode."""
    buffer_steps: Count | None = None
    """Length of the action queue, control steps (default: just long enough for the
    latency and the history). Shorter than the latency is an error."""
    action_history: NonNegativeInt = 0
    """Observe the H actions before the last one (newest first)."""
    motor_noise: NoiseRange = (0.0, 0.0)
    """Standard deviation of Gaussian rotor-speed noise per control step, rad/s: a number,
    or ``[low, high]`` drawn uniformly per episode."""

    @property
    def active(self) -> bool:
        """Whether the option changes anything."""
        return self.latency[1] > 0 or self.action_history > 0 or self.motor_noise[1] > 0

    def queue_length(self, control_dt: float) -> int:
        """Actions the queue holds: the newest plus enough older ones."""
        need = max(latency_steps(self.latency[1], control_dt), self.action_history)
        return max(need, self.buffer_steps or 0) + 1


PowertrainSection = section(PowertrainConfig)
ActuatorSection = section(ActuatorConfig)


def latency_steps(latency: float, control_dt: float) -> int:
    """Control periods an action may wait: ceil(latency / control_dt)."""
    return int(math.ceil(latency / control_dt - 1e-9)) if latency > 0 else 0


class ActuatorState(NamedTuple):
    """One drone's actuator state for its episode (fields None when their option is off)."""

    queue: jax.Array | None = None
    """The last actions (B, n_act), newest first (B: :meth:`ActuatorConfig.queue_length`)."""
    latency: jax.Array | None = None
    """This episode's latency, s."""
    charge: jax.Array | None = None
    """Battery state of charge (0 empty .. 1 full)."""
    voltage: jax.Array | None = None
    """Battery terminal voltage under the last period's load, V."""
    noise: jax.Array | None = None
    """This episode's motor-noise standard deviation, rad/s."""


def battery_of(config) -> BatteryConfig | None:
    """The task config's battery, or None (no powertrain, or one without a battery)."""
    return None if config.powertrain is None else config.powertrain.battery


def new_actuator_state(key, config, n_act: int, dtype) -> ActuatorState | None:
    """The actuator state at an episode's start (``None`` when every option is off)."""
    act = config.actuator
    act_on = act is not None and act.active
    battery = battery_of(config)
    if not act_on and battery is None:
        return None
    k_lat, k_charge = jax.random.split(key)
    queue = latency = charge = voltage = noise = None
    if act_on:
        queue = jnp.zeros((act.queue_length(config.control_dt), n_act), dtype)
        lo, hi = act.latency
        latency = jax.random.uniform(k_lat, (), dtype, lo, hi)
        if act.motor_noise[1] > 0:
            lo, hi = act.motor_noise
            # folded, not split: the latency and charge draws stay as they were
            noise = jax.random.uniform(jax.random.fold_in(key, 3), (), dtype, lo, hi)
    if battery is not None:
        lo, hi = battery.charge
        charge = jax.random.uniform(k_charge, (), dtype, lo, hi)
        voltage = open_circuit_voltage(charge)
    return ActuatorState(queue, latency, charge, voltage, noise)


# ------------------------------------------------------------------------------ powertrain


def motor_thrust(volts, curve):
    """Per-motor thrust (N) at motor voltage ``volts`` (V): the cubic, clipped at 0."""
    c0, c1, c2, c3 = curve
    return jnp.maximum(c0 + volts * (c1 + volts * (c2 + volts * c3)), 0.0)


def bisect(root_above, lo, hi, iterations: int):
    """Bisection for the root of a monotone equation on [lo, hi] (arrays, inside jit).

    ``root_above(mid)`` is True where the root lies above ``mid``. Returns the midpoint of
    the final bracket.
    """

    def body(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        up = root_above(mid)
        return jnp.where(up, mid, lo), jnp.where(up, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, body, (lo, hi))
    return 0.5 * (lo + hi)


def motor_voltage_for_thrust(thrust, curve, v_max, iterations: int = 30):
    """The motor voltage (V) in [0, v_max] whose thrust is ``thrust`` (bisection).

    The cubic is increasing over the motors' range; a thrust above the curve at ``v_max``
    returns ``v_max``.
    """
    lo = jnp.zeros_like(thrust)
    hi = jnp.broadcast_to(jnp.asarray(v_max, thrust.dtype), jnp.shape(thrust))
    return bisect(lambda v: ~(motor_thrust(v, curve) > thrust), lo, hi, iterations)


def open_circuit_voltage(charge):
    """Open-circuit voltage (V) of :data:`LIPO_OCV` at state of charge ``charge``."""
    soc, volts = (jnp.asarray(v, jnp.result_type(charge)) for v in LIPO_OCV)
    return jnp.interp(jnp.clip(charge, 0.0, 1.0), soc, volts)


def battery_current(power, ocv, resistance):
    """Current (A) and terminal voltage (V) delivering ``power`` (W) from ``ocv``, ``R``.

    Solves ``P = (ocv - I R) I`` for the smaller root; past the battery's maximum power
    (ocv^2 / 4R) it delivers that maximum (terminal voltage ocv / 2).
    """
    if isinstance(resistance, int | float) and resistance == 0:
        current = power / ocv
        return current, ocv + 0.0 * current
    disc = jnp.maximum(ocv * ocv - 4.0 * resistance * power, 0.0)
    current = (ocv - jnp.sqrt(disc)) / (2.0 * resistance)
    return current, ocv - current * resistance


def electrical_power(thrusts, battery: BatteryConfig):
    """Electrical power (W) the motors draw at per-rotor thrusts ``thrusts`` (N)."""
    return battery.idle_power + battery.power_per_thrust * jnp.sum(thrusts, axis=-1)


def discharge(charge, thrusts, battery: BatteryConfig, dt):
    """State of charge after ``dt`` s at ``thrusts``, and the terminal voltage (V)."""
    ocv = open_circuit_voltage(charge)
    current, volts = battery_current(electrical_power(thrusts, battery), ocv, battery.resistance)
    charge = jnp.maximum(charge - current * dt / (3600.0 * battery.capacity_ah), 0.0)
    return charge, volts


def hover_endurance(weight: float, battery: BatteryConfig, num_rotors: int = 4, dt=1.0):
    """Seconds a vehicle of ``weight`` (N) hovers from full until the cutoff voltage.

    Steps :func:`discharge` at the hover thrust by ``dt`` s (the discharge is slow, so
    1 s steps resolve it) while the terminal voltage holds the cutoff and the battery
    can deliver the power (past its maximum the terminal voltage is ocv / 2).
    """
    thrusts = jnp.full(num_rotors, weight / num_rotors)

    def flying(charge):
        _, volts = discharge(charge, thrusts, battery, 0.0)
        ocv = open_circuit_voltage(charge)
        return (volts >= battery.cutoff_voltage) & (volts > 0.5 * ocv) & (charge > 0)

    def body(carry):
        charge, t = carry
        return discharge(charge, thrusts, battery, dt)[0], t + dt

    one = jnp.ones((), thrusts.dtype)
    _, seconds = jax.lax.while_loop(lambda c: flying(c[0]), body, (one, 0.0 * one))
    return float(seconds)
