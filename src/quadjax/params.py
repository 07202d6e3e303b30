"""Physical parameters of a multicopter as a JAX pytree, plus YAML presets.

Every numeric field is an array leaf, so ``jax.grad`` with respect to parameters and
``jax.vmap`` over a batch of parameter sets (domain randomisation) both work. The only
static (non-leaf) field is ``motor_dynamics``, which changes the state layout.

Units are SI throughout. Frames follow ``shared/model-spec.md``: body frame B1 with z
along the thrust axis, rotor i at ``arm_length * (cos a_i, sin a_i, 0)`` in B1.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "QuadParams",
    "FRAMES",
    "frame_layout",
    "load_params",
    "list_presets",
    "params_to_dict",
    "save_params",
    "stack_params",
]

# Rotor layouts by name: (angles in degrees, spin signs). Spin +1: the rotor turns about
# +z of the body (counter-clockwise seen from above); its drag torque on the body is -z.
FRAMES: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    # The source's "+" configuration: M1 at +x, M2 at +y, M3 at -x, M4 at -y (spec, 1.1).
    "+": ((0.0, 90.0, 180.0, 270.0), (1.0, -1.0, 1.0, -1.0)),
    # The source's "x" configuration matrices: M1 -45, M2 +45, M3 +135, M4 -135 degrees.
    "x": ((-45.0, 45.0, 135.0, -135.0), (1.0, -1.0, 1.0, -1.0)),
    # Hexacopters and octocopters: rotors evenly spaced, spins alternating.
    "hex+": (tuple(60.0 * i for i in range(6)), (1.0, -1.0) * 3),
    "hexx": (tuple(30.0 + 60.0 * i for i in range(6)), (1.0, -1.0) * 3),
    "octo+": (tuple(45.0 * i for i in range(8)), (1.0, -1.0) * 4),
    "octox": (tuple(22.5 + 45.0 * i for i in range(8)), (1.0, -1.0) * 4),
}


def frame_layout(frame: str | Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(angles_rad, spins)`` for a named frame or an explicit layout.

    Args:
        frame: one of ``FRAMES`` ("+", "x", "hex+", "hexx", "octo+", "octox"), or a
            mapping with ``angles_deg`` (rotor azimuths in B1, degrees) and ``spins``
            (+1 / -1 per rotor).

    Raises:
        ValueError: unknown frame name, mismatched rotor count, or spins not +-1.
    """
    if isinstance(frame, str):
        if frame not in FRAMES:
            raise ValueError(f"frame: unknown frame {frame!r}; expected one of {sorted(FRAMES)}")
        angles_deg, spins = FRAMES[frame]
    elif isinstance(frame, Mapping):
        extra = set(frame) - {"angles_deg", "spins"}
        missing = {"angles_deg", "spins"} - set(frame)
        if extra or missing:
            raise ValueError(
                "frame: an explicit layout needs exactly the keys 'angles_deg' and 'spins'"
                f" (missing {sorted(missing)}, unknown {sorted(extra)})"
            )
        angles_deg, spins = frame["angles_deg"], frame["spins"]
    else:
        raise ValueError(f"frame: expected a name or a mapping, got {type(frame).__name__}")
    angles = _as_float_array("frame.angles_deg", angles_deg, ndim=1)
    spins = _as_float_array("frame.spins", spins, ndim=1)
    if angles.shape != spins.shape:
        raise ValueError(
            f"frame: mismatched rotor count: {angles.size} angles but {spins.size} spins"
        )
    if angles.size < 3:
        raise ValueError(f"frame: a multicopter needs at least 3 rotors, got {angles.size}")
    if not np.all(np.abs(spins) == 1.0):
        raise ValueError(f"frame.spins: each spin must be +1 or -1, got {spins.tolist()}")
    return np.deg2rad(angles), spins


