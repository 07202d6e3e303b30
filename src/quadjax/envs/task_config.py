"""Options every task shares: control, initial-state spread, reward.

The rules are the field types (:mod:`quadjax.schema`): a task config is a frozen pydantic
dataclass, validated when built (also by ``dataclasses.replace``) and hashable, so it is
a jit static argument.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import Field

from quadjax.envs.actuators import ActuatorSection, PowertrainSection, latency_steps
from quadjax.envs.sensors import SensorSection, check_estimator
from quadjax.envs.surroundings import DisturbanceSection, WindSection
from quadjax.schema import (
    Count,
    NonNegative,
    Positive,
    config_dataclass,
    triple,
    validate,
)

__all__ = ["ACTION_MODES", "TaskConfig"]

ActionMode = Literal["rotors", "thrust_torque", "ctbr", "attitude", "pwm"]
ACTION_MODES = get_args(ActionMode)
"""Action parameterisations: one entry per rotor (rotor speeds, or PWM duties), collective
thrust + body torques, collective thrust + body rates (CTBR), or collective thrust + roll
and pitch angles + yaw rate."""
INNER_LOOP_MODES = ("ctbr", "attitude")
"""Action modes flown through the onboard PID loops (:mod:`quadjax.controllers.rate_pid`)."""

ThrustRange = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
Degrees180 = Annotated[float, Field(ge=0, le=180, allow_inf_nan=False)]
TiltDegrees = Annotated[float, Field(gt=0, lt=90, allow_inf_nan=False)]
Rates = triple(Positive)


MAX_BUFFER_STEPS = 10_000
"""Longest per-drone queue (actions, motion-capture frames) an option may make, steps."""
MAX_EPISODE_STEPS = 10_000_000
"""Longest episode, control steps."""


def _check_size(where: str, steps: int, width: int, what: str) -> None:
    """Refuse a per-drone buffer of ``steps`` entries beyond :data:`MAX_BUFFER_STEPS`."""
    if steps > MAX_BUFFER_STEPS:
        mib = steps * width * 4 / 2**20
        raise ValueError(
            f"{where}: {steps:,} {what} per drone ({mib:,.1f} MiB per drone in float32), "
            f"more than {MAX_BUFFER_STEPS:,}; shorten the latency, history or buffer"
        )


@config_dataclass
class TaskConfig:
    """Options every task shares: control, initial-state spread, reward.

    Subclasses add their own and may change defaults. Frozen and hashable: safe as a jit
    static argument.
    """

    control_dt: Positive = 0.01
    """Control period, s (100 Hz)."""
    substeps: Count = 2
    """RK4 physics sub-steps per control step."""
    episode_seconds: Positive = 5.0
    """Episode length before truncation, s."""
    pos_range: NonNegative = 0.2
    """Initial position offset: uniform in [-pos_range, pos_range]^3 around the start, m."""
    max_tilt_deg: Degrees180 = 90.0
    """Initial tilt: uniform in [0, max_tilt_deg] degrees about a random horizontal axis."""
    vel_range: NonNegative = 1.0
    """Initial world velocity offset: uniform in [-vel_range, vel_range]^3, m/s."""
    rate_range: NonNegative = 1.0
    """Initial body rates: uniform in [-rate_range, rate_range]^3, rad/s."""
    max_pos_error: Positive = 0.6
    """Termination distance from the target / reference, m."""
    thrust_range: ThrustRange = 1.0
    """a_i = +-1 maps to (1 +- thrust_range) x hover thrust per rotor (0 < . <= 1)."""
    action_mode: ActionMode = "rotors"
    """"rotors": one action per rotor around hover thrust (:func:`action_to_omega`);
    "thrust_torque": (collective, roll, pitch, yaw torque) through a mixer that keeps
    roll/pitch authority when rotors saturate (:func:`thrust_torque_to_omega`);
    "ctbr": (collective, body rates), the rates times ``max_rate``, flown by the
    Crazyflie firmware's rate PID at every physics sub-step; "attitude": (collective,
    roll and pitch angles times ``max_tilt_cmd_deg``, yaw rate), through the firmware's
    attitude loop too; "pwm": one PWM duty per rotor ((a + 1) / 2), through the
    powertrain's voltage-dependent thrust curve (needs ``powertrain``). A command beyond
    the vehicle's limits is clipped: actions to [-1, 1], torques and thrusts by the
    mixer (yaw first, then collective, then roll/pitch), rotor speeds to their range."""
    max_rate: Rates = (6.0, 6.0, 3.0)
    """Body rates (x, y, z) of a CTBR action of 1, rad/s (also the yaw rate of the
    attitude mode)."""
    max_tilt_cmd_deg: TiltDegrees = 30.0
    """Roll or pitch angle of an attitude action of 1, degrees."""
    obs_noise: NonNegative = 0.0
    """Standard deviation of Gaussian noise added to every observation entry."""
    integral_obs: bool = False
    """Append the position-error integral (3, m s) to the observation: lets a policy
    without memory hold position on a vehicle heavier or weaker than nominal."""
    integral_limit: Positive = 0.5
    """Anti-windup clip of the error integral, m s."""
    accel_obs: bool = False
    """Append the accelerometer reading (3, body frame, m/s^2; :func:`specific_force`
    under the last action's rotor command) to the observation: with the last action it
    shows the thrust per unit mass the rotors actually give, so a policy can tell from
    its first step that the vehicle is heavier or weaker than nominal."""
    hover_estimator_tau: NonNegative = 0.0
    """Time constant (s) of an online hover-thrust estimate from the accelerometer
    (:func:`estimate_hover_scale`) that re-centres the action mapping, so action 0
    hovers a heavier or weaker vehicle too; 0 keeps it on the nominal vehicle's hover.
    At least ``control_dt``."""
    w_pos: NonNegative = 2.0
    """Reward weight of the position error norm, 1/m."""
    w_pos_z: NonNegative = 0.0
    """Extra reward weight of the vertical position error ``|e_z|``, 1/m: altitude before
    lateral position, as a flight controller gives collective thrust priority when the
    thrust margin is small (a weak or heavy vehicle that tilts to move sideways sinks)."""
    w_vel: NonNegative = 0.2
    """Reward weight of the speed (hover) or velocity error (track), s/m."""
    w_rate: NonNegative = 0.05
    """Reward weight of the body-rate norm, s/rad."""
    w_action: NonNegative = 0.05
    """Reward weight of the squared action."""
    w_tilt: NonNegative = 0.0
    """Reward weight of the tilt ``1 - cos(tilt)`` (0 upright, 1 on its side, 2 upside
    down): keeps a policy upright, where its thrust holds altitude."""
    w_pos_fine: NonNegative = 0.0
    """Weight of a precision bonus ``w_pos_fine * exp(-|e| / pos_fine_scale)`` (e: the
    position error): a sharp peak at the target that rewards the last centimetres."""
    pos_fine_scale: Positive = 0.05
    """Length scale of the precision bonus, m."""
    alive_bonus: NonNegative = 1.0
    """Reward per step for staying in the episode."""
    crash_penalty: NonNegative = 10.0
    """Reward on the step that terminates is minus this."""
    wind: WindSection = None
    """Wind drawn per episode and drone (:class:`~quadjax.envs.surroundings.WindConfig`:
    mean speed, sinusoidal gusts, Dryden turbulence); None: still air. It acts through
    the vehicle's drag, so the vehicle needs ``aero`` or a ``body_drag``."""
    disturbance: DisturbanceSection = None
    """Random force and torque pushes
    (:class:`~quadjax.envs.surroundings.DisturbanceConfig`); None: none."""
    actuator: ActuatorSection = None
    """Latency, action history and motor noise
    (:class:`~quadjax.envs.actuators.ActuatorConfig`); None: none."""
    powertrain: PowertrainSection = None
    """Voltage-dependent thrust curve and battery
    (:class:`~quadjax.envs.actuators.PowertrainConfig`); None: ideal motors."""
    sensors: SensorSection = None
    """IMU, motion capture and a complementary filter
    (:class:`~quadjax.envs.sensors.SensorConfig`): the policy observes the estimate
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
            _check_size("sensors.mocap.latency", frames, 7, "motion-capture frames")
        if act is not None:
            _check_size("actuator", act.queue_length(self.control_dt), 8, "queued actions")
            if act.latency[1] >= self.episode_seconds:
                raise ValueError(
                    f"actuator.latency: up to {act.latency[1]} s, not shorter than the "
                    f"episode ({self.episode_seconds} s): no action would take effect"
                )
        if self.episode_steps < 1:
            raise ValueError(
                f"episode_seconds: {self.episode_seconds} s is shorter than one control "
                f"step ({self.control_dt} s)"
            )
        if self.episode_steps > MAX_EPISODE_STEPS:
            raise ValueError(
                f"episode_seconds: {self.episode_steps} control steps, more than "
                f"{MAX_EPISODE_STEPS:,}; evaluation would keep a record per step"
            )
        if self.action_mode == "pwm" and self.powertrain is None:
            raise ValueError(
                "action_mode: 'pwm' needs a powertrain (its thrust curve maps duties to "
                "thrust); set powertrain: {} for the Crazyflie's"
            )

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_seconds / self.control_dt))

    @classmethod
    def from_dict(cls, data: Any, prefix: str = ""):
        """Build from a mapping (e.g. YAML): errors name the key (under ``prefix``).

        Raises:
            ConfigError: unknown keys, wrong types or values out of range.
        """
        if not isinstance(data, dict):
            raise ValueError(f"{prefix or 'options'}: expected a mapping, got {data!r}")
        return validate(cls, data, prefix)
