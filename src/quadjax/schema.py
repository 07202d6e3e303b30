"""One schema for every configuration quadjax reads, in pydantic v2.

Vehicle presets (:class:`quadjax.params.VehicleSpec`), randomisation ranges
(:class:`quadjax.plant.randomization.RandomizationSpec`), task options (the task config
dataclasses, e.g. :class:`quadjax.tasks.hover.HoverConfig`) and training configs
(:mod:`quadjax.training.config`) are all pydantic models or pydantic dataclasses built
from the types below, so each rule is written once, as a type: ``Positive`` is a finite
number > 0 everywhere. Models are strict (``True`` is not a number, ``"3"`` is not an
integer; an integer is a number) and forbid unknown keys.

Errors are :class:`ConfigError` (a ``ValueError``) with one line per problem, each
naming its key in dotted form: ``ppo.learning_rate: must be > 0, got -1``.
:func:`quadjax.schema_export.json_schemas` exports the JSON Schema of every file kind for
editors (``quadjax-schema --out DIR``; see the docs' Configuration page).
"""

from __future__ import annotations

import dataclasses
import functools
import re
import reprlib
from typing import Annotated, Any, Union

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
)
from pydantic import dataclasses as pydantic_dataclasses

__all__ = [
    "STRICT",
    "ConfigError",
    "Count",
    "Finite",
    "NonNegative",
    "NonNegativeInt",
    "Point",
    "Positive",
    "Probability",
    "as_tuple",
    "check",
    "triple",
    "value_range",
    "config_dataclass",
    "format_errors",
    "one_of",
    "section",
    "validate",
]

STRICT = ConfigDict(extra="forbid", strict=True)
"""Every quadjax model: no unknown keys, no silent type conversion."""


def as_tuple(value):
    """YAML gives lists; the frozen (hashable) configs hold tuples."""
    return tuple(value) if isinstance(value, list) else value


FLOAT32_MAX = float(np.finfo(np.float32).max)
"""The largest float32 (3.4e38): the simulator runs in float32 unless x64 is enabled."""
FLOAT32_TINY = float(np.finfo(np.float32).tiny)
"""The smallest normal float32 (1.2e-38): smaller magnitudes flush to 0 on the CPU."""


def _float32(value: float) -> float:
    """A number the float32 simulator holds as it is: not beyond 3.4e38 in magnitude."""
    if abs(value) > FLOAT32_MAX:
        raise ValueError(f"must be within the float32 range (|x| <= 3.4e38), got {value:.3g}")
    return value


def _float32_positive(value: float) -> float:
    """A positive number that stays positive in float32."""
    if value < FLOAT32_TINY:
        raise ValueError(f"must be at least 1.2e-38 (0 in float32), got {value:.3g}")
    return _float32(value)


Finite = Annotated[float, Field(allow_inf_nan=False), AfterValidator(_float32)]
"""A finite number within float32's range (an integer is accepted, stored as a float)."""
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False), AfterValidator(_float32_positive)]
"""A number > 0 that float32 holds (1.2e-38 to 3.4e38)."""
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False), AfterValidator(_float32)]
"""A number >= 0 within float32's range."""
Probability = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
"""A number in [0, 1]."""
Count = Annotated[int, Field(ge=1)]
"""An integer >= 1."""
NonNegativeInt = Annotated[int, Field(ge=0)]
"""An integer >= 0 (seeds)."""


def triple(kind):
    """Three values of one type (a 3-vector), given as a list or a tuple."""
    return Annotated[tuple[kind, kind, kind], BeforeValidator(as_tuple)]


def _ordered(bounds):
    if not bounds[0] <= bounds[1]:
        raise ValueError(f"expected [low, high] with low <= high, got {list(bounds)}")
    return bounds


def value_range(kind):
    """A range ``[low, high]`` of one type with low <= high, given as a list or a tuple."""
    return Annotated[tuple[kind, kind], BeforeValidator(as_tuple), AfterValidator(_ordered)]


Point = triple(Finite)
"""A 3-D point (x, y, z), m, world frame."""


def config_dataclass(cls):
    """A frozen, hashable pydantic dataclass (a jit static argument), validated on init."""
    return pydantic_dataclasses.dataclass(frozen=True, config=STRICT)(cls)


class ConfigError(ValueError):
    """An invalid configuration; the message names every bad key."""


def _dotted(loc: tuple, prefix: str) -> str:
    out = prefix
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part.isidentifier():  # not a union member's tag ("literal[...]", ...)
            out = f"{out}.{part}" if out else part
    return out


_MESSAGES = {
    "missing": "required",
    "extra_forbidden": "unknown key",
    "unexpected_keyword_argument": "unknown key",
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "finite_number": "must be finite",
    "float_type": "expected a number",
    "int_type": "expected an integer",
    "bool_type": "expected true or false",
    "string_type": "expected a string",
    "literal_error": "expected one of {expected}",
    "too_short": "expected at least {min_length} entries",
    "too_long": "expected at most {max_length} entries",
    "tuple_type": "expected a list",
    "list_type": "expected a list",
    "dict_type": "expected a mapping",
    "model_type": "expected a mapping",
    "model_attributes_type": "expected a mapping",
    "dataclass_type": "expected a mapping",
    "union_tag_not_found": "unexpected type",
}
"""Short messages by pydantic error type; others keep pydantic's own wording."""

