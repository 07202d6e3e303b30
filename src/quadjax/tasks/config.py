"""Options every task shares, in sections: ``plant``, ``initial``, ``observation``, ``reward``.

A task config is a frozen pydantic dataclass (:mod:`quadjax.schema`), validated when
built and hashable, so it is a jit static argument. Its top level holds the episode
(``episode_seconds``, ``max_pos_error``) and the task's own options (a hover target, a
trajectory); the sections hold what every task shares. In a mapping (YAML, keyword
options) a section's option may also be given by its own name at the top level:
``control_dt: 0.02`` means ``plant: {control_dt: 0.02}`` (:meth:`TaskConfig.section_of`).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Annotated, Any

from pydantic import Field

from quadjax.plant.config import PlantConfig
from quadjax.schema import (
    ConfigError,
    NonNegative,
    Positive,
    config_dataclass,
    section,
    validate,
)

__all__ = [
    "InitialConfig",
    "ObservationConfig",
    "RewardConfig",
    "TaskConfig",
    "traced_config",
]

Degrees180 = Annotated[float, Field(ge=0, le=180, allow_inf_nan=False)]

MAX_EPISODE_STEPS = 10_000_000
"""Longest episode, control steps."""


@config_dataclass
class InitialConfig:
    """The spread of the initial state around a task's start."""

    pos_range: NonNegative = 0.2
    """Initial position offset: uniform in [-pos_range, pos_range]^3 around the start, m."""
    max_tilt_deg: Degrees180 = 90.0
    """Initial tilt: uniform in [0, max_tilt_deg] degrees about a random horizontal axis."""
    vel_range: NonNegative = 1.0
    """Initial world velocity offset: uniform in [-vel_range, vel_range]^3, m/s."""
    rate_range: NonNegative = 1.0
    """Initial body rates: uniform in [-rate_range, rate_range]^3, rad/s."""


@config_dataclass
class ObservationConfig:
    """What every task's observation may add to its own: noise, integral, accelerometer."""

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
    fine_error_scale: Positive | None = None
    """Length scale (m) of a second view of the position error, ``tanh(e / scale)`` (3),
    appended to the observation, or None. An observation normaliser scales the error by
    the spread of the starts (decimetres to metres) and leaves the last centimetres a
    tiny input; this view resolves them."""


@config_dataclass
class RewardConfig:
    """The shared reward: ``alive_bonus (+ precision bonus) - weighted costs``."""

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


SECTIONS = {
    "plant": PlantConfig,
    "initial": InitialConfig,
    "observation": ObservationConfig,
    "reward": RewardConfig,
}
"""The shared sections by name, and their base classes (a task may narrow a section to
a subclass with other defaults)."""


