import copy
import pickle

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper

from quadjax.envs import QuadEnv
from quadjax.envs.gymnax_env import EnvParams, QuadjaxGymnaxEnv, make, stack_env_params
from quadjax.params import load_params


@pytest.fixture(scope="module")
def hover():
    return make("hover", episode_seconds=0.05)


def _rollout(env, params, key, actions):
    obs, s = env.reset(key, params)

    def body(s, ka):
        obs, s, r, term, trunc, info = env.step(ka[0], s, ka[1], params)
        return s, (obs, r, term, trunc)

    keys = jax.random.split(jax.random.fold_in(key, 1), actions.shape[0])
    return jax.lax.scan(body, s, (keys, actions))[1]


@pytest.mark.parametrize("task", ["hover", "track", "reach"])
def test_matches_quadenv_and_gymnax_api(task):
    env, params = make(task)
    qe = QuadEnv(task)
    key = jax.random.PRNGKey(3)
    obs, s = env.reset(key, params)
    obs_q, s_q = qe.reset(key)
    np.testing.assert_allclose(obs, obs_q, rtol=1e-5, atol=1e-6)
    a = jnp.full(env.num_actions, 0.1)
    k = jax.random.PRNGKey(4)
    out = env.step_env(k, s, a, params)
    ref = qe.step(k, s_q, a)
    np.testing.assert_allclose(out[0], ref.obs, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out[2], ref.reward, rtol=1e-5, atol=1e-5)
    assert env.observation_space(params).shape == (qe.observation_size,)
    assert env.action_space(params).shape == (qe.action_size,)
    assert env.action_space(params).contains(a)
    assert env.name == f"quadjax/{task.capitalize()}-v0"
    assert params.max_steps_in_episode == qe.episode_steps


def test_autoreset_truncation_and_final_observation(hover):
    env, params = hover  # 5 control steps per episode
    _, s = env.reset(jax.random.PRNGKey(0), params)
    flags = []
    for i in range(5):
        obs, s, r, term, trunc, info = env.step(jax.random.PRNGKey(i), s, jnp.zeros(4), params)
        flags.append(bool(trunc))
    assert flags == [False] * 4 + [True] and not bool(term)
    assert int(s.t) == 0  # a new episode started in the same step
    assert not np.allclose(info["final_observation"], obs)
    assert bool(info["truncated"]) and not bool(info["terminated"])


@pytest.mark.parametrize("task", ["hover", "track", "reach"])
def test_is_terminated_is_the_rule_step_env_applies(task):
    env, params = make(task)
    _, s = env.reset(jax.random.PRNGKey(0), params)
    assert not bool(env.is_terminated(s, params))
    far = s._replace(x=s.x.at[0].add(3 * env.quad_env.config.max_pos_error))
    assert bool(env.is_terminated(far, params))
    assert bool(env.is_terminated(s._replace(x=s.x.at[5].set(jnp.nan)), params))
    for start in (s, far):
        _, new, _, term, _ = env.step_env(jax.random.PRNGKey(1), start, jnp.zeros(4), params)
        assert bool(term) == bool(env.is_terminated(new, params))


def test_raw_and_typed_keys_agree(hover):
    env, params = hover
    a = jnp.zeros((3, 4))
    raw = _rollout(env, params, jax.random.PRNGKey(5), a)
    typed = _rollout(env, params, jax.random.key(5), a)
    for x, y in zip(raw, typed, strict=True):
        np.testing.assert_array_equal(x, y)


def test_pickle_and_deepcopy_keep_behaviour(hover):
    env, params = hover
    _, s = env.reset(jax.random.PRNGKey(0), params)
    ref = env.step(jax.random.PRNGKey(1), s, jnp.full(4, 0.2), params)
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        out = clone.step(jax.random.PRNGKey(1), s, jnp.full(4, 0.2), params)
        np.testing.assert_array_equal(out[0], ref[0])
    assert pickle.loads(pickle.dumps(params)).options.keys() == params.options.keys()


def test_new_vehicle_and_weights_do_not_retrace_and_vmap_randomises(hover):
    env, params = hover
    traces = []

    def step(key, s, a, p):
        traces.append(1)
        return env.step(key, s, a, p)

    step = jax.jit(step)
    _, s = env.reset(jax.random.PRNGKey(0), params)
    heavy = env.make_params(vehicle=params.vehicle.replace(mass=params.vehicle.mass * 1.3))
    for p in (params, heavy, env.make_params(w_pos=5.0, alive_bonus=0.5)):
        step(jax.random.PRNGKey(1), s, jnp.zeros(4), p)
    assert len(traces) == 1
    # domain randomisation as a vmap over stacked EnvParams: heavier drones sink faster
    stacked = stack_env_params([params, heavy])
    keys = jax.random.split(jax.random.PRNGKey(2), 2)
    obs, states = jax.vmap(env.reset, in_axes=(None, 0))(keys[0], stacked)
    for k in keys:
        obs, states, *_ = jax.vmap(env.step, in_axes=(None, 0, None, 0))(
            k, states, jnp.zeros(4), stacked
        )
    vz = np.asarray(states.x[:, 9])  # body-z velocity after two steps from the same start
    assert vz[1] < vz[0]


