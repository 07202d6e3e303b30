import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from quadjax.training import apg, load_policy  # noqa: E402
from quadjax.training.apg import train_apg  # noqa: E402
from quadjax.training.config import check_config, make_env  # noqa: E402
from quadjax.training.report import evaluate_run  # noqa: E402


@pytest.fixture(scope="module")
def apg_run(tmp_path_factory, tiny_config):
    run = tmp_path_factory.mktemp("apg") / "run"
    summary = train_apg(tiny_config("apg"), run, show_progress=False)
    return run, summary


def test_run_folder_checkpoints_and_log(apg_run):
    run, summary = apg_run
    assert summary["trainer"] == "apg" and summary["steps"] >= 256
    ckpts = sorted((run / "checkpoints").iterdir())
    assert len(ckpts) == 2  # num_checkpoints
    lines = [json.loads(x) for x in (run / "progress.jsonl").read_text().splitlines()]
    assert [r["step"] for r in lines] == [int(c.name) for c in ckpts]
    for key in ("training/actor_loss", "training/grad_norm", "training/v_loss", "training/sps"):
        assert np.isfinite(lines[-1][key])
    t = summary["time_s"]
    assert t["train_compile_s"] > 0 and t["eval_s"] == 0
    parts = ["startup_s", "env_compile_s", "train_compile_s", "train_s", "eval_s"]
    assert sum(t[k] for k in parts) == pytest.approx(t["total_s"], abs=0.1)


def test_policy_loads_and_flies(apg_run):
    run, _ = apg_run
    policy = load_policy(run, trainer="apg", task="hover")
    env = policy.make_env()
    obs, _ = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 6))
    act = policy(obs)
    assert act.shape == (6, 4) and float(jnp.abs(act).max()) <= 1.0


@pytest.mark.slow  # evaluate_run is the trainers' shared report (tested fast with Brax)
def test_the_report_takes_an_apg_run(apg_run, tmp_path):
    run, _ = apg_run
    report = evaluate_run(run, episodes=4, json_path=tmp_path / "r.json", plots=False, gif=False)
    assert 0.0 <= report["success_rate"] <= 1.0 and report["trainer"] == "apg"


@pytest.mark.slow  # the resume logic is start_run's, tested fast with the Brax trainer
def test_resume_and_folder_rules(apg_run, tmp_path, tiny_config):
    run, summary = apg_run
    with pytest.raises(FileExistsError, match="--resume"):
        train_apg(tiny_config("apg"), run, show_progress=False)
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    # (the same iterations per checkpoint as the first run: the same program, compiled once)
    longer = tiny_config("apg", num_timesteps=512, num_checkpoints=4)
    more = train_apg(longer, copy, resume=True)
    assert more["steps"] > summary["steps"]
    again = train_apg(longer, copy, resume=True)
    assert again["message"] == "budget already trained"
    changed = tiny_config("apg", num_timesteps=512, num_checkpoints=4)
    changed["env"]["options"]["integral_obs"] = True
    changed["apg"]["horizon"] = 4
    with pytest.raises(ValueError, match=r"in apg.horizon \(.*\), env.options.integral_obs"):
        train_apg(changed, copy, resume=True)
    with pytest.raises(ValueError, match="trainer"):
        train_apg(tiny_config("brax"), tmp_path / "other", show_progress=False)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"critic_minibatches": 3}, "apg.critic_minibatches: must divide"),
        ({"horizon": 0}, "apg.horizon"),
        ({"discounting": 1.5}, "apg.discounting"),
        ({"lr_schedule": "exponential"}, "apg.lr_schedule"),
        ({"method": "ppo"}, "apg.method"),
        ({"unroll_length": 5}, "apg.unroll_length: unknown key"),
    ],
)
def test_bad_settings_are_named(tiny_config, change, match):
    with pytest.raises(ValueError, match=match):
        check_config(tiny_config("apg", **change))


def test_privileged_critic_is_refused(tiny_config):
    cfg = tiny_config("apg")
    cfg["network"]["value_obs"] = "privileged"
    with pytest.raises(ValueError, match="Brax-only"):
        check_config(cfg)


def _functions(tiny_config, **apg_settings):
    cfg = check_config(tiny_config("apg", **apg_settings))
    env = make_env(cfg)
    from quadjax.training.policy import brax_networks

    nets = brax_networks(env.observation_size, env.action_size, cfg.network.model_dump())
    return env, apg._Functions(env, nets, cfg.apg, apg._plan(cfg.apg))


def _as64(tree):
    def cast(x):
        x = jnp.asarray(x)
        return x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree_util.tree_map(cast, tree)


