"""Physical parameters of a multicopter as a JAX pytree, plus YAML presets.

Every numeric field is an array leaf, so ``jax.grad`` with respect to parameters and
``jax.vmap`` over a batch of parameter sets (domain randomisation) both work. The only
static (non-leaf) field is ``motor_dynamics``, which changes the state layout.

Units are SI throughout. Frames follow docs/model.md: body frame B1 with z
along the thrust axis, rotor i at ``arm_length * (cos a_i, sin a_i, 0)`` in B1.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, model_validator

from quadjax.schema import (
    STRICT,
    ConfigError,
    Finite,
    NonNegative,
    Positive,
    as_tuple,
    one_of,
    triple,
    validate,
)

__all__ = [
    "ModelTerms",
    "QuadParams",
    "FRAMES",
    "frame_layout",
    "load_params",
    "list_presets",
    "params_from_dict",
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


def _spin(value: float) -> float:
    if value not in (1.0, -1.0):
        raise ValueError(f"each spin must be +1 or -1, got {value!r}")
    return value


Spin = Annotated[float, AfterValidator(_spin)]


class FrameLayout(BaseModel):
    """An explicit rotor layout: azimuths and spin signs, one entry per rotor."""

    model_config = STRICT

    angles_deg: list[Finite]
    """Azimuth a_i of rotor i in the body x-y plane, degrees."""
    spins: list[Spin]
    """Spin sign s_i: +1 about body +z (counter-clockwise seen from above), -1 otherwise."""

    @model_validator(mode="after")
    def _same_rotor_count(self):
        if len(self.angles_deg) != len(self.spins):
            raise ValueError(
                f"spins: mismatched rotor count: {len(self.angles_deg)} angles but "
                f"{len(self.spins)} spins"
            )
        if len(self.angles_deg) < 3:
            raise ValueError(
                f"angles_deg: a multicopter needs at least 3 rotors, got {len(self.angles_deg)}"
            )
        return self


FrameName = Literal[tuple(FRAMES)]
"""The layout names of :data:`FRAMES`."""


Frame = one_of(name=(str, FrameName), layout=((dict, FrameLayout), FrameLayout))
"""A layout name or an explicit layout."""


def _plain(value):
    """NumPy / JAX scalars and arrays as Python numbers and lists (strict types follow)."""
    if hasattr(value, "__array__") and not isinstance(value, bool | str | bytes):
        return np.asarray(value).tolist()
    return value


PositiveTriple = triple(Positive)
NonNegativeTriple = triple(NonNegative)
NonNegativePair = Annotated[tuple[NonNegative, NonNegative], BeforeValidator(as_tuple)]


def _inertia(value):
    """(Ixx, Iyy, Izz), each > 0, or a symmetric positive-definite 3x3 matrix."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"expected (Ixx, Iyy, Izz) or a 3x3 matrix, got {value!r}") from None
    if isinstance(value, bool | str) or arr.shape not in ((3,), (3, 3)):
        raise ValueError(f"expected (Ixx, Iyy, Izz) or a 3x3 matrix, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"must be finite, got {arr.tolist()}")
    if arr.shape == (3,):
        if not np.all(arr > 0):
            raise ValueError(f"each diagonal entry must be > 0, got {arr.tolist()}")
        return tuple(arr.tolist())
    scale = np.max(np.abs(arr))
    if np.max(np.abs(arr - arr.T)) > 1e-12 * scale:
        raise ValueError(f"the inertia matrix must be symmetric, got {arr.tolist()}")
    if not np.all(np.linalg.eigvalsh(arr) > 0):
        raise ValueError(f"the inertia matrix must be positive definite, got {arr.tolist()}")
    return tuple(tuple(row) for row in arr.tolist())


Inertia = Annotated[Any, AfterValidator(_inertia)]
"""Principal moments (Ixx, Iyy, Izz) or a full symmetric positive-definite matrix."""

AERO_FIELDS = ("parasitic_drag", "rotor_drag", "k_flap", "k_lift")
"""The coefficients of the aerodynamic terms (simulated when ``aero`` is on)."""


class VehicleSpec(BaseModel):
    """The physical parameters of one vehicle, as a preset file or ``create`` states them.

    Every validity rule of a vehicle is a type here, stated once: :meth:`QuadParams.create`
    and :meth:`QuadParams.validate` both check against this model.
    """

    model_config = STRICT

    mass: Positive
    """Total mass, kg."""
    inertia: Inertia
    """About the centre of mass, body frame, kg m^2: the diagonal (Ixx, Iyy, Izz), or the
    full symmetric positive-definite matrix [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz,
    Izz]] (products of inertia as the matrix's off-diagonal entries)."""
    arm_length: Positive
    """Centre of mass to each rotor axis, m."""
    k_thrust: Positive
    """Thrust coefficient, N/(rad/s)^2."""
    k_drag: NonNegative
    """Rotor drag-torque coefficient, N m/(rad/s)^2."""
    frame: Frame = "x"
    """A layout name ("+", "x": the source's quadrotors; "hex+", "hexx", "octo+",
    "octox") or an explicit :class:`FrameLayout`."""
    rotor_inertia: NonNegative = 0.0
    """One rotor (bell + propeller) about its axis, kg m^2 (0: no gyroscopic term)."""
    gravity: NonNegative = 9.81
    """Gravitational acceleration, m/s^2."""
    motor_tau: Positive = 0.02
    """First-order motor time constant, s (the rise time constant when
    ``motor_tau_down`` is set)."""
    motor_tau_down: Positive | None = None
    """Fall time constant of the motors, s, when it differs from the rise
    (``motor_tau``): brushed motors spin down more slowly or quickly than they spin up
    (crazyflow's rotor model). Default (null): ``motor_tau`` (symmetric)."""
    omega_min: NonNegative = 0.0
    """Lowest rotor speed, rad/s."""
    omega_max: Positive | None = None
    """Highest rotor speed, rad/s, > omega_min; default 3x the hover speed."""
    body_drag: NonNegativeTriple = (0.0, 0.0, 0.0)
    """Linear body drag (cx, cy, cz), body frame, N s/m."""
    motor_dynamics: bool = False
    """Rotor speeds as state (x has 13 + n entries), the input u is the command."""
    parasitic_drag: NonNegativeTriple = (0.0, 0.0, 0.0)
    """Quadratic parasitic drag (c_Dx, c_Dy, c_Dz) at the centre of mass, body frame:
    D = -|v_a| diag(c_D) v_a on the airspeed v_a, N/(m/s)^2."""
    rotor_drag: NonNegativePair = (0.0, 0.0)
    """Rotor drag (k_d, k_z): H-force -w_i diag(k_d, k_d, k_z) v_i at each hub from the
    hub's airspeed v_i, N/((rad/s) m/s) = kg/rad (RotorPy's k_d, k_z)."""
    k_flap: NonNegative = 0.0
    """Blade-flapping moment -k_flap w_i (v_i x e_z) per rotor, N m/((rad/s) m/s)."""
    k_lift: NonNegative = 0.0
    """Translational lift k_lift (v_i,x^2 + v_i,y^2) added to each rotor's thrust,
    N/(m/s)^2 (RotorPy's k_h)."""
    aero: bool | None = None
    """Simulate the aerodynamic terms (parasitic drag, rotor drag, flapping, translational
    lift); default (null): on when any of their coefficients is nonzero. ``true`` keeps
    them in the model at zero coefficients (a fit that starts from 0)."""
    full_inertia: bool | None = None
    """Products of inertia in the equations; default (null): on when the inertia matrix
    has a nonzero off-diagonal entry."""
    ground_effect: bool = False
    """Ground effect (Cheeseman-Bennett 1955) below each rotor, over a horizontal ground
    plane at ``ground_height``; needs ``rotor_radius`` > 0."""
    rotor_radius: NonNegative = 0.0
    """Propeller radius R_p, m (ground effect)."""
    ground_height: Finite = 0.0
    """Height of the ground plane in the world frame, m (ground effect)."""

    @model_validator(mode="before")
    @classmethod
    def _plain_values(cls, data):
        return {k: _plain(v) for k, v in data.items()} if isinstance(data, dict) else data

    @model_validator(mode="after")
    def _speed_range(self):
        if self.omega_max is not None and not self.omega_max > self.omega_min:
            raise ValueError(
                f"omega_max: must be > omega_min ({self.omega_min}), got {self.omega_max}"
            )
        if self.aero is False:
            for name in AERO_FIELDS:
                if np.any(np.asarray(getattr(self, name)) != 0):
                    raise ValueError(
                        f"{name}: nonzero, but aero is false (the term would be ignored); "
                        "set aero: true or leave it out"
                    )
        if self.full_inertia is False and np.any(self.products_of_inertia() != 0):
            raise ValueError(
                "inertia: the matrix has products of inertia, but full_inertia is false "
                "(they would be ignored); set full_inertia: true or leave it out"
            )
        if self.ground_effect and not self.rotor_radius > 0:
            raise ValueError(
                f"rotor_radius: ground effect needs a rotor radius > 0 m, got {self.rotor_radius}"
            )
        return self

    def principal_inertia(self) -> np.ndarray:
        """The diagonal (Ixx, Iyy, Izz) of the inertia, kg m^2."""
        arr = np.asarray(self.inertia, dtype=np.float64)
        return np.diag(arr).copy() if arr.ndim == 2 else arr

    def products_of_inertia(self) -> np.ndarray:
        """The off-diagonal entries (Ixy, Ixz, Iyz) of the inertia matrix, kg m^2."""
        arr = np.asarray(self.inertia, dtype=np.float64)
        return arr[[0, 0, 1], [1, 2, 2]] if arr.ndim == 2 else np.zeros(3)


class PresetFile(VehicleSpec):
    """A vehicle preset file (``configs/params/NAME.yaml``): the vehicle plus its record."""

    source: str
    """Where the numbers come from (required: every preset cites its source)."""
    units: Literal["SI"]
    """Always ``SI`` (kg, m, s, rad/s)."""
    name: str | None = None
    """The preset's name."""
    notes: str | None = None
    """Free text."""


def frame_layout(frame: str | Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(angles_rad, spins)`` for a named frame or an explicit layout.

    Args:
        frame: one of ``FRAMES`` ("+", "x", "hex+", "hexx", "octo+", "octox"), or a
            mapping with ``angles_deg`` (rotor azimuths in B1, degrees) and ``spins``
            (+1 / -1 per rotor).

    Raises:
        ConfigError: unknown frame name, mismatched rotor count, or spins not +-1.
    """
    layout = validate(Frame, frame, "frame")
    if isinstance(layout, str):
        layout = FrameLayout(angles_deg=list(FRAMES[layout][0]), spins=list(FRAMES[layout][1]))
    return np.deg2rad(np.asarray(layout.angles_deg)), np.asarray(layout.spins)


_AS_GIVEN = (
    "mass",
    "arm_length",
    "k_thrust",
    "k_drag",
    "rotor_inertia",
    "gravity",
    "motor_tau",
    "omega_min",
    "body_drag",
    "parasitic_drag",
    "rotor_drag",
    "k_flap",
    "k_lift",
    "rotor_radius",
    "ground_height",
)
"""The array fields stored as the spec states them (the rest are derived or resolved)."""


class ModelTerms(NamedTuple):
    """Which terms the equations of motion carry: the static switches of :class:`QuadParams`."""

    motor_dynamics: bool = False
    aero: bool = False
    full_inertia: bool = False
    ground_effect: bool = False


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
    """Diagonal (Ixx, Iyy, Izz) of the inertia of B1 about its centre of mass, body frame,
    kg m^2, (3,)."""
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
    """First-order motor time constant tau_m, s (used when ``motor_dynamics`` is on): the
    rise time constant, while the command is above the rotor speed."""
    motor_tau_down: jax.Array | None
    """Fall time constant, s, while the command is below the rotor speed; None for a
    symmetric motor (then ``motor_tau`` both ways, and nothing is stored or computed)."""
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
    products_of_inertia: jax.Array
    """Off-diagonal entries (Ixy, Ixz, Iyz) of the inertia matrix J, body frame, kg m^2,
    (3,); used when ``full_inertia`` is on."""
    parasitic_drag: jax.Array
    """Quadratic parasitic drag (c_Dx, c_Dy, c_Dz): D = -|v_a| diag(c_D) v_a at the centre
    of mass on the body-frame airspeed v_a, N/(m/s)^2, (3,)."""
    rotor_drag: jax.Array
    """Rotor drag (k_d, k_z): H_i = -w_i diag(k_d, k_d, k_z) v_i at hub i from its
    body-frame airspeed v_i, kg/rad, (2,)."""
    k_flap: jax.Array
    """Flapping moment M_i = -k_flap w_i (v_i x e_z), body frame, kg m/rad (scalar)."""
    k_lift: jax.Array
    """Translational lift: rotor thrust + k_lift (v_i,x^2 + v_i,y^2), kg/m (scalar)."""
    rotor_radius: jax.Array
    """Propeller radius R_p, m (scalar; ground effect)."""
    ground_height: jax.Array
    """World-frame height of the ground plane, m (scalar; ground effect)."""
    motor_dynamics: bool = dataclasses.field(default=False, metadata=dict(static=True))
    """If True, rotor speeds are extra state (x has 13 + n entries) and u is the command."""
    aero: bool = dataclasses.field(default=False, metadata=dict(static=True))
    """If True, the aerodynamic terms (parasitic and rotor drag, flapping, translational
    lift) are in the equations; off, they cost nothing."""
    full_inertia: bool = dataclasses.field(default=False, metadata=dict(static=True))
    """If True, the products of inertia are in the equations."""
    ground_effect: bool = dataclasses.field(default=False, metadata=dict(static=True))
    """If True, each rotor's thrust gains the Cheeseman-Bennett ground-effect factor."""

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
        motor_tau_down: float | None = None,
        omega_min: float = 0.0,
        omega_max: float | None = None,
        body_drag: Sequence[float] = (0.0, 0.0, 0.0),
        motor_dynamics: bool = False,
        parasitic_drag: Sequence[float] = (0.0, 0.0, 0.0),
        rotor_drag: Sequence[float] = (0.0, 0.0),
        k_flap: float = 0.0,
        k_lift: float = 0.0,
        aero: bool | None = None,
        full_inertia: bool | None = None,
        ground_effect: bool = False,
        rotor_radius: float = 0.0,
        ground_height: float = 0.0,
    ) -> QuadParams:
        """Build validated parameters for one vehicle.

        Args:
            mass: kg, > 0.
            inertia: (Ixx, Iyy, Izz), kg m^2, each > 0, or a symmetric positive-definite
                3x3 matrix (products of inertia off the diagonal).
            arm_length: m, > 0.
            k_thrust: N/(rad/s)^2, > 0.
            k_drag: N m/(rad/s)^2, >= 0.
            rotor_inertia: kg m^2, >= 0 (0 disables the gyroscopic term).
            frame: "+", "x" (the source's quadrotor layouts), "hex+", "hexx", "octo+",
                "octox", or ``{"angles_deg": [...], "spins": [...]}``.
            gravity: m/s^2, >= 0.
            motor_tau: s, > 0 (the rise time constant if ``motor_tau_down`` is given).
            motor_tau_down: fall time constant, s, > 0; default ``motor_tau``.
            omega_min: rad/s, >= 0.
            omega_max: rad/s, > omega_min; default: 3x the hover speed.
            body_drag: (cx, cy, cz), N s/m, each >= 0.
            motor_dynamics: turn on first-order motor dynamics (rotor speeds in the state).
            parasitic_drag: (c_Dx, c_Dy, c_Dz), N/(m/s)^2, each >= 0.
            rotor_drag: (k_d, k_z), kg/rad, each >= 0.
            k_flap: kg m/rad, >= 0.
            k_lift: kg/m, >= 0.
            aero: simulate the aerodynamic terms; default: when a coefficient is nonzero.
            full_inertia: products of inertia in the equations; default: when the inertia
                matrix has nonzero off-diagonal entries.
            ground_effect: Cheeseman-Bennett ground effect over a plane at ``ground_height``
                (m, world frame), for propellers of radius ``rotor_radius`` (m, > 0).

        Raises:
            ValueError: naming the offending field.
        """
        # The arguments as one mapping: VehicleSpec holds every rule.
        return cls.from_spec(
            validate(VehicleSpec, {k: v for k, v in locals().items() if k != "cls"})
        )

    @classmethod
    def from_spec(cls, spec: VehicleSpec) -> QuadParams:
        """Parameters from a validated :class:`VehicleSpec` (or a preset file's).

        Raises:
            ConfigError: a value that does not survive storage in JAX's float dtype.
        """
        angles, spins = frame_layout(spec.frame)
        w_max = spec.omega_max
        if w_max is None:
            w_max = 3.0 * math.sqrt(spec.mass * spec.gravity / (angles.size * spec.k_thrust))
        aero = spec.aero
        if aero is None:
            aero = any(np.any(np.asarray(getattr(spec, f)) != 0) for f in AERO_FIELDS)
        products = spec.products_of_inertia()
        full = bool(np.any(products != 0)) if spec.full_inertia is None else spec.full_inertia
        out = cls(
            **{name: _leaf(getattr(spec, name)) for name in _AS_GIVEN},
            inertia=_leaf(spec.principal_inertia()),
            omega_max=_leaf(w_max),
            motor_tau_down=None if spec.motor_tau_down is None else _leaf(spec.motor_tau_down),
            rotor_angles=_leaf(angles),
            rotor_spins=_leaf(spins),
            products_of_inertia=_leaf(products),
            motor_dynamics=spec.motor_dynamics,
            aero=bool(aero),
            full_inertia=full,
            ground_effect=spec.ground_effect,
        )
        try:  # the values as stored: float32 by default turns 1e-300 into 0, 1e39 into inf
            return out.validate()
        except ValueError as err:
            dtype = jnp.result_type(float).name
            raise ConfigError(f"{err} (out of range for {dtype})") from None

    @property
    def num_rotors(self) -> int:
        """Number of rotors n (static: from the shape of ``rotor_angles``)."""
        return int(self.rotor_angles.shape[-1])

    @property
    def state_dim(self) -> int:
        """Length of the state vector: 13, or 13 + n with motor dynamics."""
        return 13 + (self.num_rotors if self.motor_dynamics else 0)

    @property
    def model_terms(self) -> ModelTerms:
        """The static switches ``(motor_dynamics, aero, full_inertia, ground_effect)``."""
        return ModelTerms(self.motor_dynamics, self.aero, self.full_inertia, self.ground_effect)

    @property
    def inertia_matrix(self) -> jax.Array:
        """The inertia matrix J (..., 3, 3), kg m^2 (products included when on)."""
        Ixx, Iyy, Izz = (self.inertia[..., k] for k in range(3))
        if self.full_inertia:
            Ixy, Ixz, Iyz = (self.products_of_inertia[..., k] for k in range(3))
        else:
            Ixy = Ixz = Iyz = jnp.zeros_like(Ixx)
        rows = [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]
        return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape of a stacked parameter set (``()`` for one vehicle)."""
        return tuple(self.mass.shape)

    def replace(self, **changes: Any) -> QuadParams:
        """Return a copy with fields replaced (no validation: use inside jit)."""
        return dataclasses.replace(self, **changes)

    def validate(self) -> QuadParams:
        """Check a (possibly modified or stacked) parameter set on the host.

        Each vehicle of a batch is checked against :class:`VehicleSpec`, the rules
        :meth:`create` applies.

        Raises:
            ConfigError: naming the first invalid field (and the batch index, if any).
        """
        for f in dataclasses.fields(self):
            if isinstance(getattr(self, f.name), jax.core.Tracer):
                raise ValueError(f"{f.name}: validate() needs concrete values, not a tracer")
        if self.rotor_angles.shape != self.rotor_spins.shape:
            raise ValueError(
                f"rotor_spins: mismatched rotor count: angles {self.rotor_angles.shape}"
                f" vs spins {self.rotor_spins.shape}"
            )
        host = jax.tree_util.tree_map(np.asarray, self)
        for index in np.ndindex(*self.batch_shape):
            one = jax.tree_util.tree_map(lambda a, i=index: a[i], host)
            where = f" (vehicle {list(index)} of the batch)" if index else ""
            validate(VehicleSpec, params_to_dict(one), what=where)
        return self


jax.tree_util.register_dataclass(QuadParams)


def stack_params(params: Sequence[QuadParams]) -> QuadParams:
    """Stack parameter sets along a new leading axis (for ``vmap`` / per-drone physics)."""
    if not params:
        raise ValueError("stack_params: need at least one QuadParams")
    if len({(p.num_rotors, *p.model_terms, p.motor_tau_down is None) for p in params}) != 1:
        raise ValueError(
            "stack_params: all parameter sets need the same rotors and model terms "
            "(motor_dynamics, aero, full_inertia, ground_effect, and motor_tau_down given "
            "for all or none)"
        )
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *params)


# ----------------------------------------------------------------------------- YAML presets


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
    from quadjax.resources import ConfigNotFoundError, read_config

    try:
        data, path = read_config("params", name_or_path)
    except ConfigNotFoundError as err:
        raise ConfigNotFoundError(f"load_params: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"load_params: {path} must hold a mapping of parameter names")
    unknown = set(overrides) - set(VehicleSpec.model_fields)
    if unknown:
        raise ValueError(f"load_params: unknown override keys {sorted(unknown)}")
    preset = validate(PresetFile, {**data, **overrides}, what=f"(in {path})")
    try:
        return QuadParams.from_spec(preset)
    except ConfigError as err:
        raise ConfigError(f"{err} (in {path})") from None


def params_to_dict(params: QuadParams) -> dict[str, Any]:
    """Plain-Python view of one parameter set, in the YAML preset layout."""
    if params.batch_shape:
        raise ValueError("params_to_dict: expects one parameter set, not a batch")
    out: dict[str, Any] = {}
    for f in dataclasses.fields(params):
        if f.name in ("rotor_angles", "rotor_spins", "products_of_inertia"):
            continue
        v = getattr(params, f.name)
        if v is None:  # an optional leaf that is off (motor_tau_down)
            continue
        out[f.name] = v if isinstance(v, bool) else np.asarray(v).tolist()
    if params.full_inertia or np.any(np.asarray(params.products_of_inertia) != 0):
        # the stored products as they are (validate() then refuses them if switched off)
        matrix = params.replace(full_inertia=True).inertia_matrix
        out["inertia"] = np.asarray(matrix, dtype=np.float64).tolist()
    out["frame"] = {
        "angles_deg": np.rad2deg(np.asarray(params.rotor_angles, dtype=np.float64)).tolist(),
        "spins": np.asarray(params.rotor_spins).tolist(),
    }
    return out


def params_from_dict(data: dict[str, Any], where: str = "params") -> QuadParams:
    """The parameter set :func:`params_to_dict` gave (validated as a preset file is).

    Raises:
        ConfigError: invalid or missing values, naming ``where``.
    """
    preset = validate(PresetFile, {"source": where, "units": "SI", **data}, what=f"({where})")
    return QuadParams.from_spec(preset)


def save_params(params: QuadParams, path: str | os.PathLike, source: str, **meta: str) -> Path:
    """Write a parameter set as a YAML preset that :func:`load_params` reads back.

    The file is written to a temporary name and renamed, so a crash leaves no half file.
    """
    from quadjax.files import write_text
    from quadjax.resources import dump_yaml

    data: dict[str, Any] = {"source": source, "units": "SI", **meta, **params_to_dict(params)}
    return write_text(path, dump_yaml(data))