def test_thousands_of_envs_under_jit_vmap(hover):
    env, params = hover
    n = 2048
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    obs, states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    obs, states, r, term, trunc, info = step(keys, states, jnp.zeros((n, 4)), params)
    assert obs.shape == (n, env.observation_space(params).shape[0]) and r.shape == (n,)
    assert np.all(np.isfinite(np.asarray(obs)))


def test_gymnax_wrappers(hover):
    env, params = hover
    from gymnax.experimental import RolloutWrapper
    from gymnax.wrappers.gym import GymnaxToVectorGymWrapper

    wrapped = LogWrapper(FlattenObservationWrapper(env))
    obs, s = wrapped.reset(jax.random.PRNGKey(0), params)
    for i in range(5):
        obs, s, r, term, trunc, info = wrapped.step(jax.random.PRNGKey(i), s, jnp.zeros(4), params)
    assert bool(info["returned_episode"]) and float(info["returned_episode_lengths"]) == 5
    assert obs.ndim == 1

    venv = GymnaxToVectorGymWrapper(env, num_envs=3, params=params, seed=0)
    obs, _ = venv.reset(seed=1)
    obs, r, term, trunc, _ = venv.step(np.zeros((3, 4), np.float32))
    assert np.asarray(obs).shape == (3, env.num_actions + 18) and np.asarray(r).shape == (3,)

    def policy(w, obs, key):
        return jnp.tanh(w @ obs)

    rw = RolloutWrapper(policy, env=env, env_params=params, num_env_steps=5)
    w = jnp.zeros((2, 4, env.observation_space(params).shape[0]))
    *_, returns = rw.population_rollout(jax.random.split(jax.random.PRNGKey(0), 2), w)
    assert returns.shape == (2, 2, 1) and np.all(np.isfinite(np.asarray(returns)))


def test_bad_input_is_named(hover):
    env, params = hover
    _, s = env.reset(jax.random.PRNGKey(0), params)
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        env.step(jax.random.PRNGKey(0), s, jnp.zeros(3), params)
    with pytest.raises(ValueError, match="vehicle.mass"):
        env.make_params(vehicle=params.vehicle.replace(mass=jnp.asarray(-1.0)))
    with pytest.raises(ValueError, match="not numeric options"):
        env.make_params(substeps=4)
    with pytest.raises(ValueError, match="w_pos"):
        env.make_params(w_pos=-1.0)
    with pytest.raises(ValueError, match="rotors"):
        env.make_params(vehicle="firefly_hex")
    assert isinstance(env.make_params(vehicle="crazyflie_x"), EnvParams)
    with pytest.raises(ValueError, match="model terms.*aero"):
        env.make_params(vehicle="crazyflie_x_aero")
    with pytest.warns(UserWarning, match="weight is .*x the nominal"):
        env.make_params(vehicle=params.vehicle.replace(mass=params.vehicle.mass * 30))
    aero_env, aero = make("hover", params="crazyflie_x_aero", episode_seconds=0.05)
    with pytest.raises(ValueError, match=r"params\[1\].vehicle has 4 rotors and model terms"):
        stack_env_params([params, aero])
    with pytest.raises(ValueError, match="non-empty list"):
        stack_env_params([])


def test_transition_gradients_match_finite_differences(x64):
    env = QuadjaxGymnaxEnv("hover", p_at_target=0.0, max_tilt_deg=20.0, vel_range=0.3)
    assert env.supports_transition_gradients
    params = env.default_params
    assert params.vehicle.mass.dtype == jnp.float64
    T = 8
    _, s0 = env.reset(jax.random.PRNGKey(0), params)
    keys = jax.random.split(jax.random.PRNGKey(1), T)

    def rewards(e, actions):
        def body(s, ka):
            _, s, r, *_ = e.step(ka[0], s, ka[1], params)
            return s, r

        return jax.lax.scan(body, s0, (keys, actions))[1]

    live = env.with_transition_gradients()
    ret = jax.jit(lambda a: jnp.sum(rewards(live, a)))
    a = 0.2 * jax.random.normal(jax.random.PRNGKey(2), (T, 4))
    jac = jax.jit(jax.jacrev(lambda a: rewards(live, a)))(a)  # (T rewards, T, 4)
    g = jac.sum(axis=0)
    for i in range(3):
        v = jax.random.normal(jax.random.PRNGKey(10 + i), a.shape)
        eps = 1e-6
        fd = (ret(a + eps * v) - ret(a - eps * v)) / (2 * eps)
        np.testing.assert_allclose(jnp.vdot(g, v), fd, rtol=1e-5, atol=1e-8)
    assert float(jnp.abs(jac[1:, 0]).max()) > 0.0  # later rewards see the first action
    # default: observation and state are detached, so later rewards do not see a_0
    detached = jax.jit(jax.jacrev(lambda a: rewards(env, a)))(a)
    assert float(jnp.abs(detached[1:, 0]).max()) == 0.0
    np.testing.assert_allclose(detached[0, 0], jac[0, 0], rtol=1e-10)  # same-step reward
    assert not env.transition_gradients_enabled and live.transition_gradients_enabled


