import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.envs.core import QuadEnv
from quadjax.training.evaluation import baseline_action, evaluate, summarize
from quadjax.training.report import fixed_physics, parse_perturbation


def test_baseline_hovers_from_the_default_distribution():
    env = QuadEnv("hover")
    res = evaluate(env, baseline_action(env), episodes=64, seed=0)
    s = summarize(res, "hover")
    assert s["episodes"] == 64
    # The geometric controller's transient leaves the 0.6 m box from a few of the hardest
    # starts (90 deg tilt and 1 m/s); every episode it keeps ends within 1 mm.
    assert s["success_rate"] >= 0.85 and s["crash_rate"] <= 0.15
    assert s["success_rate"] + s["crash_rate"] == pytest.approx(1.0)
    assert s["final_pos_error_m"] < 1e-3


def test_a_falling_controller_crashes_and_never_succeeds():
    env = QuadEnv("hover")
    res = evaluate(env, lambda obs, s: -jnp.ones(4), episodes=16, seed=0)
    s = summarize(res, "hover")
    assert s["crash_rate"] == 1.0 and s["success_rate"] == 0.0
    assert s["final_pos_error_m"] is None  # no episode survived
    assert (res["steps"] < env.episode_steps).all()
    assert s["control_effort"] == pytest.approx(1.0)


def test_same_seed_same_episodes_and_tracking_rmse():
    env = QuadEnv("track")
    a = evaluate(env, baseline_action(env), episodes=4, seed=3, keep=2)
    b = evaluate(env, baseline_action(env), episodes=4, seed=3, keep=2)
    assert (a["traj"] == b["traj"]).all()
    assert a["traj"].shape == (2, env.episode_steps + 1, 13)
    s = summarize(a, "track")
    assert s["crash_rate"] == 0.0 and s["rmse_m"] < 0.1 and s["success_rate"] >= 0.5


def test_bad_evaluation_input():
    env = QuadEnv("hover")
    with pytest.raises(ValueError, match="episodes"):
        evaluate(env, baseline_action(env), episodes=0, seed=0)
    assert parse_perturbation(["mass=1.2", "k_thrust=0.8"]) == {"mass": 1.2, "k_thrust": 0.8}
    with pytest.raises(ValueError, match="NAME=FACTOR"):
        parse_perturbation(["wings=2"])
    with pytest.raises(ValueError, match="FACTOR must be a number in"):
        parse_perturbation(["mass=-1"])


def test_fixed_physics_flies_one_off_nominal_vehicle():
    env = QuadEnv("hover", randomization=fixed_physics({"mass": 1.2, "k_thrust": 0.8}))
    nominal = env.params
    for seed in (0, 1):
        _, s = env.reset(jax.random.PRNGKey(seed))
        assert float(s.params.mass) == pytest.approx(1.2 * float(nominal.mass))
        assert float(s.params.k_thrust) == pytest.approx(0.8 * float(nominal.k_thrust))
        assert float(s.params.k_drag) == float(nominal.k_drag)  # not named: the preset's


def test_baseline_that_knows_the_physics_holds_an_off_nominal_vehicle():
    env = QuadEnv("hover", randomization=fixed_physics({"mass": 1.2}), p_at_target=1.0)
    blind = summarize(evaluate(env, baseline_action(env), episodes=8, seed=0), "hover")
    oracle = baseline_action(env, knows_physics=True)
    told = summarize(evaluate(env, oracle, episodes=8, seed=0), "hover")
    assert blind["success_rate"] == 0.0 and blind["final_pos_error_m"] > 0.05  # sags
    assert told["success_rate"] == 1.0 and told["final_pos_error_m"] < 1e-3


def test_evaluation_starts_are_the_states_evaluate_flies():
    from quadjax.training.evaluation import evaluation_starts

    env = QuadEnv("hover", randomization="default", episode_seconds=0.05)
    starts = evaluation_starts(env, episodes=5, seed=3)
    out = evaluate(env, lambda o, s: jnp.zeros(4), episodes=5, seed=3, keep=5)
    # the same draws; jit fuses the quaternion arithmetic differently (last-digit rounding)
    np.testing.assert_allclose(np.asarray(starts.x), out["traj"][:, 0], rtol=1e-5, atol=1e-6)
    assert len(set(np.asarray(starts.params.mass).tolist())) == 5  # physics per episode


