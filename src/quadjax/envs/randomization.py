"""Domain randomisation: per-episode physical parameters drawn around a preset.

A randomisation maps parameter names to ``(low, high)`` multiplicative factor ranges; see
``configs/randomization/default.yaml``. Sampling happens inside jit, so every drone in a
batch, and every episode after an auto-reset, flies freshly drawn physics.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax
import jax.numpy as jnp

from quadjax.params import QuadParams

__all__ = ["RANDOMIZABLE", "Randomization", "load_randomization", "sample_params"]

RANDOMIZABLE = ("mass", "inertia", "k_thrust", "k_drag", "motor_tau", "rotor_inertia")


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Multiplicative ranges per parameter: ``{name: (low, high)}`` with 0 < low <= high."""

    ranges: tuple[tuple[str, float, float], ...] = ()

    @classmethod
    def from_dict(cls, data) -> Randomization:
        """Validate and build from a mapping ``{name: [low, high]}``."""
        if not isinstance(data, dict):
            raise ValueError(f"randomization: expected a mapping, got {type(data).__name__}")
        out = []
        for name, rng in data.items():
            if name not in RANDOMIZABLE:
                raise ValueError(
                    f"randomization: unknown parameter {name!r}; expected one of {RANDOMIZABLE}"
                )
            ok = isinstance(rng, list | tuple) and len(rng) == 2
            ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in rng)
            if not ok or not 0 < rng[0] <= rng[1]:
                raise ValueError(
                    f"randomization.{name}: expected [low, high] with 0 < low <= high, got {rng!r}"
                )
            out.append((name, float(rng[0]), float(rng[1])))
        return cls(tuple(out))


def load_randomization(name_or_path: str | os.PathLike) -> Randomization:
    """Read ``configs/randomization/NAME.yaml`` or a YAML path (safe loader)."""
    import yaml

    from quadjax.params import config_dir

    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = config_dir().parent / "randomization" / f"{name_or_path}.yaml"
    if not path.exists():
        raise ValueError(f"randomization: no such file {str(path)!r}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise ValueError(f"randomization: {path} is not valid YAML: {err}") from err
    try:
        return Randomization.from_dict(data)
    except ValueError as err:
        raise ValueError(f"{err} (in {path})") from err


def sample_params(key, base: QuadParams, randomization: Randomization | None) -> QuadParams:
    """Draw one parameter set: each listed field times a uniform factor from its range."""
    if randomization is None or not randomization.ranges:
        return base
    keys = jax.random.split(key, len(randomization.ranges))
    changes = {}
    for k, (name, low, high) in zip(keys, randomization.ranges, strict=True):
        value = getattr(base, name)
        factor = jax.random.uniform(k, jnp.shape(value), value.dtype, low, high)
        changes[name] = value * factor
    return base.replace(**changes)