@pytest.mark.slow  # (16 s; BPTT's window gradient is checked fast in test_bptt.py)
def test_window_gradient_matches_finite_differences(tiny_config, x64):
    # d loss / d policy along a random direction, float64, no episode ends in the window.
    env, fns = _functions(tiny_config, num_envs=2, horizon=4, critic_minibatches=2)
    st = _as64(fns.init(jax.random.PRNGKey(3)))
    fresh = _as64(fns.reset_all(jax.random.PRNGKey(4)))
    key = jax.random.PRNGKey(5)

    @jax.jit
    def loss(policy):
        return fns.rollout(policy, st, key, fresh)[0]

    def loss_and_window(policy):
        loss, (window, _, _) = fns.rollout(policy, st, key, fresh)
        return loss, window

    leaves, tree = jax.tree_util.tree_flatten(st.policy)
    keys = jax.random.split(jax.random.PRNGKey(6), len(leaves))
    pairs = zip(keys, leaves, strict=True)
    d = tree.unflatten([jax.random.normal(k, x.shape, x.dtype) for k, x in pairs])
    (_, window), g = jax.jit(jax.value_and_grad(loss_and_window, has_aux=True))(st.policy)
    pairs = zip(jax.tree.leaves(g), jax.tree.leaves(d), strict=True)
    analytic = sum(jnp.vdot(a, b) for a, b in pairs)
    eps = 1e-6

    def shifted(s):
        return loss(jax.tree_util.tree_map(lambda p, v: p + s * v, st.policy, d))

    assert not bool(window.done.any())  # the comparison is for a smooth window
    numeric = (shifted(eps) - shifted(-eps)) / (2 * eps)
    assert abs(float(analytic)) > 1e-6
    np.testing.assert_allclose(float(analytic), float(numeric), rtol=1e-5)


@pytest.mark.slow  # (20 s; the finite-difference test above is the fast gradient check)
def test_a_crash_cuts_the_gradient_and_healthy_drones_keep_it(tiny_config):
    # Drone 0 starts beyond the termination distance: its window ends at once (reward
    # -crash_penalty, no bootstrap), so its start state gets no gradient; the others do.
    env, fns = _functions(tiny_config, num_envs=3, horizon=4, critic_minibatches=2)
    st = fns.init(jax.random.PRNGKey(0))
    x = st.env.x.at[0, 0].set(env.config.max_pos_error + 0.3)
    fresh = fns.reset_all(jax.random.PRNGKey(1))

    key = jax.random.PRNGKey(2)

    def loss(x):
        return fns.rollout(st.policy, st._replace(env=st.env._replace(x=x)), key, fresh)

    (_, (window, _, _)), g = jax.jit(jax.value_and_grad(loss, has_aux=True))(x)
    assert bool(window.done[0, 0]) and not bool(window.done[:, 1:].any())
    assert np.all(np.isfinite(np.asarray(g)))
    assert float(jnp.abs(g[0]).max()) == 0.0
    assert float(jnp.abs(g[1:]).max()) > 0.0


def test_td_lambda_targets_by_hand(tiny_config):
    _, fns = _functions(tiny_config, num_envs=1, horizon=3, critic_minibatches=1)
    gamma, lam = fns.a.discounting, fns.a.gae_lambda
    r = jnp.array([[1.0], [2.0], [3.0]])
    v = jnp.array([[10.0], [20.0], [30.0]])  # values after each step
    done = jnp.array([[False], [True], [False]])
    w = apg._Window(obs=jnp.zeros((3, 1, 2)), reward=r, done=done, next_value=v)
    t = np.asarray(fns.td_lambda(w))[:, 0]
    t2 = 3 + gamma * 30
    t1 = 2 + gamma * 20  # the episode ended: no lambda-return across it
    t0 = 1 + gamma * ((1 - lam) * 10 + lam * t1)
    np.testing.assert_allclose(t, [t0, t1, t2], rtol=1e-6)


def test_no_stop_gradient_in_the_physics():
    # The env's gradients are the simulator's: nothing in the physics or the tasks cuts them.
    from pathlib import Path

    import quadjax

    root = Path(quadjax.__file__).parent
    files = [root / f for f in ("dynamics.py", "integrators.py", "sim.py", "rotations.py")]
    files += sorted((root / "envs").glob("*.py"))
    assert [f.name for f in files if "stop_gradient" in f.read_text()] == []


@pytest.mark.parametrize("schedule", ["constant", "linear", "cosine"])
def test_both_methods_share_the_learning_rate_schedule(tiny_config, schedule):
    # SHAC and BPTT read apg.lr_schedule through one function: 1e-2 at the start, and at
    # the end 0 (decaying) or 1e-2 (constant).
    cfg = check_config(tiny_config("apg", lr_schedule=schedule, learning_rate=1e-2))
    rate = apg.learning_rate(cfg.apg, 1e-2, 100)
    at = (lambda n: float(rate(n))) if callable(rate) else (lambda n: float(rate))
    assert at(0) == pytest.approx(1e-2)
    assert at(100) == pytest.approx(1e-2 if schedule == "constant" else 0.0, abs=1e-9)
    assert (at(50) < 1e-2) == (schedule != "constant")


def test_a_diverged_chunk_stops_the_run_naming_the_signal(tmp_path, tiny_config, monkeypatch):
    import quadjax.training.apg as apg_module
    from quadjax.training.run import DivergedError

    def nan_chunk(fn, state, *inputs, donate=True):
        return lambda s, *a: (s, {"training/loss": np.nan, "training/grad_norm": 1.0})

    monkeypatch.setattr(apg_module, "compile_training", nan_chunk)
    with pytest.raises(DivergedError, match="non-finite training/loss; no checkpoint was"):
        train_apg(tiny_config("apg"), tmp_path / "run", show_progress=False)
    assert not list((tmp_path / "run").glob("checkpoints/0*"))


