import subprocess
import sys

import jax
import pytest

import quadjax as qj


@pytest.fixture
def x64():
    """Run a test in float64 (jax.enable_x64 context), leaving the global config alone."""
    with jax.enable_x64(True):
        yield


def make_params(frame="+", **kw):
    base = dict(
        mass=0.5,
        inertia=(2e-3, 3e-3, 4e-3),
        arm_length=0.2,
        k_thrust=1e-5,
        k_drag=2e-7,
        rotor_inertia=3e-5,
        frame=frame,
        omega_max=2000.0,
    )
    base.update(kw)
    return qj.QuadParams.create(**base)


def run_on_two_host_devices(code: str, marker: str) -> None:
    """Run ``code`` in a fresh Python with 2 forced host devices; it must print ``marker``."""
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2", "PATH": "/usr/bin:/bin"}
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert marker in res.stdout, res.stderr[-3000:]
