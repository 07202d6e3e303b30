"""The task registry: the shipped tasks, tasks registered by users, and their ids.

Each shipped task is a module that defines ``TASK`` (a :class:`quadjax.tasks.task.Task`);
:data:`TASK_MODULES` names the module, so the registry imports nothing until a task is
used. A task defined elsewhere joins with :func:`register_task`. Either way the Gymnasium
ids (``quadjax/<Name>-v0``), the Brax names (``quadjax_<name>``), the gymnax and SB3
envs, evaluation and the training configs all follow from the name.

``import quadjax`` calls :func:`register_gymnasium` when Gymnasium is installed, with
string entry points only: the adapter module loads at the first ``gym.make``.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import re
import sys

__all__ = [
    "TASK_MODULES",
    "brax_name",
    "get_task",
    "gym_id",
    "register_gymnasium",
    "register_task",
    "task_names",
]

TASK_MODULES: dict[str, str] = {
    "hover": "quadjax.tasks.hover",
    "track": "quadjax.tasks.track",
    "reach": "quadjax.tasks.reach",
}
"""Shipped task name -> module that defines ``TASK``."""

_REGISTERED: dict = {}
"""Tasks registered with :func:`register_task`, by name."""


def task_names() -> list[str]:
    """The registered task names: the shipped ones, then those of :func:`register_task`."""
    return [*TASK_MODULES, *_REGISTERED]


def get_task(name: str):
    """The :class:`~quadjax.tasks.task.Task` registered as ``name``.

    Raises:
        ValueError: an unknown name (the message lists the registered tasks).
    """
    if isinstance(name, str) and name in _REGISTERED:
        return _REGISTERED[name]
    if not isinstance(name, str) or name not in TASK_MODULES:
        raise ValueError(f"task: unknown task {name!r}; expected one of {sorted(task_names())}")
    return importlib.import_module(TASK_MODULES[name]).TASK


def register_task(task, replace: bool = False) -> None:
    """Make a task defined outside quadjax a task of every adapter, by its name.

    After ``register_task(TASK)``, ``QuadEnv(name)``, ``gym.make("quadjax/<Name>-v0")``,
    the Gymnasium vector, SB3 and gymnax envs, ``brax.envs.get_environment("quadjax_<name>")``,
    evaluation and training configs (``task: <name>``) all fly it. A task's step is usually
    :func:`quadjax.tasks.step.task_step` over its own functions.

    Register it in every process that uses it (a pickled env refers to its task by name).

    Args:
        task: a :class:`~quadjax.tasks.task.Task`.
        replace: replace a task registered under the same name before (the shipped
            tasks cannot be replaced).

    Raises:
        ValueError: not a Task, a name that is not lowercase letters, digits and ``_``
            (starting with a letter), a shipped task's name, or a name taken without
            ``replace``.
    """
    # A Task by its fields (the registry imports no task module: tasks import it).
    needed = {"name", "config_cls", "reset", "step", "errors", "terminated", "observation"}
    fields = (
        {f.name for f in dataclasses.fields(task)} if dataclasses.is_dataclass(task) else set()
    )
    if isinstance(task, type) or not needed <= fields:
        raise ValueError(f"register_task: expected a quadjax.tasks.task.Task, got {task!r}")
    name = task.name
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise ValueError(
            f"register_task: task name {name!r} must be lowercase letters, digits and '_', "
            "starting with a letter (it becomes quadjax/<Name>-v0 and quadjax_<name>)"
        )
    if name in TASK_MODULES:
        raise ValueError(f"register_task: {name!r} is a shipped task; choose another name")
    if name in _REGISTERED and not replace:
        raise ValueError(f"register_task: {name!r} is registered already (replace=True)")
    _REGISTERED[name] = task
    register_gymnasium_if_installed()
    brax_env = sys.modules.get("quadjax.envs.brax_env")
    if brax_env is not None:  # loaded: it registered the tasks it knew at import
        brax_env.register_brax(name)


def gym_id(name: str) -> str:
    """Gymnasium id of a task: ``quadjax/Hover-v0`` for ``hover``."""
    return f"quadjax/{name.capitalize()}-v0"


def brax_name(name: str) -> str:
    """Brax environment name of a task: ``quadjax_hover`` for ``hover``."""
    return f"quadjax_{name}"


def register_gymnasium() -> None:
    """Register every task's Gymnasium id (string entry points: nothing heavy imported)."""
    from gymnasium.envs.registration import register, registry

    for name in task_names():
        env_id = gym_id(name)
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="quadjax.envs.gym_env:QuadjaxGymEnv",
                vector_entry_point="quadjax.envs.gym_env:QuadjaxVectorEnv",
                kwargs={"task": name},
            )


def register_gymnasium_if_installed() -> bool:
    """:func:`register_gymnasium` when Gymnasium can be imported; whether it was."""
    if importlib.util.find_spec("gymnasium") is None:
        return False
    register_gymnasium()
    return True