@config_dataclass
class TaskConfig:
    """Options every task shares: the episode, and the four sections.

    Subclasses add their own options and may give a section other defaults. Frozen and
    hashable: safe as a jit static argument.
    """

    episode_seconds: Positive = 5.0
    """Episode length before truncation, s."""
    max_pos_error: Positive = 0.6
    """Termination distance from the target / reference, m."""
    plant: section(PlantConfig, optional=False) = PlantConfig()
    """Control period, action interface, onboard loops, actuators, sensors, wind
    (:class:`~quadjax.plant.config.PlantConfig`)."""
    initial: section(InitialConfig, optional=False) = InitialConfig()
    """Spread of the initial state (:class:`InitialConfig`)."""
    observation: section(ObservationConfig, optional=False) = ObservationConfig()
    """Shared observation options (:class:`ObservationConfig`)."""
    reward: section(RewardConfig, optional=False) = RewardConfig()
    """Reward weights (:class:`RewardConfig`)."""

    def __post_init__(self):
        # The rules between sections; every other rule is a field's or a section's.
        act = self.plant.actuator
        if act is not None and act.latency[1] >= self.episode_seconds:
            raise ValueError(
                f"plant.actuator.latency: up to {act.latency[1]} s, not shorter than the "
                f"episode ({self.episode_seconds} s): no action would take effect"
            )
        if self.episode_steps < 1:
            raise ValueError(
                f"episode_seconds: {self.episode_seconds} s is shorter than one control "
                f"step ({self.plant.control_dt} s)"
            )
        if self.episode_steps > MAX_EPISODE_STEPS:
            raise ValueError(
                f"episode_seconds: {self.episode_steps} control steps, more than "
                f"{MAX_EPISODE_STEPS:,}; evaluation would keep a record per step"
            )

    @property
    def control_dt(self) -> float:
        """The plant's control period, s (``plant.control_dt``)."""
        return self.plant.control_dt

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_seconds / self.plant.control_dt))

    @classmethod
    def section_of(cls) -> dict[str, str]:
        """Each section option's name -> its section: the top-level short form's mapping."""
        return {f.name: name for name, base in SECTIONS.items() for f in dataclasses.fields(base)}

    @classmethod
    def from_dict(cls, data: Any, prefix: str = ""):
        """Build from a mapping (e.g. YAML): errors name the key (under ``prefix``).

        A section's option may sit at the top level under its own name
        (:meth:`section_of`); given both ways it is refused.

        Raises:
            ConfigError: unknown keys, wrong types or values out of range.
        """
        if not isinstance(data, dict):
            raise ValueError(f"{prefix or 'options'}: expected a mapping, got {data!r}")
        try:
            return validate(cls, _nested(cls, data, prefix), prefix)
        except ConfigError as err:  # name a top-level option where it was given
            message = str(err)
            owner = cls.section_of()
            for key in data:
                if key in owner:
                    dotted = f"{prefix}." if prefix else ""
                    message = re.sub(
                        rf"(?<![\w.]){re.escape(dotted + owner[key] + '.' + key)}(?![\w])",
                        dotted + key,
                        message,
                    )
            raise ConfigError(message) from None

    def replace(self, **options: Any):
        """A validated copy with ``options`` changed (section options by name or section).

        ``config.replace(action_mode="rotors", w_pos=1.0)`` changes ``plant.action_mode``
        and ``reward.w_pos``; a section given as a mapping changes only the options in it.
        """
        nested = _nested(type(self), options, "")
        changes = {}
        for name, value in nested.items():
            current = getattr(self, name, None)
            if name in SECTIONS and isinstance(value, dict):
                value = dataclasses.replace(current, **value)
            changes[name] = value
        return dataclasses.replace(self, **changes)

    def flat(self) -> dict[str, Any]:
        """Every option by its own name (top level and sections), e.g. for a table."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in SECTIONS:
                out.update({g.name: getattr(value, g.name) for g in dataclasses.fields(value)})
            else:
                out[f.name] = value
        return out


def _nested(cls, data: dict, prefix: str) -> dict:
    """``data`` with every top-level section option moved into its section's mapping."""
    owner = cls.section_of()
    out: dict[str, Any] = {}
    moved: dict[str, dict] = {}
    for key, value in data.items():
        name = owner.get(key)
        if name is None:
            out[key] = value
        else:
            moved.setdefault(name, {})[key] = value
    for name, options in moved.items():
        given = out.get(name)
        if given is None:
            out[name] = options
            continue
        where = f"{prefix}.{name}" if prefix else name
        if not isinstance(given, dict):
            raise ValueError(
                f"{where}: given as a section and by the option(s) {sorted(options)} at "
                "the top level; give each option once"
            )
        twice = sorted(set(given) & set(options))
        if twice:
            raise ValueError(f"{where}: {twice} given in the section and at the top level")
        out[name] = {**given, **options}
    return out


def traced_config(config: TaskConfig, options: dict):
    """A copy of ``config`` whose options by name (:meth:`TaskConfig.flat`) hold ``options``.

    No checks: the values may be tracers (the gymnax adapter's numeric options).
    """

    def view(obj, values):
        out = object.__new__(type(obj))
        for f in dataclasses.fields(obj):
            object.__setattr__(out, f.name, values(f.name, getattr(obj, f.name)))
        return out

    return view(
        config,
        lambda name, value: (
            view(value, lambda n, v: options.get(n, v))
            if name in SECTIONS
            else options.get(name, value)
        ),
    )
