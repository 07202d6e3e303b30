"""The task registry: one line per task, and the framework ids derived from it.

Each task is a module that defines ``TASK`` (a :class:`quadjax.envs.task.Task`); this
table names the module, so the registry imports nothing until a task is used. Adding a
task is its module plus one line here: the Gymnasium ids (``quadjax/<Name>-v0``), the
Brax names (``quadjax_<name>``), the gymnax class, the SB3 env, evaluation and the
training configs all follow from it.

``import quadjax`` calls :func:`register_gymnasium` when Gymnasium is installed, with
string entry points only: the adapter module loads at the first ``gym.make``.
"""

from __future__ import annotations

import importlib
import importlib.util

__all__ = [
    "TASK_MODULES",
    "brax_name",
    "get_task",
    "gym_id",
    "register_gymnasium",
    "task_names",
]

TASK_MODULES: dict[str, str] = {
    "hover": "quadjax.envs.hover",
    "track": "quadjax.envs.track",
    "reach": "quadjax.envs.reach",
}
"""Task name -> module that defines ``TASK``."""


def task_names() -> list[str]:
    """The registered task names."""
    return list(TASK_MODULES)


def get_task(name: str):
    """The :class:`~quadjax.envs.task.Task` registered as ``name``.

    Raises:
        ValueError: an unknown name (the message lists the registered tasks).
    """
    if not isinstance(name, str) or name not in TASK_MODULES:
        raise ValueError(f"task: unknown task {name!r}; expected one of {sorted(TASK_MODULES)}")
    return importlib.import_module(TASK_MODULES[name]).TASK


def gym_id(name: str) -> str:
    """Gymnasium id of a task: ``quadjax/Hover-v0`` for ``hover``."""
    return f"quadjax/{name.capitalize()}-v0"


def brax_name(name: str) -> str:
    """Brax environment name of a task: ``quadjax_hover`` for ``hover``."""
    return f"quadjax_{name}"


def register_gymnasium() -> None:
    """Register every task's Gymnasium id (string entry points: nothing heavy imported)."""
    from gymnasium.envs.registration import register, registry

    for name in TASK_MODULES:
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
