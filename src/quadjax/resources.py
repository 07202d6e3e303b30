"""The configuration files that ship inside the package, found by name.

quadjax carries its vehicle presets (``params``), domain-randomisation ranges
(``randomization``) and training configs (``train``) as package data in
``quadjax/configs/<kind>/NAME.yaml`` and reads them with :mod:`importlib.resources`, so
an installed wheel finds them as a source checkout does (the repository's top-level
``configs/`` is a link to that folder).

``$QUADJAX_CONFIG_DIR`` adds a folder of your own with the same layout
(``params/``, ``randomization/``, ``train/``): a name is looked up there first, then in
the shipped files, so your files override shipped ones of the same name.

A name that is not found raises :class:`ConfigNotFoundError`, which lists the
available names. It is both a ``ValueError`` and a ``FileNotFoundError``, so either
``except`` clause catches it.
"""

from __future__ import annotations

import os
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

__all__ = [
    "KINDS",
    "ConfigNotFoundError",
    "config_dirs",
    "find_config",
    "list_configs",
    "packaged_dir",
    "load_yaml",
    "read_config",
    "read_config_text",
]

KINDS = ("params", "randomization", "train")
"""The kinds of configuration file, one sub-folder each."""

_WHAT = {"params": "preset", "randomization": "randomization", "train": "training config"}


class ConfigNotFoundError(ValueError, FileNotFoundError):
    """A named configuration (or a file given by path) does not exist."""


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")


def packaged_dir(kind: str) -> Traversable:
    """The shipped folder of one kind (inside the installed package).

    Raises:
        ConfigNotFoundError: the package data is missing (a broken install); the
            message names the folder looked for.
    """
    _check_kind(kind)
    folder = resources.files("quadjax") / "configs" / kind
    if not folder.is_dir():
        raise ConfigNotFoundError(
            f"quadjax's package data is missing: no folder {folder} (reinstall quadjax)"
        )
    return folder


def config_dirs(kind: str) -> list[Traversable]:
    """Folders searched for names of ``kind``: ``$QUADJAX_CONFIG_DIR/<kind>``, then shipped."""
    _check_kind(kind)
    dirs: list[Traversable] = []
    user = os.environ.get("QUADJAX_CONFIG_DIR")
    if user and (Path(user) / kind).is_dir():
        dirs.append(Path(user) / kind)
    dirs.append(packaged_dir(kind))
    return dirs


def list_configs(kind: str) -> list[str]:
    """Names available for ``kind`` (file stems of ``*.yaml``), sorted."""
    names = set()
    for folder in config_dirs(kind):
        # is_file follows links: a dangling or looping link is not a config
        names.update(
            f.name[:-5] for f in folder.iterdir() if f.name.endswith(".yaml") and f.is_file()
        )
    return sorted(names)


def _looks_like_path(name_or_path) -> bool:
    text = os.fspath(name_or_path)
    return (
        isinstance(name_or_path, os.PathLike)
        or text.endswith((".yaml", ".yml"))
        or (os.sep in text)
    )


def find_config(kind: str, name_or_path: str | os.PathLike) -> Traversable:
    """The file for a name (``hover_brax``) or a path (``my/hover.yaml``).

    Raises:
        ConfigNotFoundError: an unknown name (the message lists the available ones), a
            path that does not exist, or a path that is a folder.
    """
    _check_kind(kind)
    if not isinstance(name_or_path, str | os.PathLike):
        raise ValueError(
            f"{_WHAT[kind]}: expected a name or a path, got {type(name_or_path).__name__}"
        )
    if _looks_like_path(name_or_path):
        path = Path(name_or_path)
        if path.is_dir():
            raise ConfigNotFoundError(f"{_WHAT[kind]}: {str(path)!r} is a folder, not a file")
        if not path.is_file():
            raise ConfigNotFoundError(f"{_WHAT[kind]}: no such file {str(path)!r}")
        return path
    for folder in config_dirs(kind):
        candidate = folder / f"{name_or_path}.yaml"
        if candidate.is_file():
            return candidate
    raise ConfigNotFoundError(
        f"unknown {_WHAT[kind]} {str(name_or_path)!r}; available: {list_configs(kind)}"
    )


def read_config_text(kind: str, name_or_path: str | os.PathLike) -> tuple[str, str]:
    """``(text, label)`` of a config file; ``label`` names it in error messages.

    Raises:
        ConfigNotFoundError: see :func:`find_config`.
        ValueError: the file is not UTF-8 text.
    """
    found = find_config(kind, name_or_path)
    try:
        return found.read_text(encoding="utf-8"), str(found)
    except UnicodeDecodeError as err:
        raise ValueError(f"{_WHAT[kind]} {str(found)!r}: not UTF-8 text ({err})") from None


def load_yaml(text: str, label: str = "YAML"):
    """Parse YAML 1.2 safely (no tags, no code): ``3e-4`` is a number, ``yes`` a string.

    ruamel.yaml's safe loader implements YAML 1.2, the version whose numbers are JSON's.

    Raises:
        ValueError: not valid YAML (the message says where).
    """
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    yaml = YAML(typ="safe", pure=True)
    try:
        _check_shape(yaml, text, label)
        return yaml.load(text)
    except YAMLError as err:
        raise ValueError(f"{label}: not valid YAML ({_cut(str(err))})") from None


MAX_YAML_DEPTH = 64
"""Deepest nesting of mappings and lists a config file may have."""
MAX_YAML_ALIASES = 64
"""Most aliases (``*name``) a config file may use: no billion-laughs expansion."""


def _check_shape(yaml, text: str, label: str) -> None:
    """Refuse YAML nested too deep or with too many aliases, from its event stream.

    The events come without building the document (no recursion, no expansion), so a
    50 000-deep file or an alias bomb is refused in milliseconds.
    """
    from ruamel.yaml.events import (
        AliasEvent,
        MappingEndEvent,
        MappingStartEvent,
        SequenceEndEvent,
        SequenceStartEvent,
    )

    depth = aliases = 0
    for event in yaml.parse(text):
        if isinstance(event, MappingStartEvent | SequenceStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise ValueError(f"{label}: nested deeper than {MAX_YAML_DEPTH} levels")
        elif isinstance(event, MappingEndEvent | SequenceEndEvent):
            depth -= 1
        elif isinstance(event, AliasEvent):
            aliases += 1
            if aliases > MAX_YAML_ALIASES:
                raise ValueError(f"{label}: more than {MAX_YAML_ALIASES} aliases (*name)")


def _cut(text: str, n: int = 300) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def dump_yaml(data, flow: bool = False) -> str:
    """YAML text of plain data (mappings, lists, numbers, strings).

    :func:`load_yaml` reads it back to the same values. Block style unless ``flow``
    (one line, as a ``--set`` value takes it); keys keep their order.
    """
    import io

    from ruamel.yaml import YAML

    yaml = YAML(typ="safe", pure=True)
    yaml.default_flow_style = flow
    yaml.sort_base_mapping_type_on_output = False
    out = io.StringIO()
    yaml.dump(data, out)
    return out.getvalue()


def read_config(kind: str, name_or_path: str | os.PathLike) -> tuple[object, str]:
    """``(data, label)``: a config file parsed (:func:`load_yaml`); ``label`` names it.

    Raises:
        ConfigNotFoundError: see :func:`find_config`.
        ValueError: not UTF-8 text, or not valid YAML.
    """
    text, label = read_config_text(kind, name_or_path)
    return load_yaml(text, f"{_WHAT[kind]} {label!r}"), label
