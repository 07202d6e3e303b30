"""quadjax as other people's code gets it: a wheel, installed into a fresh venv, used from
a folder outside the repository (dependencies come from the project venv)."""

import os
import site
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

USE = textwrap.dedent(
    """
    import gymnasium as gym
    env = gym.make("quadjax:quadjax/Track-v0")   # Gymnasium imports quadjax itself
    import quadjax as qj
    assert "site-packages" in qj.__file__ and "/src/" not in qj.__file__, qj.__file__
    names = qj.list_presets()
    assert names == [
        "crazyflie_plus",
        "crazyflie_x",
        "crazyflie_x_aero",
        "crazyflie_x_lag",
        "firefly_hex",
        "quad450_x",
    ], names
    for name in names:
        qj.load_params(name)
    env = gym.make("quadjax/Hover-v0")
    env.reset(seed=0)
    import jax
    import quadjax.envs.brax_env
    from brax import envs
    for name in ("quadjax_hover", "quadjax_track"):
        envs.get_environment(name).reset(jax.random.PRNGKey(0))
    from quadjax.envs import QuadEnv
    QuadEnv("hover", randomization="default")
    try:
        qj.load_params("no_such_drone")
    except ValueError as err:
        assert "crazyflie_x" in str(err), err
    print("INSTALLED-OK")
    """
)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv holding only the quadjax wheel (plus a path to the project's deps)."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
         "-q", "-w", str(tmp / "dist")],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    wheel = next((tmp / "dist").glob("quadjax-*.whl"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
         "-q", str(wheel)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    target = Path(
        subprocess.run(
            [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True, capture_output=True, text=True,
        ).stdout.strip()
    )  # fmt: skip
    # The project's dependencies, after the wheel on sys.path (a .pth line adds the folder
    # without running its .pth files, so the project's editable quadjax stays out).
    deps = [p for p in site.getsitepackages() if p.endswith("site-packages")]
    (target / "project_deps.pth").write_text("\n".join(deps) + "\n")
    scripts = venv / "bin"
    work = tmp / "elsewhere"
    work.mkdir()
    return py, scripts, work, wheel


def _run(cmd, cwd, timeout=600):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "QUADJAX_CONFIG_DIR")}
    env["TF_CPP_MIN_LOG_LEVEL"] = "3"
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def test_wheel_carries_the_configs_and_console_scripts(installed):
    import zipfile

    *_, wheel = installed
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        entry_points = z.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    for kind, count in (("params", 4), ("randomization", 2), ("train", 7)):
        found = [n for n in names if n.startswith(f"quadjax/configs/{kind}/")]
        assert len(found) >= count, (kind, found)
    for script in ("quadjax-demo", "quadjax-train-brax", "quadjax-train-sb3", "quadjax-evaluate",
                   "quadjax-sysid", "quadjax-train-apg"):  # fmt: skip
        assert script in entry_points


def test_installed_package_outside_the_repo(installed):
    py, _, work, _ = installed
    res = _run([str(py), "-c", USE], cwd=work)
    assert "INSTALLED-OK" in res.stdout, res.stderr[-3000:]


@pytest.mark.slow
def test_installed_tiny_training_from_a_config_name(installed):
    py, scripts, work, _ = installed
    tiny = [
        "ppo.num_timesteps=400", "ppo.num_envs=8", "ppo.batch_size=8", "ppo.num_minibatches=2",
        "ppo.unroll_length=5", "ppo.num_evals=2", "ppo.num_eval_envs=8",
        "env.options.episode_seconds=0.2", "network.policy_hidden=[8]", "network.value_hidden=[8]",
    ]  # fmt: skip
    cmd = [str(scripts / "quadjax-train-brax"), "--config", "hover_brax", "--out", "run",
           "--quiet"] + [a for kv in tiny for a in ("--set", kv)]  # fmt: skip
    res = _run(cmd, cwd=work)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (work / "run" / "config.yaml").exists()
    bad = _run([str(scripts / "quadjax-train-brax"), "--config", "hover_brx", "--out", "r2"], work)
    assert bad.returncode == 2 and "hover_brax" in bad.stderr and "available" in bad.stderr
