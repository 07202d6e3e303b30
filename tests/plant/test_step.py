"""The plant step on its own: no task, the same flight as a task's step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.dynamics import hover_state
from quadjax.envs import QuadEnv
from quadjax.params import load_params
from quadjax.plant.config import PlantConfig
from quadjax.plant.state import new_plant
from quadjax.plant.step import step

P = load_params("crazyflie_x")


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"action_mode": "ctbr", "actuator": {"latency": [0.01, 0.01]}},
        {"action_mode": "velocity"},
    ],
)
def test_action_zero_holds_hover_for_any_plant(options):
    config = PlantConfig(**options)
    x = hover_state(P)
    plant = new_plant(jax.random.PRNGKey(0), x, P, None, config)
    out = jax.jit(lambda p, x: step(None, p, x, jnp.zeros(4), P, config, 0))(plant, x)
    np.testing.assert_allclose(out.x, x, atol=1e-6)
    assert bool(out.finite) and out.plant.last_action.shape == (4,)


def test_a_task_step_is_the_plant_step_plus_the_task():
    env = QuadEnv("hover", sensors={}, wind={"speed": [1.0, 2.0]}, params="crazyflie_x_aero")
    key = jax.random.PRNGKey(3)
    _, s = jax.jit(env.reset)(key)
    action = jnp.array([0.3, -0.2, 0.1, 0.0])
    out = jax.jit(env.step)(key, s, action)
    fly = jax.jit(lambda s: step(key, s.plant, s.x, action, s.params, env.config.plant, s.t))
    plant = fly(s)
    # (two compiled programs: equal up to float32 rounding)
    np.testing.assert_allclose(out.state.x, plant.x, rtol=1e-6, atol=1e-6)
    for a, b in zip(jax.tree.leaves(out.state.plant), jax.tree.leaves(plant.plant), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
    assert int(out.state.t) == 1


def test_the_plant_refuses_a_wrong_action_and_a_missing_key():
    config = PlantConfig(actuator={"motor_noise": 5.0})
    x = hover_state(P)
    plant = new_plant(jax.random.PRNGKey(0), x, P, None, config)
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        step(jax.random.PRNGKey(1), plant, x, jnp.zeros(3), P, config, 0)
    with pytest.raises(ValueError, match="motor noise needs the step's key"):
        step(None, plant, x, jnp.zeros(4), P, config, 0)
