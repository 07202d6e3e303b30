import copy
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.rotations import quat_from_axis_angle


@pytest.fixture
def x64():
    """Run a test in float64 (jax.enable_x64 context), leaving the global config alone."""
    with jax.enable_x64(True):
        yield


def _make_params(frame="+", **kw):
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


def _run_on_two_host_devices(code: str, marker: str) -> None:
    """Run ``code`` in a fresh Python with 2 forced host devices; it must print ``marker``."""
    # (the suite's compile flags from `make test` go along)
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    env = {"XLA_FLAGS": flags.strip(), "PATH": "/usr/bin:/bin"}
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert marker in res.stdout, res.stderr[-3000:]


def _random_states(key, params, n, max_tilt_deg=60.0):
    """Scattered initial states around the origin: offsets, tilts, velocities, rates."""
    max_tilt = np.deg2rad(max_tilt_deg)
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)
    pos = jax.random.uniform(k1, (n, 3), minval=-0.5, maxval=0.5)
    axis = jax.random.normal(k2, (n, 3)) * jnp.array([1.0, 1.0, 0.0]) + jnp.array([0, 0, 1e-6])
    tilt = jax.random.uniform(k3, (n,), maxval=max_tilt)
    quat = quat_from_axis_angle(axis, tilt)
    vel = jax.random.uniform(k4, (n, 3), minval=-1.0, maxval=1.0)
    rate = jax.random.uniform(k5, (n, 3), minval=-1.0, maxval=1.0)
    return jnp.concatenate([pos, quat, vel, rate], axis=-1)


def _fly(x0, params, seconds, control_dt=0.01, substeps=4):
    """Closed-loop geometric-controller flight to the origin: states (T, n, 13)."""
    dt = control_dt / substeps

    def physics(x, u):
        for _ in range(substeps):
            x = qj.step(x, u, params, dt)
        return x

    def body(x, _):
        u = jax.vmap(lambda x: _geometric(x, params))(x)
        x = jax.vmap(physics)(x, u)
        return x, x

    steps = int(round(seconds / control_dt))
    return jax.lax.scan(body, x0, None, length=steps)[1]


def _geometric(x, params):
    from quadjax.controllers import geometric_control

    return geometric_control(x, params)


@pytest.fixture(scope="session", autouse=True)
def _xla_compilation_cache(tmp_path_factory):
    """One persistent XLA compilation cache for the whole pytest run, in a temporary folder
    (never the repository): identical programs compiled by several tests (the tiny
    training runs, the envs' steps) are compiled once, also across pytest-xdist workers.
    Subprocesses (the console-script tests) get their own folder through
    ``QUADJAX_COMPILE_CACHE``, never the user's cache in the home folder."""
    from jax.experimental.compilation_cache import compilation_cache

    if os.environ.get("PYTEST_XDIST_WORKER"):
        # The workers of one run share one cache; a size limit turns on JAX's file lock,
        # so one worker never reads an entry another is still writing.
        folder = tmp_path_factory.getbasetemp().parent / "xla-cache"
        folder.mkdir(exist_ok=True)
        max_size = 4 * 2**30
    else:
        folder = tmp_path_factory.mktemp("xla-cache")
        max_size = -1
    names = (
        "jax_compilation_cache_dir",
        "jax_persistent_cache_min_compile_time_secs",
        "jax_compilation_cache_max_size",
    )
    old = [getattr(jax.config, name) for name in names]
    old_env = os.environ.get("QUADJAX_COMPILE_CACHE")
    os.environ["QUADJAX_COMPILE_CACHE"] = str(folder.parent / "subprocess-xla-cache")
    compilation_cache.reset_cache()
    for name, value in zip(names, (str(folder), 0.5, max_size), strict=True):
        jax.config.update(name, value)
    yield folder
    for name, value in zip(names, old, strict=True):
        jax.config.update(name, value)
    compilation_cache.reset_cache()
    if old_env is None:
        os.environ.pop("QUADJAX_COMPILE_CACHE", None)
    else:
        os.environ["QUADJAX_COMPILE_CACHE"] = old_env


_TINY_ENV = {"episode_seconds": 0.2, "w_pos_fine": 1.0}


def _tiny_config(trainer="brax", task="hover", **ppo):
    """A training config that trains in seconds, not minutes (a plain mapping).

    Keyword arguments go to the trainer's section (``ppo``, or ``apg`` for APG).
    """
    if trainer == "brax":
        p = dict(
            num_timesteps=400,
            num_envs=8,
            batch_size=8,
            num_minibatches=2,
            unroll_length=5,
            num_evals=3,
            num_eval_envs=8,
        )
    elif trainer == "apg":
        p = dict(num_timesteps=256, num_envs=8, horizon=8, critic_minibatches=2, num_checkpoints=2)
    else:
        p = dict(num_timesteps=256, num_envs=8, n_steps=16, batch_size=64, n_epochs=1)
    p.update(ppo)
    return copy.deepcopy(
        {
            "trainer": trainer,
            "task": task,
            "seed": 0,
            "env": {"params": "crazyflie_x", "options": dict(_TINY_ENV)},
            "network": {"policy_hidden": [8], "value_hidden": [8]},
            "apg" if trainer == "apg" else "ppo": p,
            "eval": {"episodes": 8, "seed": 1},
        }
    )


@pytest.fixture(scope="session")
def make_params():
    """``make_params(frame="+", **overrides)``: a small test vehicle (QuadParams)."""
    return _make_params


@pytest.fixture(scope="session")
def random_states():
    """``random_states(key, params, n)``: scattered initial states (n, 13)."""
    return _random_states


@pytest.fixture(scope="session")
def fly():
    """``fly(x0, params, seconds)``: closed-loop geometric-controller flight (T, n, 13)."""
    return _fly


@pytest.fixture(scope="session")
def run_on_two_host_devices():
    """``run(code, marker)``: run code in a fresh Python with 2 host devices."""
    return _run_on_two_host_devices


@pytest.fixture(scope="session")
def tiny_config():
    """``tiny_config(trainer="brax", task="hover", **ppo)``: a seconds-long training config."""
    return _tiny_config
