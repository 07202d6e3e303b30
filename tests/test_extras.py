"""Each extra installed alone into a fresh venv (``make test-extras``; minutes each).

The extra's adapter imports and steps; every adapter of an extra that is absent refuses
with a message naming the extra to install. The installs take the locked versions
(``requirements/lock.txt``) from the package index, as an adopter's would.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.extras]

ROOT = Path(__file__).resolve().parents[1]

# Adapter module -> the extra that it needs.
ADAPTERS = {
    "quadjax.envs.brax_env": "brax",
    "quadjax.envs.sb3_env": "sb3",
    "quadjax.envs.gym_env": "gymnasium",
    "quadjax.envs.gymnax_env": "gymnax",
    "quadjax.envs.jaxmarl_env": "marl",
    "quadjax.envs.pettingzoo_env": "marl",
}

CHECK_ABSENT = """
import importlib
from quadjax.optional import MissingExtraError
for module, extra in {absent}.items():
    try:
        importlib.import_module(module)
    except MissingExtraError as err:
        assert f"quadjax[{{extra}}]" in str(err), err
    else:
        raise AssertionError(module + " imported without its extra")
"""

CORE = """
import jax.numpy as jnp
import quadjax as qj
from quadjax.envs import QuadEnv
p = qj.load_params("crazyflie_x")
x = qj.hover_state(p)
x1 = qj.step(x, qj.hover_omega(p) * jnp.ones(4), p, 0.01)
assert float(jnp.abs(x1 - x).max()) < 1e-5
env = QuadEnv("hover")
import jax
obs, s = env.reset(jax.random.PRNGKey(0))
out = env.step(jax.random.PRNGKey(1), s, jnp.zeros(env.action_size))
assert bool(jnp.isfinite(out.obs).all())
"""

USE = {
    "core": "",
    "gymnasium": """
import gymnasium as gym
env = gym.make("quadjax/Hover-v0")
env.reset(seed=0)
obs, *_ = env.step(env.action_space.sample())
from quadjax.envs.gym_env import QuadjaxVectorEnv
venv = QuadjaxVectorEnv("hover", num_envs=4)
venv.reset(seed=0)
venv.step(venv.action_space.sample())
""",
    "gymnax": """
import jax
from quadjax.envs.gymnax_env import make
env, params = make("hover")
obs, state = env.reset(jax.random.PRNGKey(0), params)
action = env.action_space(params).sample(jax.random.PRNGKey(2))
out = env.step(jax.random.PRNGKey(1), state, action, params)
assert len(out) >= 5
""",
    "brax": """
import jax, jax.numpy as jnp
import quadjax.envs.brax_env
from brax import envs
env = envs.get_environment("quadjax_hover")
s = env.reset(jax.random.PRNGKey(0))
s = env.step(s, jnp.zeros(env.action_size))
""",
    "sb3": """
import numpy as np
from quadjax.envs.sb3_env import QuadjaxVecEnv
venv = QuadjaxVecEnv("hover", num_envs=4)
venv.reset()
venv.step(np.zeros((4, venv.action_space.shape[0]), np.float32))
""",
    "marl": """
import jax, numpy as np
from quadjax.envs.pettingzoo_env import QuadjaxSwarmParallelEnv
from quadjax.envs.jaxmarl_env import QuadjaxSwarmEnv
env = QuadjaxSwarmParallelEnv(num_drones=3, radius=0.5)
env.reset(seed=0)
env.step({a: np.zeros(4, np.float32) for a in env.agents})
marl = QuadjaxSwarmEnv(num_drones=3, radius=0.5)
obs, state = marl.reset(jax.random.PRNGKey(0))
marl.step(jax.random.PRNGKey(1), state, {a: np.zeros(4, np.float32) for a in marl.agents})
""",
    "viz": """
import quadjax as qj
from quadjax.render import render_frame
p = qj.load_params("crazyflie_x")
img = render_frame(qj.hover_state(p)[None], p, size=(64, 64))
assert img.shape == (64, 64, 3)
""",
}

PRESENT = {
    "core": set(),
    "gymnasium": {"gymnasium"},
    "gymnax": {"gymnax", "gymnasium"},  # gymnax depends on gymnasium
    "brax": {"brax"},
    "sb3": {"sb3", "gymnasium"},  # SB3 depends on gymnasium
    "viz": set(),
    "marl": {"marl", "gymnasium", "gymnax"},  # PettingZoo's spaces; jaxmarl needs gymnax
}


def _run(cmd, **kw):
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=1200, **kw)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


@pytest.mark.parametrize("extra", list(USE))
def test_extra_installs_alone_and_its_adapter_steps(extra, tmp_path):
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    py = str(venv / "bin" / "python")
    pip = [py, "-m", "pip", "install", "-q", "-c", str(ROOT / "requirements" / "lock.txt")]
    if extra == "sb3":
        _run([py, "-m", "pip", "install", "-q", "torch==2.13.0"])  # the local CPU build
    target = str(ROOT) if extra == "core" else f"{ROOT}[{extra}]"
    _run([*pip, target])
    absent = {m: e for m, e in ADAPTERS.items() if e not in PRESENT[extra]}
    script = CORE + textwrap.dedent(USE[extra]) + CHECK_ABSENT.format(absent=absent)
    script += "\nprint('EXTRA-OK')\n"
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "TF_CPP_MIN_LOG_LEVEL": "3"}
    out = _run([py, "-c", script], cwd=tmp_path, env=env)
    assert "EXTRA-OK" in out.stdout
    assert "Failed to import warp" not in out.stdout + out.stderr
