"""The episode's running statistics: is_success at its last step is the evaluation's rule.

Every adapter reports ``is_success``, ``episode_return`` and ``episode_length`` from
them (SB3 infos, Gymnasium info / final_info, gymnax info, Brax metrics).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.envs import QuadEnv
from quadjax.training.evaluation import _episode_keys, baseline_action, evaluate


def _streamed(env, act, episodes, seed):
    """Per episode: is_success, episode_return and episode_length at its last step."""

    def one(key):
        k_reset, k_run = _episode_keys(key)
        obs, s = env.reset(k_reset)

        def body(carry, k):
            obs, s, done, rec = carry
            out = env.step(k, s, act(obs, s))
            ended = ~done & (out.terminated | out.truncated)
            m = out.metrics
            now = (m["is_success"], m["episode_return"], m["episode_length"], out.reward)
            rec = tuple(jnp.where(ended, a, b) for a, b in zip(now[:3], rec, strict=True))
            return (out.obs, out.state, done | ended, rec), (out.reward, done)

        rec0 = (jnp.array(False), jnp.array(0.0), jnp.array(0, jnp.int32))
        keys = jax.random.split(k_run, env.episode_steps)
        (_, _, _, rec), (rewards, was_done) = jax.lax.scan(
            body, (obs, s, jnp.array(False), rec0), keys
        )
        return rec, jnp.sum(jnp.where(was_done, 0.0, rewards)), jnp.sum(~was_done)

    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    return jax.device_get(jax.jit(jax.vmap(one))(keys))


@pytest.mark.parametrize("task", ["hover", "track"])
def test_is_success_at_the_last_step_is_the_evaluation_success(task):
    env = QuadEnv(task, episode_seconds=3.0)
    seen = set()
    for act in (baseline_action(env), lambda obs, s: jnp.zeros(env.action_size)):
        (success, ret, length), ret_sum, steps = _streamed(env, act, 8, seed=5)
        ref = evaluate(env, act, 8, seed=5)
        np.testing.assert_array_equal(success, ref["success"])
        np.testing.assert_array_equal(length, steps)  # the steps up to the end
        np.testing.assert_allclose(ret, ret_sum, rtol=1e-5, atol=1e-4)
        seen |= set(success.tolist())
    assert seen == {True, False}  # the controller succeeds, zero actions do not


def test_the_hold_count_restarts_after_a_step_outside_the_bounds():
    from quadjax.tasks.episode import new_stats
    from quadjax.tasks.step import _update_stats

    env = QuadEnv("hover")
    _, s = env.reset(jax.random.PRNGKey(0))
    s = s._replace(stats=new_stats(jnp.float32))
    for distance, speed, expect in (
        (0.01, 0.0, 1),
        (0.02, 0.05, 2),
        (0.06, 0.0, 0),
        (0.0, 0.0, 1),
    ):
        st = _update_stats(s, jnp.float32(1.0), jnp.float32(distance), jnp.float32(speed),
                           jnp.array(True), env.config)  # fmt: skip
        assert int(st.hold) == expect
        s = s._replace(stats=st)
    assert float(s.stats.ret) == 4.0


HOLD = {"episode_seconds": 1.5, "p_at_target": 1.0}
"""Every start at the target, at rest: zero actions hold it (a success), 150 steps."""


def test_every_adapter_reports_success_return_and_length_at_the_episode_end():
    from quadjax.envs.gym_env import QuadjaxVectorEnv
    from quadjax.envs.gymnax_env import make
    from quadjax.envs.sb3_env import QuadjaxVecEnv

    sb3 = QuadjaxVecEnv("hover", num_envs=2, **HOLD)
    sb3.reset()
    total = np.zeros(2)
    for _ in range(150):
        _, rew, dones, infos = sb3.step(np.zeros((2, 4), np.float32))
        total += rew
    assert dones.all() and all(i["is_success"] is True for i in infos)
    assert [i["episode"]["l"] for i in infos] == [150, 150]
    np.testing.assert_allclose([i["episode"]["r"] for i in infos], total, rtol=1e-4)

    vec = QuadjaxVectorEnv("hover", num_envs=2, autoreset_mode="SameStep", **HOLD)
    vec.reset(seed=0)
    for _ in range(150):
        _, _, term, trunc, info = vec.step(np.zeros((2, 4), np.float32))
    final = info["final_info"]
    assert trunc.all() and final["is_success"].all() and (final["episode_length"] == 150).all()

    env, params = make("hover", **HOLD)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    for i in range(150):
        _, state, _, _, trunc, info = env.step(jax.random.PRNGKey(i), state, jnp.zeros(4), params)
    assert bool(trunc) and bool(info["is_success"]) and int(info["episode_length"]) == 150
    # Zero actions from the usual random starts: no success, and the flag is a bool.
    env, params = make("hover", episode_seconds=1.5)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    for i in range(150):
        _, state, _, term, trunc, info = env.step(
            jax.random.PRNGKey(i), state, jnp.zeros(4), params
        )
        if bool(term | trunc):
            break
    assert info["is_success"].dtype == bool and not bool(info["is_success"])


@pytest.mark.brax
def test_brax_metrics_carry_success_and_non_finite_ends():
    from brax import envs as brax_envs

    import quadjax.envs.brax_env  # noqa: F401

    benv = brax_envs.get_environment("quadjax_hover", **HOLD)
    state = benv.reset(jax.random.PRNGKey(0))
    state = jax.jit(
        lambda s: jax.lax.fori_loop(0, 150, lambda i, s: benv.step(s, jnp.zeros(4)), s)
    )(state)
    assert {"pos_error", "is_success", "nonfinite"} <= set(state.metrics)
    assert float(state.metrics["is_success"]) == 1.0  # the last step of a held episode
    assert float(state.metrics["nonfinite"]) == 0.0