_RELATIVE_KEY = re.compile(r"^[A-Za-z_][\w.\[\]]*: ")


def _compact(value):
    """A bound as written in a rule: 0 rather than 0.0."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


def format_errors(err: ValidationError, prefix: str = "") -> str:
    """One line per error: ``dotted.key: what is wrong, got VALUE``.

    A validator's own message may start with a key relative to where it runs
    (``"hover_estimator_tau: expected ..."``); it is put under that place.
    """
    lines = []
    for e in err.errors(include_url=False):
        where = _dotted(e["loc"], prefix)
        kind, msg = e["type"], e["msg"]
        if kind == "value_error":  # our own validators
            msg = msg.removeprefix("Value error, ")
            if _RELATIVE_KEY.match(msg):
                lines.append(f"{where}.{msg}" if where else msg)
            else:
                lines.append(f"{where or 'config'}: {msg}")
            continue
        if kind in _MESSAGES:
            ctx = {k: _compact(v) for k, v in e.get("ctx", {}).items()}
            text = _MESSAGES[kind].format(**ctx)
        else:
            text = msg[0].lower() + msg[1:]
        if kind not in ("missing", "extra_forbidden", "unexpected_keyword_argument"):
            text += f", got {echo(e.get('input'))}"
        lines.append(f"{where or 'config'}: {text}")
        if len(lines) >= MAX_ERRORS:
            lines.append(f"(and more: only the first {MAX_ERRORS} errors are listed)")
            break
    return "; ".join(dict.fromkeys(lines))


ECHO_CHARS = 200
"""At most this many characters of a bad input appear in an error message."""
MAX_ERRORS = 20
"""At most this many errors are listed in one message."""


def echo(value) -> str:
    """``repr(value)``, cut to :data:`ECHO_CHARS` characters (a huge input stays out)."""
    short = reprlib.Repr()
    short.maxlevel, short.maxstring, short.maxother = 3, ECHO_CHARS, ECHO_CHARS
    text = short.repr(value)
    return text if len(text) <= ECHO_CHARS else text[: ECHO_CHARS - 3] + "..."


def one_of(**members):
    """A union that picks its member by a test on the input, so errors name only that one.

    ``one_of(name=(str, FrameName), layout=(dict, FrameLayout))``: a ``str`` input is
    validated as ``FrameName``, a ``dict`` as ``FrameLayout``; anything else is refused.
    """

    def pick(value):
        for tag, (kind, _) in members.items():
            if isinstance(value, kind):
                return f"<{tag}>"
        return None

    tagged = tuple(Annotated[schema, Tag(f"<{tag}>")] for tag, (_, schema) in members.items())
    return Annotated[Union[tagged], Discriminator(pick)]  # noqa: UP007 - built at run time


def validate(schema, data: Any, prefix: str = "", what: str = ""):
    """Validate ``data`` against a model, dataclass or type; raise :class:`ConfigError`.

    Args:
        schema: a pydantic model or dataclass, or any type a ``TypeAdapter`` takes.
        data: the mapping (or value) read from a file or given by the user.
        prefix: dotted key the data sits under, for the messages (``env.options``).
        what: appended to the message, e.g. ``(in configs/params/x.yaml)``.
    """
    try:
        if dataclasses.is_dataclass(schema) and isinstance(data, dict):
            return schema(**data)  # strict dataclasses take keywords, not a dict
        return _adapter(schema).validate_python(data, strict=True)
    except ValidationError as err:
        raise ConfigError(format_errors(err, prefix) + (f" {what}" if what else "")) from None


@functools.cache
def _adapter(schema) -> TypeAdapter:
    return TypeAdapter(schema)


def check(name: str, value: Any, kind):
    """Validate one argument against a schema type, e.g. ``check("horizon", h, Count)``.

    NumPy scalars count as the Python numbers they hold. Returns the validated value.

    Raises:
        ConfigError: naming the argument.
    """
    if isinstance(value, np.generic):
        value = value.item()
    return validate(kind, value, name)


def section(cls, optional: bool = True):
    """A nested config section: a mapping validated into ``cls``, or None (off).

    With ``optional=False`` the section is always there (None is refused).
    """
    off = ", or null (off)" if optional else ""

    def convert(value):
        if isinstance(value, cls) or (optional and value is None):
            return value
        if not isinstance(value, dict):
            raise ValueError(
                f"expected a mapping of {cls.__name__} options{off}, got {echo(value)}"
            )
        return validate(cls, value)

    return Annotated[cls | None if optional else cls, BeforeValidator(convert)]
