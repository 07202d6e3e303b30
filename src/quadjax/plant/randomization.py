"""Domain randomisation: per-episode physical parameters drawn around a preset.

A randomisation maps parameter names to ``(low, high)`` multiplicative factor ranges; see
``configs/randomization/default.yaml``. Sampling happens inside jit, so every drone in a
batch, and every episode after an auto-reset, flies freshly drawn physics.

Independent uniform factors rarely combine into an extreme vehicle (heavy *and* weak
motors: hover needs ``mass / k_thrust`` = 1.5x the nominal thrust at the ±20 % corner, and
only 1.4 % of uniform draws need more than 1.4x). The optional
``edge_probability`` draws, with that probability per episode, every factor at one end of
its range instead, so a robust policy trains on the corners it is later judged on.
"""

from __future__ import annotations

import dataclasses
import os

import jax
import jax.numpy as jnp
from pydantic import create_model

from quadjax.params import QuadParams
from quadjax.plant.surroundings import (
    DisturbanceConfig,
    DisturbanceSection,
    WindConfig,
    WindSection,
)
from quadjax.schema import STRICT, Positive, Probability, validate, value_range

__all__ = [
    "RANDOMIZABLE",
    "Randomization",
    "RandomizationSpec",
    "drawn_factors",
    "load_randomization",
    "sample_params",
]

RANDOMIZABLE = ("mass", "inertia", "k_thrust", "k_drag", "motor_tau", "rotor_inertia")


FactorRange = value_range(Positive)
"""Multiplicative factors ``[low, high]``, 0 < low <= high (dimensionless)."""

RandomizationSpec = create_model(
    "RandomizationSpec",
    __config__=STRICT,
    __doc__="A randomisation file: ``{parameter: [low, high], edge_probability: p}``, and "
    "optionally the episodes' ``wind`` and ``disturbance`` (as the task options).",
    edge_probability=(Probability, 0.0),
    wind=(WindSection, None),
    disturbance=(DisturbanceSection, None),
    **{name: (FactorRange | None, None) for name in RANDOMIZABLE},
)
"""The schema of ``configs/randomization/*.yaml``: a factor range per parameter."""


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Multiplicative ranges per parameter: ``{name: (low, high)}`` with 0 < low <= high.

    Frozen and hashable (a jit static argument); built or loaded, it is checked against
    :data:`RandomizationSpec`.
    """

    ranges: tuple[tuple[str, float, float], ...] = ()
    """``(name, low, high)`` per randomised parameter (factors, dimensionless)."""
    edge_probability: float = 0.0
    """Probability per episode of drawing every factor at ``low`` or ``high`` (each end with
    probability 1/2, independently per parameter and inertia axis) instead of uniformly."""
    wind: WindConfig | None = None
    """Wind drawn per episode (the task option of the same name), or None."""
    disturbance: DisturbanceConfig | None = None
    """Pushes per episode (the task option of the same name), or None."""

    def __post_init__(self):
        spec = {name: [low, high] for name, low, high in self.ranges}
        extra = {"wind": self.wind, "disturbance": self.disturbance}
        validate(
            RandomizationSpec,
            {**spec, "edge_probability": self.edge_probability, **extra},
            "randomization",
        )

    @classmethod
    def from_dict(cls, data, what: str = "") -> Randomization:
        """Validate and build from ``{name: [low, high], ..., "edge_probability": p}``.

        The ranges keep the mapping's order (it fixes which random draw each one takes).
        """
        spec = validate(RandomizationSpec, data, "randomization", what)
        other = ("edge_probability", "wind", "disturbance")
        ranges = tuple(
            (name, *getattr(spec, name))
            for name in data
            if name not in other and getattr(spec, name) is not None
        )
        return cls(ranges, spec.edge_probability, spec.wind, spec.disturbance)


def load_randomization(name_or_path: str | os.PathLike) -> Randomization:
    """Read ``configs/randomization/NAME.yaml`` or a YAML path (safe loader)."""
    from quadjax.resources import ConfigNotFoundError, read_config

    try:
        data, path = read_config("randomization", name_or_path)
    except ConfigNotFoundError as err:
        raise ConfigNotFoundError(f"randomization: {err}") from None
    return Randomization.from_dict(data, f"(in {path})")


def sample_params(key, base: QuadParams, randomization: Randomization | None) -> QuadParams:
    """Draw one parameter set: each listed field times a factor from its range.

    Factors are uniform in ``[low, high]``; with probability ``edge_probability`` (one draw
    for the whole set) each is ``low`` or ``high`` instead.
    """
    if randomization is None or not randomization.ranges:
        return base
    at_edge = False
    if randomization.edge_probability > 0:  # else the same draws as before the option
        key, k_edge = jax.random.split(key)
        at_edge = jax.random.bernoulli(k_edge, randomization.edge_probability)
    keys = jax.random.split(key, len(randomization.ranges))
    changes = {}
    for k, (name, low, high) in zip(keys, randomization.ranges, strict=True):
        value = getattr(base, name)
        factor = jax.random.uniform(k, jnp.shape(value), value.dtype, low, high)
        if randomization.edge_probability > 0:  # the upper half of the range -> high
            end = jnp.where(factor >= 0.5 * (low + high), high, low).astype(value.dtype)
            factor = jnp.where(at_edge, end, factor)
        changes[name] = value * factor
        if name == "motor_tau" and base.motor_tau_down is not None:  # one lag factor
            changes["motor_tau_down"] = base.motor_tau_down * factor
    return base.replace(**changes)


def drawn_factors(params: QuadParams, base: QuadParams):
    """The factors ``params / base`` of every randomisable entry, flattened (dimensionless).

    The inverse of :func:`sample_params` (1 where nothing was drawn, and for entries that
    are zero in ``base``, such as off-diagonal inertia): the vehicle's physics as numbers a
    network can read. Its length depends only on the preset's array shapes.
    """
    out = []
    for name in RANDOMIZABLE:
        nominal = jnp.asarray(getattr(base, name))
        value = jnp.asarray(getattr(params, name))
        nonzero = nominal != 0
        ratio = jnp.where(nonzero, value / jnp.where(nonzero, nominal, 1), 1)
        out.append(jnp.reshape(ratio, (-1,)))
    return jnp.concatenate(out)
