"""Pieces shared by the tasks: episode state, action mapping, physics advance, checks."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from quadjax.dynamics import hover_omega, specific_force
from quadjax.envs.task import StepResult
from quadjax.params import QuadParams
from quadjax.sim import step as sim_step

__all__ = [
    "EnvState",
    "TaskConfig",
    "new_episode",
    "apply_action",
    "action_hover",
    "estimate_hover_scale",
    "integrate_error",
    "finish_step",
    "ACTION_MODES",
    "action_size",
    "action_to_omega",
    "omega_to_action",
    "thrust_torque_basis",
    "thrust_torque_to_omega",
    "omega_to_thrust_torque",
    "command_to_omega",
    "omega_to_command",
    "sanitize_action",
    "advance",
    "extra_observation",
    "extra_observation_size",
    "check_number",
    "config_from_dict",
    "option_active",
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
    err_int: jax.Array
    """Time integral of the position error since the episode start (3, world, m s),
    clipped to +-``integral_limit``; observed when the task's ``integral_obs`` is on, so a
    memoryless policy can cancel steady offsets (integral action)."""
    hover_scale: jax.Array
    """Online estimate of the hover thrust over the nominal vehicle's (dimensionless, 1 at
    the start); with the task's ``hover_estimator_tau`` the action mapping is centred on
    it (:func:`action_hover`), else it stays 1."""
    last_omega: jax.Array
    """Rotor speed commands (n,) of the previous control period, rad/s (the hover
    command at the start): what the accelerometer reading is taken under."""


def new_episode(
    x, params: QuadParams, ref, nominal: QuadParams | None = None, config=None
) -> EnvState:
    """Episode state at step 0: no previous action, action mapping on ``nominal``."""
    u_hover = hover_omega(params if nominal is None else nominal)
    n_act = params.num_rotors if config is None else action_size(config, params.num_rotors)
    return EnvState(
        x=x,
        params=params,
        last_action=jnp.zeros(n_act, dtype=x.dtype),
        t=jnp.zeros((), jnp.int32),
        ref=ref,
        u_hover=u_hover,
        err_int=jnp.zeros(3, dtype=x.dtype),
        hover_scale=jnp.ones((), dtype=x.dtype),
        last_omega=u_hover,
    )


def action_hover(state: EnvState):
    """Rotor speeds (n,) that action 0 commands now: nominal hover x sqrt(hover estimate)."""
    return state.u_hover * jnp.sqrt(state.hover_scale)


_HOVER_SCALE_LIMITS = (0.5, 2.0)
"""Clip of the hover-thrust estimate, in nominal hover thrusts."""


def estimate_hover_scale(state: EnvState, config) -> jax.Array:
    """One update of the hover-thrust estimate from the accelerometer (cf. PX4's).

    The body-z specific force under the last rotor command, over what the nominal vehicle
    would give under it (``g * mean((omega / u_hover)^2)``, as ``u_hover`` hovers the
    nominal vehicle), is the true thrust per unit mass relative to nominal, rho, whatever
    the attitude; hover then needs ``1 / rho`` times the nominal thrust. A first-order
    filter with time constant ``config.hover_estimator_tau`` follows it; readings under
    less than a third of the nominal hover thrust (rotors near idle) are skipped.
    """
    p = state.params
    w = state.last_omega
    f_z = specific_force(state.x, w, p)[2]
    predicted = p.gravity * jnp.mean((w / state.u_hover) ** 2)
    valid = (predicted > p.gravity / 3.0) & (f_z > 0.0)
    # A non-finite state fails `valid` (NaN > 0 is false): the estimate is kept as it was.
    target = jnp.clip(predicted / jnp.where(valid, f_z, 1.0), *_HOVER_SCALE_LIMITS)
    gain = config.control_dt / config.hover_estimator_tau
    new = state.hover_scale + jnp.where(valid, gain * (target - state.hover_scale), 0.0)
    return new.astype(state.hover_scale.dtype)


def integrate_error(state: EnvState, err, config: TaskConfig) -> EnvState:
    """Add one control period of position error ``err`` (3,) to ``state.err_int``."""
    lim = config.integral_limit
    err = jnp.nan_to_num(err, nan=0.0, posinf=lim, neginf=-lim)
    return state._replace(err_int=jnp.clip(state.err_int + err * config.control_dt, -lim, lim))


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


ACTION_MODES = ("rotors", "thrust_torque")
"""Action parameterisations: one entry per rotor, or collective thrust + body torques."""


def action_size(config, num_rotors: int) -> int:
    """Length of the action vector under ``config.action_mode``."""
    return 4 if config.action_mode == "thrust_torque" else num_rotors


def thrust_torque_basis(params: QuadParams):
    """Per-rotor thrust pattern (n, 4) of the four ``thrust_torque`` action entries.

    Column 0 (collective) is all ones; columns 1-3 (roll, pitch, yaw torque) are the
    minimum-norm rotor patterns that give a pure torque about body x, y, z, each scaled to
    a largest entry of 1. They depend on the rotor layout only (azimuths, spin signs), which
    domain randomisation never changes, so they are the nominal vehicle's too. For the X
    quadrotor every entry is +-1.
    """
    a = params.rotor_angles
    layout = jnp.stack([jnp.sin(a), -jnp.cos(a), -params.rotor_spins.astype(a.dtype)])  # (3, n)
    # Minimum-norm torque patterns orthogonal to the collective: pinv of [1; layout].
    full = jnp.concatenate([jnp.ones_like(a)[None], layout], axis=0)  # (4, n)
    P = full.T @ jnp.linalg.inv(full @ full.T)  # (n, 4), exact for any rank-4 layout
    P = P[:, 1:] / jnp.max(jnp.abs(P[:, 1:]), axis=0, keepdims=True)
    return jnp.concatenate([jnp.ones_like(a)[:, None], P], axis=1)


def _thrust_fraction_limits(params: QuadParams, thrust_range: float, u_hover):
    """Range [lo, hi] of d with rotor thrust (1 + thrust_range d) x hover: motor limits too."""
    lo_w = jnp.max((params.omega_min / u_hover) ** 2)
    hi_w = jnp.min((params.omega_max / u_hover) ** 2)
    lo = jnp.maximum(-1.0, (lo_w - 1.0) / thrust_range)
    hi = jnp.minimum(1.0, (hi_w - 1.0) / thrust_range)
    return lo, hi


def thrust_torque_to_omega(action, params: QuadParams, thrust_range: float = 1.0, u_hover=None):
    """Map (collective, roll, pitch, yaw) in [-1, 1]^4 to rotor speeds, attitude first.

    Rotor i gets thrust ``(1 + thrust_range d_i) x`` its hover share with ``d = a_T +
    P a_tau`` (:func:`thrust_torque_basis`): a = 0 hovers, a_T = 1 alone doubles the
    thrust at ``thrust_range`` 1, a_x = 1 alone spreads the rotors over their whole range
    (zero to twice hover thrust, or the motor limit if lower). When rotors would
    saturate (thrust range or motor limits of the vehicle), the mixer gives up, in this
    order: yaw torque (scaled down), collective thrust (shifted up or down), and only
    then roll/pitch torque (scaled down), as flight controllers' mixers do: a saturated
    drone keeps the authority to right itself.
    """
    dtype = params.mass.dtype
    a = sanitize_action(action, dtype)
    u_hover = hover_omega(params) if u_hover is None else u_hover
    G = thrust_torque_basis(params)
    lo, hi = _thrust_fraction_limits(params, thrust_range, u_hover)
    rp = G[:, 1:3] @ a[1:3]
    spread = jnp.max(rp) - jnp.min(rp)
    rp = rp * jnp.minimum(1.0, (hi - lo) / jnp.maximum(spread, 1e-9))
    base = rp + jnp.clip(a[0], lo - jnp.min(rp), hi - jnp.max(rp))
    yaw = G[:, 3] * a[3]
    room = jnp.where(yaw > 0, hi - base, lo - base)  # signed room to the limit yaw moves to
    safe = jnp.where(yaw == 0, 1.0, yaw)
    k = jnp.where(yaw == 0, jnp.inf, room / safe)
    d = base + jnp.clip(jnp.min(k), 0.0, 1.0) * yaw
    w = u_hover * jnp.sqrt(jnp.maximum(1.0 + thrust_range * d, 0.0))
    return jnp.clip(w, params.omega_min[..., None], params.omega_max[..., None])


def omega_to_thrust_torque(omega, params: QuadParams, thrust_range: float = 1.0, u_hover=None):
    """Least-squares inverse of :func:`thrust_torque_to_omega` (exact when unsaturated)."""
    u_hover = hover_omega(params) if u_hover is None else u_hover
    d = ((omega / u_hover) ** 2 - 1.0) / thrust_range
    G = thrust_torque_basis(params)
    a = jnp.linalg.solve(G.T @ G, G.T @ d)
    return jnp.clip(a, -1.0, 1.0)


def command_to_omega(action, params: QuadParams, config, u_hover=None):
    """Rotor speeds for an action under ``config.action_mode`` and ``config.thrust_range``."""
    fn = thrust_torque_to_omega if config.action_mode == "thrust_torque" else action_to_omega
    return fn(action, params, config.thrust_range, u_hover)


def omega_to_command(omega, params: QuadParams, config, u_hover=None):
    """The action under ``config.action_mode`` that commands rotor speeds ``omega``."""
    fn = omega_to_thrust_torque if config.action_mode == "thrust_torque" else omega_to_action
    return fn(omega, params, config.thrust_range, u_hover)


def extra_observation_size(config) -> int:
    """Length of the optional observation tail: 3 per ``integral_obs`` / ``accel_obs``."""
    return 3 * (int(config.integral_obs) + int(config.accel_obs))


def extra_observation(state: EnvState, config) -> list:
    """The optional tail of every task's observation: error integral, accelerometer."""
    parts = [state.err_int] if config.integral_obs else []
    if config.accel_obs:
        parts.append(specific_force(state.x, state.last_omega, state.params))
    return parts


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
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if low is not None and (value <= low if strict_low else value < low):
        raise ValueError(f"{name}: must be {'>' if strict_low else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name}: must be <= {high}, got {value!r}")


def option_active(value) -> bool:
    """Whether an optional term is computed: a nonzero number, or an array.

    Traced options (the gymnax adapter passes them) always compute; a 0 weight adds 0.
    """
    return not isinstance(value, int | float) or value != 0


def config_from_dict(cls, data: dict[str, Any], what: str):
    """Build a config dataclass from a mapping; unknown keys raise ``ValueError``."""
    if not isinstance(data, dict):
        raise ValueError(f"{what} config: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{what} config: unknown options {sorted(unknown)}")
    return cls(**data)


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Options every task shares: control, initial-state spread, reward.

    Subclasses add their own and may change defaults. Frozen and hashable: safe as a jit
    static argument.
    """

    control_dt: float = 0.01
    """Control period, s (100 Hz)."""
    substeps: int = 2
    """RK4 physics sub-steps per control step."""
    episode_seconds: float = 5.0
    """Episode length before truncation, s."""
    pos_range: float = 0.2
    """Initial position offset: uniform in [-pos_range, pos_range]^3 around the start, m."""
    max_tilt_deg: float = 90.0
    """Initial tilt: uniform in [0, max_tilt_deg] degrees about a random horizontal axis."""
    vel_range: float = 1.0
    """Initial world velocity offset: uniform in [-vel_range, vel_range]^3, m/s."""
    rate_range: float = 1.0
    """Initial body rates: uniform in [-rate_range, rate_range]^3, rad/s."""
    max_pos_error: float = 0.6
    """Termination distance from the target / reference, m."""
    thrust_range: float = 1.0
    """a_i = +-1 maps to (1 +- thrust_range) x hover thrust per rotor (0 < . <= 1)."""
    action_mode: str = "rotors"
    """"rotors": one action per rotor around hover thrust (:func:`action_to_omega`);
    "thrust_torque": (collective, roll, pitch, yaw torque) through a mixer that keeps
    roll/pitch authority when rotors saturate (:func:`thrust_torque_to_omega`)."""
    obs_noise: float = 0.0
    """Standard deviation of Gaussian noise added to every observation entry."""
    integral_obs: bool = False
    """Append the position-error integral (3, m s) to the observation: lets a policy
    without memory hold position on a vehicle heavier or weaker than nominal."""
    integral_limit: float = 0.5
    """Anti-windup clip of the error integral, m s."""
    accel_obs: bool = False
    """Append the accelerometer reading (3, body frame, m/s^2; :func:`specific_force`
    under the last action's rotor command) to the observation: with the last action it
    shows the thrust per unit mass the rotors actually give, so a policy can tell from
    its first step that the vehicle is heavier or weaker than nominal."""
    hover_estimator_tau: float = 0.0
    """Time constant (s) of an online hover-thrust estimate from the accelerometer
    (:func:`estimate_hover_scale`) that re-centres the action mapping, so action 0
    hovers a heavier or weaker vehicle too; 0 keeps it on the nominal vehicle's hover.
    At least ``control_dt``."""
    w_pos: float = 2.0
    """Reward weight of the position error norm, 1/m."""
    w_pos_z: float = 0.0
    """Extra reward weight of the vertical position error ``|e_z|``, 1/m: altitude before
    lateral position, as a flight controller gives collective thrust priority when the
    thrust margin is small (a weak or heavy vehicle that tilts to move sideways sinks)."""
    w_vel: float = 0.2
    """Reward weight of the speed (hover) or velocity error (track), s/m."""
    w_rate: float = 0.05
    """Reward weight of the body-rate norm, s/rad."""
    w_action: float = 0.05
    """Reward weight of the squared action."""
    w_tilt: float = 0.0
    """Reward weight of the tilt ``1 - cos(tilt)`` (0 upright, 1 on its side, 2 upside
    down): keeps a policy upright, where its thrust holds altitude."""
    w_pos_fine: float = 0.0
    """Weight of a precision bonus ``w_pos_fine * exp(-|e| / pos_fine_scale)`` (e: the
    position error): a sharp peak at the target that rewards the last centimetres."""
    pos_fine_scale: float = 0.05
    """Length scale of the precision bonus, m."""
    alive_bonus: float = 1.0
    """Reward per step for staying in the episode."""
    crash_penalty: float = 10.0
    """Reward on the step that terminates is minus this."""

    def __post_init__(self):
        for name in ("control_dt", "episode_seconds", "max_pos_error", "thrust_range"):
            check_number(name, getattr(self, name), low=0.0, strict_low=True)
        check_number("thrust_range", self.thrust_range, high=1.0)
        check_number("substeps", self.substeps, low=1, integer=True)
        if self.action_mode not in ACTION_MODES:
            raise ValueError(
                f"action_mode: expected one of {list(ACTION_MODES)}, got {self.action_mode!r}"
            )
        check_number("max_tilt_deg", self.max_tilt_deg, low=0.0, high=180.0)
        check_number("pos_fine_scale", self.pos_fine_scale, low=0.0, strict_low=True)
        check_number("integral_limit", self.integral_limit, low=0.0, strict_low=True)
        check_number("hover_estimator_tau", self.hover_estimator_tau, low=0.0)
        if 0 < self.hover_estimator_tau < self.control_dt:
            raise ValueError(
                f"hover_estimator_tau: expected 0 (off) or >= control_dt "
                f"({self.control_dt} s), got {self.hover_estimator_tau!r}"
            )
        for name in ("integral_obs", "accel_obs"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        ranges = ("pos_range", "vel_range", "rate_range", "obs_noise")
        weights = ("w_pos", "w_pos_z", "w_vel", "w_rate", "w_action", "w_tilt", "w_pos_fine")
        for name in ranges + weights + ("alive_bonus", "crash_penalty"):
            check_number(name, getattr(self, name), low=0.0)

    @staticmethod
    def check_point(name: str, value) -> tuple[float, float, float]:
        """A 3-D point option (target, centre, start): three finite numbers, in metres."""
        if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 3:
            raise ValueError(f"{name}: expected 3 coordinates, got {value!r}")
        for i, v in enumerate(value):
            check_number(f"{name}[{i}]", v)
        return tuple(float(v) for v in value)

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_seconds / self.control_dt))

    @classmethod
    def from_dict(cls, data):
        """Build from a mapping (e.g. YAML); unknown keys raise ``ValueError``."""
        return config_from_dict(cls, data, cls.__name__.removesuffix("Config").lower())


def apply_action(state: EnvState, action, config: TaskConfig):
    """Check and map the action, then fly one control period.

    Returns ``(a, new_state, finite)``: the sanitised action, the advanced state (step
    count + 1) and whether the new drone state is finite.
    """
    p = state.params
    n = action_size(config, p.num_rotors)
    if jnp.shape(action) != (n,):
        raise ValueError(f"action: expected shape ({n},), got {jnp.shape(action)}")
    a = sanitize_action(action, state.x.dtype)
    u = command_to_omega(a, p, config, action_hover(state))
    x = advance(state.x, u, p, config.control_dt, config.substeps)
    new = state._replace(x=x, last_action=a, t=state.t + 1, last_omega=u)
    if config.hover_estimator_tau > 0:  # the reading after this period, for the next
        new = new._replace(hover_scale=estimate_hover_scale(new, config))
    return a, new, jnp.all(jnp.isfinite(x))


def finish_step(new: EnvState, a, finite, terminated, pos_err, vel_error, obs, config):
    """Truncation, reward and NaN-safe outputs shared by the tasks.

    ``pos_err`` is the world position error (3,), m; ``vel_error`` the speed or velocity
    error norm, m/s.

    Returns a :class:`~quadjax.envs.task.StepResult` (``final_obs`` is ``obs``); on a
    non-finite state the observation is zeros and the reward ``-crash_penalty``.
    """
    terminated = terminated | ~finite
    truncated = (~terminated) & (new.t >= config.episode_steps)
    pos_error = jnp.linalg.norm(pos_err)
    cost = (
        config.w_pos * pos_error
        + config.w_vel * vel_error
        + config.w_rate * jnp.linalg.norm(new.x[10:13])
        + config.w_action * jnp.sum(a * a)
    )
    if option_active(config.w_pos_z):
        cost = cost + config.w_pos_z * jnp.abs(pos_err[2])
    if option_active(config.w_tilt):  # 1 - R_zz of a unit quaternion (w, x, y, z)
        cost = cost + config.w_tilt * 2.0 * (new.x[4] ** 2 + new.x[5] ** 2)
    bonus = config.alive_bonus
    if option_active(config.w_pos_fine):
        bonus = bonus + config.w_pos_fine * jnp.exp(-pos_error / config.pos_fine_scale)
    reward = jnp.where(terminated, -config.crash_penalty, bonus - cost)
    reward = jnp.where(jnp.isfinite(reward), reward, -config.crash_penalty)
    obs = jnp.where(finite, obs, 0.0)
    metrics = {"pos_error": jnp.where(finite, pos_error, config.max_pos_error)}
    return StepResult(obs, new, reward, terminated, truncated, obs, metrics)