def test_evaluation_in_chunks_matches_one_batch_and_counts_are_bounded(monkeypatch):
    import quadjax.training.evaluation as ev
    from quadjax.training.evaluation import MAX_EPISODES, check_episodes

    env = QuadEnv("hover", episode_seconds=0.5)
    act = baseline_action(env)
    whole = evaluate(env, act, episodes=5, seed=2, keep=2)
    monkeypatch.setattr(ev, "CHUNK_EPISODES", 2)  # 3 chunks, the last one padded
    chunked = evaluate(env, act, episodes=5, seed=2, keep=2)
    for key in ("crashed", "success", "final_pos_error", "rmse", "steps"):
        np.testing.assert_allclose(chunked[key], whole[key], rtol=1e-6)
        assert chunked[key].shape == (5,)
    # The same episodes; float32 rounding may differ between the two batch sizes' programs
    # (1e-6 rad/s seen; a wrong key or a shifted chunk is off by orders of magnitude more).
    np.testing.assert_allclose(chunked["traj"], whole["traj"], rtol=1e-4, atol=1e-5)
    for bad in (0, -1, 2.5, True, MAX_EPISODES + 1, 2**31, 2**40):
        with pytest.raises(ValueError, match="episodes"):
            check_episodes(bad)


def test_perturbations_must_be_finite_positive_factors():
    for item in ("mass=inf", "mass=nan", "mass=-1", "mass=0", "mass=x", "wings=2",
                 "mass=1e-300", "mass=1e300"):  # fmt: skip
        with pytest.raises(ValueError, match="perturb"):
            parse_perturbation([item])
    assert parse_perturbation(["mass=1.2", "k_thrust=8e-1"]) == {"mass": 1.2, "k_thrust": 0.8}


def test_the_baseline_flies_rotor_speeds_beside_an_onboard_loop_policy():
    from quadjax.training.evaluation import baseline_env

    env = QuadEnv("hover", action_mode="ctbr", actuator={"latency": [0.01, 0.01]})
    geo = baseline_env(env)
    assert geo.config.plant.action_mode == "rotors" and env.config.plant.action_mode == "ctbr"
    assert geo.config.plant.actuator == env.config.plant.actuator and geo.params is env.params
    with pytest.raises(ValueError, match="onboard PID loop"):
        evaluate(env, baseline_action(env), episodes=4, seed=0)
    s = summarize(evaluate(geo, baseline_action(geo), episodes=32, seed=0), "hover")
    assert s["success_rate"] >= 0.8
    # the same starts as the policy's episodes
    a = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))[1].x
    b = jax.vmap(geo.reset)(jax.random.split(jax.random.PRNGKey(0), 4))[1].x
    np.testing.assert_array_equal(a, b)
    assert baseline_env(QuadEnv("hover")).config.plant.action_mode == "rotors"


def test_a_numpy_policy_is_evaluated_on_the_same_episodes_by_the_same_rule():
    from quadjax.envs import QuadEnv
    from quadjax.training.evaluation import evaluate, evaluate_numpy, summarize

    env = QuadEnv("hover", episode_seconds=1.5)
    ref = evaluate(env, lambda obs, s: -jnp.tanh(obs[:4]), episodes=6, seed=4)
    out = evaluate_numpy(env, lambda obs: -np.tanh(obs[:, :4]), episodes=6, seed=4)
    for key in ("crashed", "success", "steps"):
        np.testing.assert_array_equal(out[key], ref[key])
    for key in ("final_pos_error", "hold_error", "rmse", "control_effort"):
        np.testing.assert_allclose(out[key], ref[key], rtol=1e-4, atol=1e-5)
    assert summarize(out, "hover").keys() == summarize(ref, "hover").keys()
    with pytest.raises(ValueError, match=r"policy: expected actions of shape \(6, 4\)"):
        evaluate_numpy(env, lambda obs: np.zeros((6, 3)), episodes=6, seed=4)


def test_an_evaluation_in_wind_replaces_the_run_own_wind_in_its_section():
    from quadjax.training.config import load_config
    from quadjax.training.report import surroundings_options, with_surroundings

    options = load_config("hover_wind_brax").env.options  # wind and pushes in `plant`
    calm = surroundings_options(wind=0.0, push=0.0)
    merged = with_surroundings(options, calm)
    assert merged["plant"]["wind"] == calm["wind"] and "wind" not in merged
    assert merged["plant"]["action_mode"] == options["plant"]["action_mode"]
    assert merged["observation"] == options["observation"]
    env = QuadEnv("hover", params="crazyflie_x_aero", **merged)  # the run's env, calm
    assert env.config.plant.wind.speed == (0.0, 0.0)
    short = with_surroundings({"wind": {"speed": [1.0, 2.0]}, "w_pos": 1.0}, calm)
    assert short == {"w_pos": 1.0, "plant": calm}  # the short form moves into the section