def _as_float_array(name: str, value: Any, ndim: int | None = None, size: int | None = None):
    """Convert a user value to a float64 NumPy array, naming the field on failure."""
    if isinstance(value, bool | str | bytes) or value is None:
        raise ValueError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    if isinstance(value, Sequence) and any(isinstance(v, bool | str | bytes) for v in value):
        raise ValueError(f"{name}: expected numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: expected a number, got {value!r}") from err
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected {ndim}-D value, got shape {arr.shape}")
    if size is not None and arr.size != size:
        raise ValueError(f"{name}: expected {size} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    return arr


def _leaf(x):
    """An array leaf in JAX's default float dtype (float32, or float64 under x64)."""
    return jnp.asarray(x, dtype=jnp.result_type(float))


@dataclasses.dataclass(frozen=True)
class QuadParams:
    """Physical parameters of one multicopter (or a batch of them along leading axes).

    Build with :meth:`QuadParams.create` (validated) or :func:`load_params`. Derived
    quantities (inverse inertia, allocation matrix, rotor positions) are computed inside
    the dynamics, not stored here, so a gradient or a randomised field stays consistent.
    """

    mass: jax.Array
    """Total mass m of the vehicle, kg (scalar)."""
    inertia: jax.Array
    """Diagonal (Ixx, Iyy, Izz) of the inertia of B1 about its centre of mass, kg m^2, (3,)."""
    arm_length: jax.Array
    """Distance d from the centre of mass to each rotor axis, m (scalar)."""
    k_thrust: jax.Array
    """Thrust coefficient k_T: F_i = k_T w_i^2 along body +z, N/(rad/s)^2 (scalar)."""
    k_drag: jax.Array
    """Rotor drag-torque coefficient: |tau_z,i| = k_drag w_i^2, N m/(rad/s)^2 (scalar)."""
    rotor_inertia: jax.Array
    """Inertia I_M of one rotor (bell + propeller) about its axis, kg m^2 (scalar)."""
    gravity: jax.Array
    """Gravitational acceleration g, m/s^2; gravity is (0, 0, -g) in the world frame."""
    motor_tau: jax.Array
    """First-order motor time constant tau_m, s (used when ``motor_dynamics`` is on)."""
    omega_min: jax.Array
    """Lowest rotor speed the motors hold, rad/s; commands are clipped to it."""
    omega_max: jax.Array
    """Highest rotor speed, rad/s; commands are clipped to it."""
    body_drag: jax.Array
    """Linear body drag (cx, cy, cz): force -c * v in the body frame, N s/m, (3,)."""
    rotor_angles: jax.Array
    """Azimuth a_i of rotor i in the body x-y plane, rad, (n,)."""
    rotor_spins: jax.Array
    """Spin sign s_i of rotor i: +1 about body +z (CCW from above), -1 otherwise, (n,)."""
    motor_dynamics: bool = dataclasses.field(default=False, metadata=dict(static=True))
    """If True, rotor speeds are extra state (x has 13 + n entries) and u is the command."""

    @classmethod
    def create(
        cls,
        *,
        mass: float,
        inertia: Sequence[float],
        arm_length: float,
        k_thrust: float,
        k_drag: float,
        rotor_inertia: float = 0.0,
        frame: str | Mapping[str, Any] = "x",
        gravity: float = 9.81,
        motor_tau: float = 0.02,
        omega_min: float = 0.0,
        omega_max: float | None = None,
        body_drag: Sequence[float] = (0.0, 0.0, 0.0),
        motor_dynamics: bool = False,
    ) -> QuadParams:
        """Build validated parameters for one vehicle.

        Args:
            mass: kg, > 0.
            inertia: (Ixx, Iyy, Izz), kg m^2, each > 0.
            arm_length: m, > 0.
            k_thrust: N/(rad/s)^2, > 0.
            k_drag: N m/(rad/s)^2, >= 0.
            rotor_inertia: kg m^2, >= 0 (0 disables the gyroscopic term).
            frame: "+", "x" (the source's quadrotor layouts), "hex+", "hexx", "octo+",
                "octox", or ``{"angles_deg": [...], "spins": [...]}``.
            gravity: m/s^2, >= 0.
            motor_tau: s, > 0.
            omega_min: rad/s, >= 0.
            omega_max: rad/s, > omega_min; default: 3x the hover speed.
            body_drag: (cx, cy, cz), N s/m, each >= 0.
            motor_dynamics: turn on first-order motor dynamics (rotor speeds in the state).

        Raises:
            ValueError: naming the offending field.
        """
        if not isinstance(motor_dynamics, bool):
            raise ValueError(
                f"motor_dynamics: expected True or False, got {type(motor_dynamics).__name__}"
            )
        angles, spins = frame_layout(frame)
        n = angles.size
        scalars = {
            "mass": (mass, "> 0"),
            "arm_length": (arm_length, "> 0"),
            "k_thrust": (k_thrust, "> 0"),
            "k_drag": (k_drag, ">= 0"),
            "rotor_inertia": (rotor_inertia, ">= 0"),
            "gravity": (gravity, ">= 0"),
            "motor_tau": (motor_tau, "> 0"),
            "omega_min": (omega_min, ">= 0"),
        }
        vals = {}
        for name, (value, rule) in scalars.items():
            v = float(_as_float_array(name, value, ndim=0))
            if (rule == "> 0" and not v > 0) or (rule == ">= 0" and not v >= 0):
                raise ValueError(f"{name}: must be {rule[0:2].strip()} 0, got {v}")
            vals[name] = v
        J = _as_float_array("inertia", inertia, ndim=1, size=3)
        if not np.all(J > 0):
            raise ValueError(f"inertia: each diagonal entry must be > 0, got {J.tolist()}")
        drag = _as_float_array("body_drag", body_drag, ndim=1, size=3)
        if not np.all(drag >= 0):
            raise ValueError(f"body_drag: each entry must be >= 0, got {drag.tolist()}")
        if omega_max is None:
            omega_max = 3.0 * math.sqrt(vals["mass"] * vals["gravity"] / (n * vals["k_thrust"]))
        w_max = float(_as_float_array("omega_max", omega_max, ndim=0))
        if not w_max > vals["omega_min"]:
            raise ValueError(f"omega_max: must be > omega_min ({vals['omega_min']}), got {w_max}")
        out = cls(
            mass=_leaf(vals["mass"]),
            inertia=_leaf(J),
            arm_length=_leaf(vals["arm_length"]),
            k_thrust=_leaf(vals["k_thrust"]),
            k_drag=_leaf(vals["k_drag"]),
            rotor_inertia=_leaf(vals["rotor_inertia"]),
            gravity=_leaf(vals["gravity"]),
            motor_tau=_leaf(vals["motor_tau"]),
            omega_min=_leaf(vals["omega_min"]),
            omega_max=_leaf(w_max),
            body_drag=_leaf(drag),
            rotor_angles=_leaf(angles),
            rotor_spins=_leaf(spins),
            motor_dynamics=motor_dynamics,
        )
        try:  # the values as stored: float32 by default turns 1e-300 into 0, 1e39 into inf
            return out.validate()
        except ValueError as err:
            dtype = jnp.result_type(float).name
            raise ValueError(f"{err} (out of range for {dtype})") from None

    @property
    def num_rotors(self) -> int:
        """Number of rotors n (static: from the shape of ``rotor_angles``)."""
        return int(self.rotor_angles.shape[-1])

    @property
    def state_dim(self) -> int:
        """Length of the state vector: 13, or 13 + n with motor dynamics."""
        return 13 + (self.num_rotors if self.motor_dynamics else 0)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape of a stacked parameter set (``()`` for one vehicle)."""
        return tuple(self.mass.shape)

    def replace(self, **changes: Any) -> QuadParams:
        """Return a copy with fields replaced (no validation: use inside jit)."""
        return dataclasses.replace(self, **changes)

    def validate(self) -> QuadParams:
        """Check a (possibly modified or stacked) parameter set on the host.

        Raises:
            ValueError: naming the first invalid field.
        """
        for f in dataclasses.fields(self):
            if f.name == "motor_dynamics":
                continue
            v = getattr(self, f.name)
            if isinstance(v, jax.core.Tracer):
                raise ValueError(f"{f.name}: validate() needs concrete values, not a tracer")
            a = np.asarray(v)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{f.name}: must be finite")
        positive = ("mass", "inertia", "arm_length", "k_thrust", "motor_tau")
        nonneg = ("k_drag", "rotor_inertia", "gravity", "omega_min", "body_drag")
        for name in positive:
            if not np.all(np.asarray(getattr(self, name)) > 0):
                raise ValueError(f"{name}: must be > 0")
        for name in nonneg:
            if not np.all(np.asarray(getattr(self, name)) >= 0):
                raise ValueError(f"{name}: must be >= 0")
        if not np.all(np.asarray(self.omega_max) > np.asarray(self.omega_min)):
            raise ValueError("omega_max: must be > omega_min")
        if self.rotor_angles.shape != self.rotor_spins.shape:
            raise ValueError(
                f"rotor_spins: mismatched rotor count: angles {self.rotor_angles.shape}"
                f" vs spins {self.rotor_spins.shape}"
            )
        if not np.all(np.abs(np.asarray(self.rotor_spins)) == 1):
            raise ValueError("rotor_spins: each spin must be +1 or -1")
        return self


jax.tree_util.register_dataclass(QuadParams)


def stack_params(params: Sequence[QuadParams]) -> QuadParams:
    """Stack parameter sets along a new leading axis (for ``vmap`` / per-drone physics)."""
    if not params:
        raise ValueError("stack_params: need at least one QuadParams")
    if len({(p.num_rotors, p.motor_dynamics) for p in params}) != 1:
        raise ValueError("stack_params: all parameter sets need the same rotors and motor model")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *params)


# ----------------------------------------------------------------------------- YAML presets

_YAML_META = {"name", "source", "units", "notes"}
_YAML_REQUIRED = {"mass", "inertia", "arm_length", "k_thrust", "k_drag", "frame"}
_YAML_OPTIONAL = {
    "rotor_inertia",
    "gravity",
    "motor_tau",
    "omega_min",
    "omega_max",
    "body_drag",
    "motor_dynamics",
}


def list_presets() -> list[str]:
    """Names of the vehicle presets (shipped in ``quadjax/configs/params``)."""
    from quadjax.resources import list_configs

    return list_configs("params")


def load_params(name_or_path: str | os.PathLike, **overrides: Any) -> QuadParams:
    """Load a parameter preset by name (``configs/params/NAME.yaml``) or from a YAML path.

    The file holds the arguments of :meth:`QuadParams.create`, plus the metadata keys
    ``name``, ``source`` (where the numbers come from, required) and ``units`` (must be
    ``SI``). Unknown or missing keys raise. ``overrides`` replace file values.

    Raises:
        ValueError: unknown preset (the message lists the presets), unreadable or
            malformed file, or invalid values.
    """
    import yaml  # local: YAML is only needed here

    from quadjax.resources import ConfigNotFoundError, load_yaml, read_config_text

    try:
        text, path = read_config_text("params", name_or_path)
    except ConfigNotFoundError as err:
        raise ConfigNotFoundError(f"load_params: {err}") from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as err:
        raise ValueError(f"load_params: {path} is not valid YAML: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"load_params: {path} must hold a mapping of parameter names")
    unknown = set(data) - _YAML_META - _YAML_REQUIRED - _YAML_OPTIONAL
    if unknown:
        raise ValueError(f"load_params: {path}: unknown keys {sorted(unknown)}")
    missing = (_YAML_REQUIRED | {"source", "units"}) - set(data)
    if missing:
        raise ValueError(f"load_params: {path}: missing keys {sorted(missing)}")
    if data["units"] != "SI":
        raise ValueError(
            f"units: {path}: only 'SI' is accepted (kg, m, s, rad/s), got {data['units']!r}"
        )
    kwargs = {k: v for k, v in data.items() if k not in _YAML_META}
    unknown = set(overrides) - _YAML_REQUIRED - _YAML_OPTIONAL
    if unknown:
        raise ValueError(f"load_params: unknown override keys {sorted(unknown)}")
    kwargs.update(overrides)
    try:
        return QuadParams.create(**kwargs)
    except ValueError as err:
        raise ValueError(f"{err} (in {path})") from err


def params_to_dict(params: QuadParams) -> dict[str, Any]:
    """Plain-Python view of one parameter set, in the YAML preset layout."""
    if params.batch_shape:
        raise ValueError("params_to_dict: expects one parameter set, not a batch")
    out: dict[str, Any] = {}
    for f in dataclasses.fields(params):
        if f.name in ("rotor_angles", "rotor_spins"):
            continue
        v = getattr(params, f.name)
        out[f.name] = v if isinstance(v, bool) else np.asarray(v).tolist()
    out["frame"] = {
        "angles_deg": np.rad2deg(np.asarray(params.rotor_angles, dtype=np.float64)).tolist(),
        "spins": np.asarray(params.rotor_spins).tolist(),
    }
    return out


def save_params(params: QuadParams, path: str | os.PathLike, source: str, **meta: str) -> Path:
    """Write a parameter set as a YAML preset that :func:`load_params` reads back.

    The file is written to a temporary name and renamed, so a crash leaves no half file.
    """
    import yaml

    path = Path(path)
    data: dict[str, Any] = {"source": source, "units": "SI", **meta, **params_to_dict(params)}
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        yaml.safe_dump(data, fh, sort_keys=False)
    os.replace(tmp, path)
    return path