GRADIENT_CASES = {  # vehicle, plant options, the parts of the notes they exercise
    "lagged loop": (
        "crazyflie_x_lag",
        {
            "action_mode": "attitude",
            "actuator": {"latency": [0.015, 0.015], "action_history": 3, "motor_noise": 2.0},
            "disturbance": {"rate": 50.0, "force": [0.01, 0.02]},
            "sensors": {"mocap": {"latency": [0.02, 0.02]}},
        },
        {"onboard loops", "latency", "action history", "motor noise", "motor lag", "pushes"},
    ),
    "battery in wind": (
        "crazyflie_x_aero",
        {
            "powertrain": {"battery": {"charge": [0.6, 0.6]}},
            "wind": {"speed": [2.0, 2.0], "turbulence": 0.3},
        },
        {"powertrain", "battery", "wind"},
    ),
}


def _plant(name, options):
    from quadjax.params import load_params
    from quadjax.plant.config import PlantConfig

    return load_params(name), PlantConfig(**options)


def _three_periods(p, config):
    """Everything after 3 control periods from a tilted hover, weighted into one number."""
    from quadjax.dynamics import hover_state
    from quadjax.plant.state import new_plant
    from quadjax.plant.step import step

    x = hover_state(p).at[3:7].set(jnp.array([0.995, 0.0998, 0.0, 0.0]))
    plant = new_plant(jax.random.PRNGKey(0), x, p, None, config)

    def fly(a):
        def period(carry, inputs):
            out = step(inputs[0], carry[0], carry[1], a, p, config, inputs[1])
            return (out.plant, out.x), None

        keys = jax.random.split(jax.random.PRNGKey(1), 3)
        carry, _ = jax.lax.scan(period, (plant, x), (keys, jnp.arange(3)))
        leaves = [v for v in jax.tree.leaves(carry) if jnp.issubdtype(v.dtype, jnp.floating)]
        flat = jnp.concatenate([v.ravel() for v in leaves])
        return jnp.vdot(jnp.sin(jnp.arange(flat.size) + 1.0), flat)

    return fly


@pytest.mark.parametrize(
    "case", ["lagged loop", pytest.param("battery in wind", marks=pytest.mark.slow)]
)
def test_each_part_the_notes_call_exact_matches_finite_differences(case, x64):
    # gradient_notes' claims, measured: d(everything after 3 periods, the sensors' and
    # actuators' states included) / d(action) along a direction, float64, against central
    # differences; the parts exercised are named in the notes.
    name, options, parts = GRADIENT_CASES[case]
    p, config = _plant(name, options)
    assert parts <= set(apg.gradient_notes(config, p))
    fly = _three_periods(p, config)
    a = jnp.array([0.1, -0.05, 0.08, 0.02])
    d = jnp.array([0.3, -0.7, 0.5, 0.4])
    eps = 1e-6

    @jax.jit
    def both(a):
        plus, minus = jax.vmap(fly)(jnp.stack([a + eps * d, a - eps * d]))
        return jnp.vdot(jax.grad(fly)(a), d), (plus - minus) / (2 * eps)

    analytic, numeric = (float(v) for v in both(a))
    assert abs(analytic) > 1e-6
    np.testing.assert_allclose(analytic, numeric, rtol=1e-5)


@pytest.mark.slow
def test_the_battery_limited_rotors_carry_no_gradient_as_the_notes_say(x64):
    # Near full throttle on a 10 % battery the loaded voltage limits the rotors, and the
    # notes say the collective's gradient stops there; on a full battery it does not.
    from quadjax.dynamics import hover_state
    from quadjax.plant.state import new_plant
    from quadjax.plant.step import step

    def climb_on(charge):
        p, config = _plant("crazyflie_x", {"powertrain": {"battery": {"charge": [charge] * 2}}})
        x = hover_state(p)
        plant = new_plant(jax.random.PRNGKey(0), x, p, None, config)
        return lambda a: step(None, plant, x, a, p, config, 0).x[9]  # body-z velocity, 10 ms

    weak_climb, full_climb = climb_on(0.1), climb_on(1.0)

    @jax.jit
    def figures(a):
        return weak_climb(a), full_climb(a), jax.grad(weak_climb)(a), jax.grad(full_climb)(a)

    weak, full, g_weak, g_full = figures(jnp.array([0.95, 0.0, 0.0, 0.0]))
    assert float(weak) < float(full)  # the weak battery limits the climb
    assert float(g_weak[0]) == 0.0 and float(g_full[0]) > 1e-3
    p, config = _plant("crazyflie_x", {"powertrain": {"battery": {}}})
    assert "battery" in apg.gradient_notes(config, p)


def test_a_run_writes_what_its_gradient_passes(apg_run):
    run, summary = apg_run
    notes = json.loads((run / "train_summary.json").read_text())["gradient"]
    assert notes == summary["gradient"]
    assert {"dynamics", "limits", "crashes"} <= set(notes)
