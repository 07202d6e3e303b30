import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from quadjax.training import bptt, load_policy  # noqa: E402
from quadjax.training.apg import train_apg  # noqa: E402
from quadjax.training.config import BPTTCost, check_config, make_env  # noqa: E402
from quadjax.training.policy import brax_networks  # noqa: E402


def _bptt_config(tiny_config, **settings):
    base = dict(method="bptt", num_timesteps=64, num_envs=4, horizon=8, num_checkpoints=2)
    return tiny_config("apg", **{**base, **settings})


@pytest.fixture(scope="module")
def bptt_run(tmp_path_factory, tiny_config):
    run = tmp_path_factory.mktemp("bptt") / "run"
    summary = train_apg(_bptt_config(tiny_config), run, show_progress=False)
    return run, summary


def _functions(tiny_config, **settings):
    cfg = check_config(_bptt_config(tiny_config, **settings))
    env = make_env(cfg)
    nets = brax_networks(env.observation_size, env.action_size, cfg.network.model_dump())
    return env, bptt.BPTTFunctions(env, nets, cfg.apg, updates=4, updates_per_chunk=2)


def test_run_trains_checkpoints_and_flies_its_deterministic_action(bptt_run):
    run, summary = bptt_run
    assert summary["trainer"] == "apg" and summary["steps"] == 64
    ckpts = sorted((run / "checkpoints").iterdir())
    assert [int(c.name) for c in ckpts] == [32, 64]
    last = json.loads((run / "progress.jsonl").read_text().splitlines()[-1])
    for key in ("training/loss", "training/grad_norm", "training/left_box_rate"):
        assert np.isfinite(last[key])
    policy = load_policy(run, trainer="apg", task="hover")
    env = policy.make_env()
    obs, _ = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 5))
    # The loaded policy flies exactly what BPTT trained: tanh of the network's mean.
    from quadjax.training.policy import brax_from_bytes

    meta = json.loads((ckpts[-1] / "meta.json").read_text())
    norm, pol, _ = brax_from_bytes(meta, (ckpts[-1] / "policy.msgpack").read_bytes())
    nets = brax_networks(env.observation_size, env.action_size, meta["network"])
    fns = bptt.BPTTFunctions(env, nets, check_config(meta["config"]).apg, 1, 1)
    np.testing.assert_allclose(policy(obs), fns.act(norm, pol, obs), atol=1e-6)


def test_step_cost_is_least_at_the_reference_and_counts_each_term():
    import quadjax as qj

    p = qj.load_params("crazyflie_x")
    x = qj.hover_state(p)
    z3, z4 = jnp.zeros(3), jnp.zeros(4)
    w = BPTTCost()
    at_ref = bptt.step_cost(x, z4, z4, z3, z3, w)
    np.testing.assert_allclose(at_ref, w.pos_l1 * bptt.L1_EPS, rtol=1e-6)  # the smoothing only
    off = bptt.step_cost(x.at[0].set(0.1), z4, z4, z3, z3, w)
    np.testing.assert_allclose(off, 0.01 + np.sqrt(0.01 + bptt.L1_EPS**2), rtol=1e-5)
    tilted = x.at[3:7].set(qj.rotations.quat_from_axis_angle(jnp.array([1.0, 0, 0]), jnp.pi / 2))
    np.testing.assert_allclose(
        bptt.step_cost(tilted, z4, z4, z3, z3, w) - at_ref, w.tilt, rtol=1e-5
    )
    a = jnp.array([0.5, 0, 0, 0])
    np.testing.assert_allclose(
        bptt.step_cost(x, a, z4, z3, z3, w) - at_ref, 0.25 * (w.action + w.action_rate), rtol=1e-5
    )


def test_window_gradient_matches_finite_differences(tiny_config, x64):
    # d loss / d policy along a random direction, float64, through dynamics and observations.
    env, fns = _functions(tiny_config, horizon=5)
    st = jax.tree_util.tree_map(
        lambda v: v.astype(jnp.float64) if jnp.issubdtype(v.dtype, jnp.floating) else v,
        fns.start(jax.random.PRNGKey(3)),
    )
    key = jax.random.PRNGKey(5)

    @jax.jit
    def loss(policy):
        return fns.window_loss(policy, st, key)[0]

    leaves, tree = jax.tree_util.tree_flatten(st.policy)
    keys = jax.random.split(jax.random.PRNGKey(6), len(leaves))
    pairs = zip(keys, leaves, strict=True)
    d = tree.unflatten([jax.random.normal(k, x.shape, x.dtype) for k, x in pairs])
    g = jax.jit(jax.grad(loss))(st.policy)
    pairs = zip(jax.tree.leaves(g), jax.tree.leaves(d), strict=True)
    analytic = sum(jnp.vdot(a, b) for a, b in pairs)
    eps = 1e-6

    def shifted(s):
        return loss(jax.tree_util.tree_map(lambda p, v: p + s * v, st.policy, d))

    numeric = (shifted(eps) - shifted(-eps)) / (2 * eps)
    assert abs(float(analytic)) > 1e-8
    np.testing.assert_allclose(float(analytic), float(numeric), rtol=1e-5)


