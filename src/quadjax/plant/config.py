"""The plant's options: control period, action interface, onboard loops and hardware.

One frozen pydantic dataclass (:mod:`quadjax.schema`), validated when built and hashable,
so it is a jit static argument. Every task config holds one as its ``plant`` section.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import Field

from quadjax.plant.actuators import ActuatorSection, PowertrainSection, latency_steps
from quadjax.plant.sensors import SensorSection, check_estimator
from quadjax.plant.surroundings import DisturbanceSection, WindSection
from quadjax.schema import Count, NonNegative, Positive, config_dataclass, triple

__all__ = ["ACTION_MODES", "INNER_LOOP_MODES", "MAX_BUFFER_STEPS", "PlantConfig"]

ActionMode = Literal["rotors", "thrust_torque", "ctbr", "attitude", "velocity", "pwm"]
ACTION_MODES = get_args(ActionMode)
"""Action parameterisations: one entry per rotor (rotor speeds, or PWM duties), collective
thrust + body torques, collective thrust + body rates (CTBR), collective thrust + roll
and pitch angles + yaw rate, or a world-frame velocity + yaw rate."""
INNER_LOOP_MODES = ("ctbr", "attitude", "velocity")
"""Action modes flown through the onboard PID loops (:mod:`quadjax.controllers.rate_pid`)."""

ThrustRange = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
TiltDegrees = Annotated[float, Field(gt=0, lt=90, allow_inf_nan=False)]
Rates = triple(Positive)

MAX_BUFFER_STEPS = 10_000
"""Longest per-drone queue (actions, motion-capture frames) an option may make, steps."""


def check_size(where: str, steps: int, width: int, what: str) -> None:
    """Refuse a per-drone buffer of ``steps`` entries beyond :data:`MAX_BUFFER_STEPS`."""
    if steps > MAX_BUFFER_STEPS:
        mib = steps * width * 4 / 2**20
        raise ValueError(
            f"{where}: {steps:,} {what} per drone ({mib:,.1f} MiB per drone in float32), "
            f"more than {MAX_BUFFER_STEPS:,}; shorten the latency, history or buffer"
        )


@config_dataclass
class PlantConfig:
    """What lies between the policy and the airframe, and around it."""

    control_dt: Positive = 0.01
    """Control period, s (100 Hz)."""
    substeps: Count = 2
    """RK4 physics sub-steps per control step."""
    thrust_range: ThrustRange = 1.0
    """a_i = +-1 maps to (1 +- thrust_range) x hover thrust per rotor (0 < . <= 1)."""
    action_mode: ActionMode = "rotors"
    """"rotors": one action per rotor around hover thrust (:func:`action_to_omega`);
    "thrust_torque": (collective, roll, pitch, yaw torque) through a mixer that keeps
    roll/pitch authority when rotors saturate (:func:`thrust_torque_to_omega`);
    "ctbr": (collective, body rates), the rates times ``max_rate``, flown by the
    Crazyflie firmware's rate PID at every physics sub-step; "attitude": (collective,
    roll and pitch angles times ``max_tilt_cmd_deg``, yaw rate), through the firmware's
    attitude loop too; "velocity": (world velocity times ``max_velocity``, yaw rate),
    through a velocity loop on top of the attitude loop, as gym-pybullet-drones' VEL
    action type; "pwm": one PWM duty per rotor ((a + 1) / 2), through the
    powertrain's voltage-dependent thrust curve (needs ``powertrain``). A command beyond
    the vehicle's limits is clipped: actions to [-1, 1], torques and thrusts by the
    mixer (yaw first, then collective, then roll/pitch), rotor speeds to their range."""
    max_rate: Rates = (6.0, 6.0, 3.0)
    """Body rates (x, y, z) of a CTBR action of 1, rad/s (also the yaw rate of the
    attitude mode)."""
    max_tilt_cmd_deg: TiltDegrees = 30.0
    """Roll or pitch angle of an attitude action of 1, degrees (also the tilt limit of
    the velocity mode)."""
    max_velocity: Positive = 1.0
    """World velocity of a velocity action of 1 (each axis), m/s."""
    velocity_gain: Positive = 3.0
    """Gain of the velocity mode's loop: commanded acceleration per m/s of velocity
    error, 1/s (a first-order response of time constant 1 / gain)."""
    hover_estimator_tau: NonNegative = 0.0
    """Time constant (s) of an online hover-thrust estimate from the accelerometer
    (:func:`~quadjax.plant.state.estimate_hover_scale`) that re-centres the action
    mapping, so action 0 hovers a heavier or weaker vehicle too; 0 keeps it on the
    nominal vehicle's hover. At least ``control_dt``."""
    wind: WindSection = None
    """Wind drawn per episode and drone (:class:`~quadjax.plant.surroundings.WindConfig`:
    mean speed, sinusoidal gusts, Dryden turbulence); None: still air. It acts through
    the vehicle's drag, so the vehicle needs ``aero`` or a ``body_drag``."""
    disturbance: DisturbanceSection = None
    """Random force and torque pushes
    (:class:`~quadjax.plant.surroundings.DisturbanceConfig`); None: none."""
    actuator: ActuatorSection = None
    """Latency, action history and motor noise
    (:class:`~quadjax.plant.actuators.ActuatorConfig`); None: none."""
    powertrain: PowertrainSection = None
    """Voltage-dependent thrust curve and battery
    (:class:`~quadjax.plant.actuators.PowertrainConfig`); None: ideal motors."""
    sensors: SensorSection = None
    """IMU, motion capture and a complementary filter
    (:class:`~quadjax.plant.sensors.SensorConfig`): the policy observes the estimate
    instead of the true state; None: the true state."""

    def __post_init__(self):
        # The rules between fields; every other rule is a field's type.
        if 0 < self.hover_estimator_tau < self.control_dt:
            raise ValueError(
                f"hover_estimator_tau: expected 0 (off) or >= control_dt "
                f"({self.control_dt} s), got {self.hover_estimator_tau!r}"
            )
        act = self.actuator
        if act is not None and act.buffer_steps is not None:
            need = latency_steps(act.latency[1], self.control_dt)
            if act.buffer_steps < need:
                raise ValueError(
                    f"actuator.buffer_steps: {act.buffer_steps} control steps are shorter "
                    f"than the latency of up to {act.latency[1]} s ({need} steps of "
                    f"{self.control_dt} s)"
                )
        if self.sensors is not None:
            check_estimator(self.sensors.estimator, self.control_dt)
            frames = self.sensors.mocap_steps(self.control_dt) + 1
            check_size("sensors.mocap.latency", frames, 7, "motion-capture frames")
        if act is not None:
            check_size("actuator", act.queue_length(self.control_dt), 8, "queued actions")
        if self.action_mode == "pwm" and self.powertrain is None:
            raise ValueError(
                "action_mode: 'pwm' needs a powertrain (its thrust curve maps duties to "
                "thrust); set powertrain: {} for the Crazyflie's"
            )
