"""Compilation in training runs: a persistent XLA cache, CPU compile flags, a clock.

A short training run spends much of its wall-clock compiling (the env reset, Brax's
evaluator, the training epoch; docs/benchmarks.md). Three tools here:

- :func:`compile_cache`: during a training run, XLA executables go to a persistent cache
  folder, so a second run of the same config loads them instead of compiling. On by
  default, in ``$QUADJAX_COMPILE_CACHE`` or else ``$XDG_CACHE_HOME/quadjax/xla``
  (``~/.cache/quadjax/xla``), at most :data:`CACHE_MAX_BYTES` (least recently used
  entries go first). ``QUADJAX_COMPILE_CACHE=off`` turns it off (a cache private to the
  run is still used: Brax compiles its training epoch twice with identical HLO). A cache
  configured in JAX itself (``jax_compilation_cache_dir``) is left alone.
- :func:`use_fast_cpu_compile`: XLA's LLVM backend at optimisation level 1 instead of
  3, for the command-line trainers: it compiles faster and trains about as fast
  (docs/training.md has the figures). A level set in ``XLA_FLAGS`` wins.
- :class:`CompileClock`: the seconds JAX spends tracing, lowering and compiling (the
  union of its time spans, so nested traces count once), for the time breakdown of a run.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

from quadjax.files import forget_on_abort, on_abort

__all__ = [
    "CACHE_ENV",
    "CACHE_MAX_BYTES",
    "CompileClock",
    "cache_dir",
    "compile_cache",
    "process_start_time",
    "use_fast_cpu_compile",
]

CACHE_ENV = "QUADJAX_COMPILE_CACHE"
"""Environment variable: the cache folder, or ``off`` (also ``0``, ``false``, ``no``)."""
CACHE_MAX_BYTES = 2 * 1024**3
"""Size limit of the persistent cache folder (2 GiB)."""
_OFF = {"off", "0", "false", "no", "none"}
_FAST_FLAG = "--xla_backend_optimization_level"


def cache_dir() -> Path | None:
    """The persistent compilation cache folder, or ``None`` if turned off."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in _OFF or not value.strip() else Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "quadjax" / "xla"


@contextlib.contextmanager
def compile_cache():
    """A persistent XLA compilation cache for the duration of a training run.

    Yields the folder in use (``None`` if JAX's own cache setting is kept). Restores the
    global JAX settings afterwards; a private per-run folder is deleted.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    if jax.config.jax_compilation_cache_dir:  # the user's (or the test suite's) own cache
        yield None
        return
    folder, private = cache_dir(), False
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:  # read-only home: fall back to a private cache
            folder = None
    token = None
    if folder is None:
        folder, private = Path(tempfile.mkdtemp(prefix="quadjax-xla-")), True
        token = on_abort(folder)
    saved = {
        k: getattr(jax.config, k)
        for k in ("jax_persistent_cache_min_compile_time_secs", "jax_compilation_cache_max_size")
    }
    compilation_cache.reset_cache()
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
    try:
        yield folder
    finally:
        jax.config.update("jax_compilation_cache_dir", None)
        for k, v in saved.items():
            jax.config.update(k, v)
        compilation_cache.reset_cache()
        if private:
            shutil.rmtree(folder, ignore_errors=True)
            forget_on_abort(token)


def use_fast_cpu_compile() -> None:
    """Compile at XLA backend optimisation level 1 unless ``XLA_FLAGS`` sets a level.

    For entry points only, before JAX starts its backend (XLA reads the flags then);
    never called on import.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if _FAST_FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {_FAST_FLAG}=1".strip()


def process_start_time() -> float:
    """When this process started (``time.time()`` scale); now if unknown (not Linux)."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return time.time() - uptime + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return time.time()


class CompileClock:
    """Seconds JAX spends compiling (tracing, lowering, XLA, cache loads) while open.

    ``with CompileClock() as clock: ...``; ``clock.seconds(t0, t1)`` is the compile time
    within the wall-clock interval [t0, t1] (``time.time()`` scale).
    """

    _EVENTS = (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
    )

    def __init__(self):
        self._spans: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self._open = False

    def _listen(self, event, start, end, **kwargs):
        if event in self._EVENTS:
            with self._lock:
                self._spans.append((start, end))

    def __enter__(self):
        import jax

        if not self._open:
            jax.monitoring.register_event_time_span_listener(self._listen)
            self._open = True
        return self

    def __exit__(self, *exc):
        import jax

        if self._open:
            jax.monitoring.unregister_event_time_span_listener(self._listen)
            self._open = False

    def seconds(self, t0: float = float("-inf"), t1: float = float("inf")) -> float:
        """Compile seconds within [t0, t1] (overlapping spans counted once)."""
        with self._lock:
            spans = sorted((max(a, t0), min(b, t1)) for a, b in self._spans)
        total, end = 0.0, float("-inf")
        for a, b in spans:
            if b <= a:
                continue
            if a > end:
                total += b - a
                end = b
            elif b > end:
                total += b - end
                end = b
        return total