def test_a_drone_far_out_is_frozen_without_poisoning_the_gradient(tiny_config):
    # Drone 0 starts spinning out (its next states would blow up): it is frozen, pays a
    # finite cost and passes no gradient; the healthy drones keep theirs.
    env, fns = _functions(tiny_config, horizon=3)
    st = fns.start(jax.random.PRNGKey(0))
    x = st.env.x.at[0, 10:13].set(2 * bptt.FAR_OUT_RATE)
    st = st._replace(env=st.env._replace(x=x))
    key = jax.random.PRNGKey(2)

    def loss_of(x0, policy):
        return fns.window_loss(policy, st._replace(env=st.env._replace(x=x0)), key)

    grad = jax.value_and_grad(loss_of, argnums=(0, 1), has_aux=True)
    (loss, (_, _, last)), (g, g_policy) = jax.jit(grad)(x, st.policy)
    assert np.isfinite(float(loss)) and np.all(np.isfinite(np.asarray(g)))
    assert float(jnp.abs(g[0]).max()) == 0.0 and float(jnp.abs(g[1:]).max()) > 0.0
    np.testing.assert_array_equal(last.x[0], x[0])  # frozen where it was
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(g_policy))


def test_redraws_replace_drones_that_left_the_box_or_aged(tiny_config):
    env, fns = _functions(tiny_config, horizon=2, redraw_steps=3)
    st = fns.start(jax.random.PRNGKey(0))
    x = st.env.x.at[1, 0].set(env.config.max_pos_error + 0.5)  # left the box
    st = st._replace(env=st.env._replace(x=x, t=st.env.t.at[2].set(5)))  # drone 2 aged
    (fresh,) = fns.chunk_inputs(st)
    first = jax.tree_util.tree_map(lambda v: v[0], fresh)
    new, metrics = jax.jit(fns.update)(st, first)
    np.testing.assert_array_equal(new.env.x[1], first[1].x[1])
    np.testing.assert_array_equal(new.env.x[2], first[1].x[2])
    assert int(new.env.t[0]) == 2 and int(new.env.t[3]) == 2  # the others flew on
    assert float(metrics["training/left_box_rate"]) == pytest.approx(0.25)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"redraw_steps": 0}, "apg.redraw_steps"),
        ({"train_substeps": 0}, "apg.train_substeps"),
        ({"cost": {"pos": -1.0}}, "apg.cost.pos"),
        ({"cost": {"speed": 1.0}}, "apg.cost.speed: unknown key"),
    ],
)
def test_bad_bptt_settings_are_named(tiny_config, change, match):
    with pytest.raises(ValueError, match=match):
        check_config(_bptt_config(tiny_config, **change))


def test_random_phase_starts_on_the_reference_at_a_random_step(tiny_config):
    cfg = _bptt_config(tiny_config, random_phase=True, redraw_steps=200)
    cfg["task"] = "track"
    cfg["env"]["options"] = {"episode_seconds": 0.2, "pos_range": 0.0, "vel_range": 0.0}
    cfg = check_config(cfg)
    env = make_env(cfg)
    nets = brax_networks(env.observation_size, env.action_size, cfg.network.model_dump())
    fns = bptt.BPTTFunctions(env, nets, cfg.apg, updates=1, updates_per_chunk=1)
    obs, s = jax.jit(jax.vmap(fns.fresh_start))(jax.random.split(jax.random.PRNGKey(0), 16))
    t = np.asarray(s.t)
    assert t.min() >= 0 and t.max() < 200 and len(set(t.tolist())) > 8
    pos_r, vel_r, _ = jax.vmap(env.reference)(s, s.t)
    np.testing.assert_allclose(s.x[:, 0:3], pos_r, atol=1e-5)  # on the reference there
    from quadjax.rotations import quat_to_rotmat

    v_world = jnp.einsum("nij,nj->ni", jax.vmap(quat_to_rotmat)(s.x[:, 3:7]), s.x[:, 7:10])
    np.testing.assert_allclose(v_world, vel_r, atol=1e-5)  # moving with it
    seen = jax.vmap(lambda q: env.task.observation(q, env.config))(s)
    np.testing.assert_allclose(obs, seen, atol=1e-6)
    np.testing.assert_allclose(obs[:, 0:3], 0.0, atol=1e-5)  # no position error


def test_a_run_records_its_vehicle_and_evaluation_flies_that_one(bptt_run, tmp_path, monkeypatch):
    import quadjax as qj
    from quadjax.resources import dump_yaml, load_yaml, read_config_text

    run, _ = bptt_run
    policy = load_policy(run)
    physics = policy.meta["physics"]
    assert physics["preset"] == "crazyflie_x" and len(physics["sha256"]) == 64
    assert physics["vehicle"]["mass"] == pytest.approx(float(qj.load_params("crazyflie_x").mass))
    # A preset of the same name with twice the mass, found first through QUADJAX_CONFIG_DIR.
    data = load_yaml(read_config_text("params", "crazyflie_x")[0])
    data["mass"] = 2 * data["mass"]
    (tmp_path / "params").mkdir()
    (tmp_path / "params" / "crazyflie_x.yaml").write_text(dump_yaml(data))
    monkeypatch.setenv("QUADJAX_CONFIG_DIR", str(tmp_path))
    assert float(qj.load_params("crazyflie_x").mass) == pytest.approx(
        2 * physics["vehicle"]["mass"]
    )
    with pytest.warns(UserWarning, match="now differs from the vehicle this run trained on"):
        env = policy.make_env()
    assert float(env.params.mass) == pytest.approx(physics["vehicle"]["mass"])
    assert float(policy.make_env(params="crazyflie_x").params.mass) == pytest.approx(
        2 * physics["vehicle"]["mass"]
    )
