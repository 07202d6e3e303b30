import os
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import pytest

from quadjax.training import compilation
from quadjax.training.compilation import (
    CompileClock,
    cache_dir,
    process_start_time,
    use_fast_cpu_compile,
)


def test_cache_folder_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(compilation.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "quadjax" / "xla"
    monkeypatch.setenv(compilation.CACHE_ENV, str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "mine"
    for off in ("off", "0", "False", " no ", ""):
        monkeypatch.setenv(compilation.CACHE_ENV, off)
        assert cache_dir() is None


def test_compile_cache_folder_and_private_fallback(tmp_path):
    # In a fresh process (the suite configures its own cache in this one).
    code = f"""
import os, pathlib, jax, jax.numpy as jnp
from quadjax.training.compilation import compile_cache
os.environ["QUADJAX_COMPILE_CACHE"] = {str(tmp_path / "cache")!r}
with compile_cache() as folder:
    assert jax.config.jax_compilation_cache_dir == str(folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)  # keep even tiny ones
    jax.jit(lambda x: jnp.sin(x) * 2)(jnp.ones(3)).block_until_ready()
assert jax.config.jax_compilation_cache_dir is None
assert jax.config.jax_persistent_cache_min_compile_time_secs == 1.0  # JAX's default again
assert any(folder.iterdir())  # the executable was written
os.environ["QUADJAX_COMPILE_CACHE"] = "off"
with compile_cache() as private:
    assert private.is_dir() and "quadjax-xla-" in private.name
assert not private.exists()  # the private cache is removed after the run
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def test_fast_cpu_compile_flag_keeps_a_users_level(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    use_fast_cpu_compile()
    assert os.environ["XLA_FLAGS"] == (
        "--xla_force_host_platform_device_count=2 --xla_backend_optimization_level=1"
    )
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=3")
    use_fast_cpu_compile()
    assert os.environ["XLA_FLAGS"] == "--xla_backend_optimization_level=3"


def test_compile_clock_counts_overlapping_spans_once():
    clock = CompileClock()
    ev = CompileClock._EVENTS[0]
    for a, b in [(0.0, 2.0), (1.0, 3.0), (5.0, 6.0), (5.5, 5.7)]:
        clock._listen(ev, a, b)
    clock._listen("/jax/some/other/event", 10.0, 20.0)  # not compilation: ignored
    assert clock.seconds() == pytest.approx(4.0)
    assert clock.seconds(1.5, 5.5) == pytest.approx(2.0)


def test_compile_clock_sees_a_real_compile():
    with CompileClock() as clock:
        t0 = time.time()
        jax.jit(lambda x: jnp.cos(x) + x**3)(jnp.arange(7.0)).block_until_ready()
    assert clock.seconds(t0) > 0
    assert not clock._open


def test_process_start_is_in_the_past():
    assert process_start_time() <= time.time()