def test_preset_vehicle_by_name_equals_loaded():
    env = QuadjaxGymnaxEnv("hover", params="quad450_x")
    np.testing.assert_allclose(env.default_params.vehicle.mass, load_params("quad450_x").mass)


@pytest.mark.slow
def test_evolution_strategy_improves_the_return():
    """End to end with a library that consumes gymnax envs: evosax's OpenAI-ES through
    gymnax's RolloutWrapper. The policy sets the collective thrust (altitude hold) from a
    linear map of the observation; its return rises from the hover command's (measured:
    20.7 -> 28.7 after 30 generations)."""
    import optax
    from evosax.algorithms import Open_ES
    from gymnax.experimental import RolloutWrapper

    env, params = make(
        "hover",
        episode_seconds=1.0,
        p_at_target=0.0,
        max_tilt_deg=0.0,
        rate_range=0.0,
        vel_range=0.5,
        pos_range=0.3,
        action_mode="thrust_torque",
    )
    n_obs = env.observation_space(params).shape[0]
    w0 = {"w": jnp.zeros(n_obs), "b": jnp.zeros(())}

    def policy(w, obs, key):
        return jnp.zeros(4).at[0].set(jnp.tanh(w["w"] @ obs + w["b"]))

    rollout = RolloutWrapper(policy, env=env, env_params=params)
    es = Open_ES(16, w0, optimizer=optax.adam(0.05), std_schedule=optax.constant_schedule(0.1))
    es_params = es.default_params
    state = es.init(jax.random.PRNGKey(0), w0, es_params)
    eval_keys = jax.random.split(jax.random.PRNGKey(99), 16)

    @jax.jit
    def generation(state, key):
        k_ask, k_eval, k_tell = jax.random.split(key, 3)
        pop, state = es.ask(k_ask, state, es_params)
        returns = rollout.population_rollout(jax.random.split(k_eval, 4), pop)[-1]
        state, _ = es.tell(k_tell, pop, -returns.mean(axis=(1, 2)), state, es_params)
        return state

    def score(w):
        return float(rollout.batch_rollout(eval_keys, w)[-1].mean())

    before = score(w0)
    for g in range(30):
        state = generation(state, jax.random.PRNGKey(g))
    after = score(es.get_mean(state))
    assert after > before + 3.0, (before, after)


def test_the_options_table_matches_the_code():
    from pathlib import Path

    from quadjax.envs.gymnax_env import numeric_options
    from quadjax.registry import get_task

    text = (Path(__file__).parents[2] / "docs" / "environments.md").read_text()
    for task in ("hover", "track", "reach"):
        row = next(line for line in text.splitlines() if line.startswith(f"| {task} | `"))
        numeric, static = (
            set(cell.replace("`", "").split(", ")) for cell in row.split(" | ")[1:3]
        )
        config = get_task(task).config_cls()
        assert numeric == set(numeric_options(config))
        assert numeric | {s.strip(" |") for s in static} == set(config.flat())


def test_messages_a_user_can_act_on(hover):
    from quadjax.schema import ConfigError

    env, _ = hover
    with pytest.raises(ConfigError, match="^w_pos: expected a number, got 'x'$"):
        env.make_params(w_pos="x")
    with pytest.raises(ConfigError, match=r"target\[2\]: required"):
        env.make_params(target=[1.0, 2.0])
    for options, match in (
        ({"sensors": 5}, "^sensors: expected a mapping of SensorConfig options, or null"),
        ({"sensors": {"imu": 5}}, "^sensors.imu: expected a mapping of ImuConfig options"),
        ({"actuator": 5}, "^actuator: expected a mapping of ActuatorConfig options"),
    ):
        with pytest.raises(ConfigError, match=match):
            QuadEnv("hover", **options)
