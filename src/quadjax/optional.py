"""The optional frameworks: which extra installs each, and one way to import them.

The core needs only JAX, NumPy, optax, pydantic and ruamel.yaml. Each adapter and trainer
imports its framework through :func:`require`, so a missing one says which extra to
install instead of a bare ``No module named ...``.
"""

import contextlib
import importlib
import io
import sys

EXTRAS = {
    "brax": "brax",
    "flax": "brax",
    "gymnasium": "gymnasium",
    "gymnax": "gymnax",
    "stable_baselines3": "sb3",
    "torch": "sb3",
    "tensorboard": "brax",
    "tqdm": "brax",
    "matplotlib": "viz",
    "PIL": "viz",
    "jaxmarl": "marl",
    "pettingzoo": "marl",
}
"""Top-level module -> the quadjax extra that installs it (``pip install 'quadjax[X]'``)."""

# MuJoCo MJX, which ``import brax`` loads, prints the first two lines to stdout when the
# optional NVIDIA Warp backend is absent (on a CPU it never is there); JaxMARL prints the
# other two whenever its git-submodule environments are absent (a pip install never has
# them).
_IMPORT_NOISE = (
    "Failed to import warp:",
    "Failed to import mujoco_warp:",
    "Importing submoduled environments...",
    "Submoduled environments not found. Skipping import.",
)


class MissingExtraError(ModuleNotFoundError):
    """An optional framework is not installed; the message names the extra."""


def require(module: str, purpose: str = "this feature"):
    """Import and return ``module``, or raise :class:`MissingExtraError` naming its extra.

    Args:
        module: a top-level module name from :data:`EXTRAS` (or a submodule of one).
        purpose: what needs it, for the message (``"the Brax adapter"``).
    """
    top = module.split(".")[0]
    if sys.modules.get(module) is not None:
        return sys.modules[module]
    extra = EXTRAS.get(top, "all")
    try:
        if top in ("brax", "jaxmarl") and top not in sys.modules:
            _import_quietly(top)
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name is None or err.name.split(".")[0] != top:
            raise  # a dependency of the framework is missing: its own message says which
        raise MissingExtraError(
            f"{purpose} needs {top!r}, which is not installed: pip install 'quadjax[{extra}]'",
            name=top,
        ) from None


def _import_quietly(module: str) -> None:
    """Import ``module``, dropping the known start-up lines it prints (and only those)."""
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            importlib.import_module(module)
    finally:
        kept = [
            line
            for line in captured.getvalue().splitlines(keepends=True)
            if not line.startswith(_IMPORT_NOISE)
        ]
        sys.stdout.write("".join(kept))
