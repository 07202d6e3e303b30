"""A task defined here, outside the package, flies in every adapter after register_task."""

import dataclasses
import pickle

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.envs import QuadEnv
from quadjax.tasks import hover
from quadjax.tasks.step import task_step


def _terminated(err, config):
    """Only the height matters: the episode ends more than max_pos_error above or below."""
    return jnp.abs(err[2]) > config.max_pos_error


def _step(key, state, action, config=hover.HoverConfig()):
    return task_step(CLIMB, key, state, action, config)


CLIMB = dataclasses.replace(hover.TASK, name="climb", step=_step, terminated=_terminated)
qj.register_task(CLIMB, replace=True)  # replace: every pytest worker imports this file


def test_the_task_runs_with_its_own_termination():
    env = QuadEnv("climb", episode_seconds=0.1)
    _, s = env.reset(jax.random.PRNGKey(0))
    sideways = s._replace(x=s.x.at[0].add(5.0))  # 5 m off sideways, at the right height
    out = env.step(jax.random.PRNGKey(1), sideways, jnp.zeros(4))
    assert not bool(out.terminated)
    assert bool(QuadEnv("hover").step(jax.random.PRNGKey(1), sideways, jnp.zeros(4)).terminated)
    assert "climb" in qj.envs.TASKS and pickle.loads(pickle.dumps(env)).task is CLIMB


def test_every_adapter_and_the_training_config_take_it():
    import gymnasium as gym

    from quadjax.envs.gym_env import QuadjaxVectorEnv
    from quadjax.envs.gymnax_env import make
    from quadjax.envs.sb3_env import QuadjaxVecEnv
    from quadjax.training.config import load_config

    single = gym.make("quadjax/Climb-v0")
    single.reset(seed=0)
    single.step(np.zeros(4, np.float32))
    vec = QuadjaxVectorEnv("climb", num_envs=2)
    vec.reset(seed=0)
    vec.step(np.zeros((2, 4), np.float32))
    sb3 = QuadjaxVecEnv("climb", num_envs=2)
    sb3.reset()
    sb3.step(np.zeros((2, 4), np.float32))
    env, params = make("climb")
    _, state = env.reset(jax.random.PRNGKey(0), params)
    env.step(jax.random.PRNGKey(1), state, jnp.zeros(4), params)
    assert load_config("hover_apg", ["task=climb"]).task == "climb"


@pytest.mark.brax
def test_brax_takes_it_too():
    from brax import envs

    import quadjax.envs.brax_env  # noqa: F401

    benv = envs.get_environment("quadjax_climb")
    benv.step(benv.reset(jax.random.PRNGKey(0)), jnp.zeros(4))


def test_bad_registrations_are_named():
    with pytest.raises(ValueError, match="expected a quadjax.tasks.task.Task"):
        qj.register_task("climb")
    with pytest.raises(ValueError, match="'hover' is a shipped task"):
        qj.register_task(hover.TASK)
    with pytest.raises(ValueError, match="registered already"):
        qj.register_task(CLIMB)
    with pytest.raises(ValueError, match="lowercase letters"):
        qj.register_task(dataclasses.replace(CLIMB, name="Climb-v1"))
    with pytest.raises(ValueError, match="unknown task 'clmb'.*'climb'"):
        QuadEnv("clmb")
