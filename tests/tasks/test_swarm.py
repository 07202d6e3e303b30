"""Multi-drone tasks: layouts, collision counting, and the avoidance baseline on a swap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.params import load_params
from quadjax.tasks import swarm
from quadjax.tasks.swarm import SwarmTaskConfig

P = load_params("crazyflie_x")


@pytest.mark.parametrize("task", swarm.SWARM_TASKS)
def test_layouts_start_apart_with_one_target_each(task):
    cfg = SwarmTaskConfig(task=task, num_drones=6)
    start, goal = swarm.targets(jax.random.PRNGKey(1), cfg)
    for pts in (start, goal):
        d = np.linalg.norm(np.asarray(pts)[:, None] - np.asarray(pts)[None], axis=-1)
        assert np.min(d + 10 * np.eye(6)) > 2 * cfg.interactions.radius
    if task == "swap":
        np.testing.assert_allclose(goal[:, :2], -start[:, :2], atol=1e-6)
    obs, state = swarm.reset(jax.random.PRNGKey(0), P, cfg)
    assert obs.shape == (6, swarm.observation_size(4, cfg)) == (6, 43)
    assert state.plant.last_action.shape == (6, 4)


def test_neighbours_in_the_observation_are_nearest_first_and_masked():
    cfg = SwarmTaskConfig(num_drones=3, neighbours=4)
    obs, state = swarm.reset(jax.random.PRNGKey(0), P, cfg)
    others = np.asarray(obs[:, 22:]).reshape(3, 4, 7)
    np.testing.assert_array_equal(others[:, :, 6], [[1, 1, 0, 0]] * 3)  # 2 others, 2 empty
    d = np.linalg.norm(others[:, :2, 0:3], axis=-1)
    assert np.all(d[:, 0] <= d[:, 1])
    pos = np.asarray(state.x[:, 0:3])
    mine = np.linalg.norm(pos[0] - pos[1:], axis=-1)
    np.testing.assert_allclose(d[0], np.sort(mine), rtol=1e-5)


def test_the_fine_error_view_is_the_squashed_error_appended_last():
    cfg = SwarmTaskConfig(num_drones=4, fine_error_scale=0.1)
    obs, state = swarm.reset(jax.random.PRNGKey(0), P, cfg)
    plain, _ = swarm.reset(jax.random.PRNGKey(0), P, SwarmTaskConfig(num_drones=4))
    assert obs.shape == (4, swarm.observation_size(4, cfg)) == (4, plain.shape[1] + 3)
    np.testing.assert_array_equal(obs[:, :-3], plain)
    np.testing.assert_allclose(obs[:, -3:], np.tanh(np.asarray(obs[:, 0:3]) / 0.1), rtol=1e-6)
    assert np.all(np.abs(obs[:, -3:]) <= 1.0)


def test_a_collision_is_counted_ends_the_episode_and_costs_the_pair():
    cfg = SwarmTaskConfig(num_drones=4, radius=0.5)
    _, state = swarm.reset(jax.random.PRNGKey(0), P, cfg)
    x = state.x.at[1, 0:3].set(state.x[0, 0:3] + jnp.array([0.05, 0.0, 0.0]))
    step = jax.jit(swarm.step, static_argnums=3)
    out = step(jax.random.PRNGKey(1), state._replace(x=x), jnp.zeros((4, 4)), cfg)
    assert bool(out.terminated) and int(out.metrics["collisions"]) == 1
    r = np.asarray(out.reward)
    np.testing.assert_allclose(r[:2], -cfg.reward.crash_penalty)
    assert np.all(r[2:] > -cfg.reward.crash_penalty)
    assert float(out.metrics["min_separation"]) < 0.12 and not bool(out.metrics["is_success"])
    with pytest.raises(ValueError, match=r"actions: expected shape \(4, 4\)"):
        swarm.step(jax.random.PRNGKey(1), state, jnp.zeros((3, 4)), cfg)


def test_tall_airframes_collide_stacked_where_spheres_pass():
    spheres = SwarmTaskConfig(num_drones=4, radius=0.5)
    tall = SwarmTaskConfig(num_drones=4, radius=0.5, interactions={"radii": (0.06, 0.06, 0.15)})
    _, state = swarm.reset(jax.random.PRNGKey(0), P, spheres)
    x = state.x.at[1, 0:3].set(state.x[0, 0:3] + jnp.array([0.0, 0.0, 0.2]))  # 20 cm above
    step = jax.jit(swarm.step, static_argnums=3)
    hits = [
        int(
            step(jax.random.PRNGKey(1), state._replace(x=x), jnp.zeros((4, 4)), cfg).metrics[
                "collisions"
            ]
        )
        for cfg in (spheres, tall)
    ]
    assert hits == [0, 1]


def test_the_progress_reward_pays_the_distance_closed_in_the_step():
    base = SwarmTaskConfig(num_drones=4)
    shaped = SwarmTaskConfig(num_drones=4, reward={"w_progress": 50.0})
    _, state = swarm.reset(jax.random.PRNGKey(0), P, base)
    toward = state.targets - state.x[:, 0:3]
    vel = 0.5 * toward / jnp.linalg.norm(toward, axis=-1, keepdims=True)  # 0.5 m/s to it
    level = jnp.array([1.0, 0.0, 0.0, 0.0])  # body frame = world frame
    state = state._replace(x=state.x.at[:, 3:7].set(level).at[:, 7:10].set(vel))
    key, a = jax.random.PRNGKey(1), jnp.zeros((4, 4))
    out = swarm.step(key, state, a, base)
    out_shaped = swarm.step(key, state, a, shaped)
    before = np.linalg.norm(np.asarray(state.x[:, 0:3] - state.targets), axis=-1)
    after = np.linalg.norm(np.asarray(out.state.x[:, 0:3] - state.targets), axis=-1)
    assert np.all(before - after > 0.004)  # 0.5 m/s for 10 ms
    np.testing.assert_allclose(
        np.asarray(out_shaped.reward - out.reward), 50.0 * (before - after), rtol=1e-3
    )


def test_the_speed_cost_at_the_target_asks_an_arrived_drone_to_rest():
    base = SwarmTaskConfig(num_drones=4)
    settle = SwarmTaskConfig(num_drones=4, reward={"w_vel_fine": 10.0})
    _, state = swarm.reset(jax.random.PRNGKey(0), P, base)
    level = jnp.array([1.0, 0.0, 0.0, 0.0])
    vel = jnp.array([0.3, 0.0, 0.0])
    # drones 0 and 1 at their targets; 2 and 3, 2 m from theirs, lifted clear of them
    pos = state.x[:, 0:3].at[0:2].set(state.targets[0:2]).at[2:, 2].add(1.0)
    state = state._replace(
        x=state.x.at[:, 0:3].set(pos).at[:, 3:7].set(level).at[:, 7:10].set(vel)
    )
    key, a = jax.random.PRNGKey(1), jnp.zeros((4, 4))
    out = swarm.step(key, state, a, base)
    extra = np.asarray(swarm.step(key, state, a, settle).reward - out.reward)
    after = out.state.x
    speed = np.linalg.norm(np.asarray(after[:, 7:10]), axis=-1)
    dist = np.linalg.norm(np.asarray(after[:, 0:3] - state.targets), axis=-1)
    np.testing.assert_allclose(extra, -10.0 * speed * np.exp(-dist / 0.1), rtol=1e-4, atol=1e-5)
    assert np.all(extra[0:2] < -2.0)  # about 0.3 m/s at the target: 10 x 0.3 x ~0.97
    assert np.all(np.abs(extra[2:]) < 1e-3)  # far from the target the cost vanishes


def test_bad_layouts_are_refused():
    with pytest.raises(ValueError, match="start in contact"):
        SwarmTaskConfig(num_drones=40, radius=0.3)
    with pytest.raises(ValueError, match="at least 2 drones"):
        SwarmTaskConfig(num_drones=1)


def test_the_baseline_swaps_8_drones_and_without_avoidance_they_collide():
    cfg = SwarmTaskConfig(num_drones=8, episode_seconds=6.0)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)

    def run(avoid):
        act = lambda obs, s: swarm.baseline_actions(s, cfg, avoid)  # noqa: E731
        return jax.jit(jax.vmap(lambda k: swarm.rollout(k, P, cfg, act)))(keys)

    ok = run(swarm.AVOID)
    assert np.all(ok["success"]) and not np.any(ok["collided"])
    assert np.all(ok["min_separation"] > 2 * cfg.interactions.radius)
    assert float(np.max(ok["final_pos_error"])) < cfg.arrive_radius
    blind = run(None)
    assert np.all(blind["collided"]) and np.all(blind["terminated"])
