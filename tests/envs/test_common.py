"""The shared action mappings: per-rotor thrust and the thrust + torque mixer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.envs import QuadEnv, command_to_omega, hover, omega_to_command
from quadjax.plant.mixer import omega_to_thrust_torque, thrust_torque_basis, thrust_torque_to_omega
from quadjax.training.evaluation import baseline_action, evaluate

P = qj.load_params("crazyflie_x")


def _wrench(w, params):
    """(thrust, tau_x, tau_y, tau_z) of rotor speeds, thrust in units of m g."""
    wr = np.asarray(qj.allocation_matrix(params) @ (w**2))
    return wr / np.array([float(params.mass * params.gravity), 1.0, 1.0, 1.0])


@pytest.mark.parametrize("name", ["crazyflie_x", "crazyflie_plus", "firefly_hex"])
def test_basis_columns_give_pure_collective_and_pure_torques(name):
    p = qj.load_params(name)
    G = np.asarray(thrust_torque_basis(p))
    assert G.shape == (p.num_rotors, 4)
    np.testing.assert_allclose(G[:, 0], 1.0)
    np.testing.assert_allclose(np.abs(G[:, 1:]).max(0), 1.0, rtol=1e-6)
    hover2 = np.asarray(qj.hover_omega(p)) ** 2
    for k in range(1, 4):  # a small pattern changes torque k only, not the thrust
        w = np.sqrt(hover2 * (1.0 + 0.1 * G[:, k]))
        wr = _wrench(w, p)
        others = [j for j in range(1, 4) if j != k]
        assert wr[0] == pytest.approx(1.0, rel=1e-5)
        # the other torques vanish to float32 rounding of the rotor forces (the hex's
        # 1e-5 of its torque is about one rounding step: 2.7e-7 N m in make test-newest)
        assert wr[k] > 0 and np.all(np.abs(wr[others]) < 1e-4 * abs(wr[k]))
    if name == "crazyflie_x":
        np.testing.assert_allclose(np.abs(G), 1.0, rtol=1e-6)


def test_unsaturated_actions_are_linear_in_thrust_and_torque_and_invert():
    np.testing.assert_allclose(thrust_torque_to_omega(jnp.zeros(4), P), qj.hover_omega(P))
    unit = {k: _wrench(thrust_torque_to_omega(jnp.eye(4)[k] * 0.1, P), P) for k in range(4)}
    a = jnp.array([0.2, -0.15, 0.1, 0.3])
    wr = _wrench(thrust_torque_to_omega(a, P), P)
    assert wr[0] == pytest.approx(1.2, rel=1e-5)  # (1 + a_T) m g
    for k in range(1, 4):
        np.testing.assert_allclose(wr[k], unit[k][k] * float(a[k]) / 0.1, rtol=1e-4)
    np.testing.assert_allclose(
        omega_to_thrust_torque(thrust_torque_to_omega(a, P), P), a, atol=1e-5
    )
    # Non-finite entries count as 0; everything stays inside the motor limits.
    w = thrust_torque_to_omega(jnp.array([jnp.nan, 1.0, -1.0, jnp.inf]), P)
    assert np.all(np.isfinite(w)) and np.all(w <= P.omega_max + 1e-3) and np.all(w >= 0)


def test_saturated_mixer_keeps_roll_pitch_and_gives_up_yaw_then_thrust():
    roll = _wrench(thrust_torque_to_omega(jnp.array([0.0, 0.4, 0.0, 0.0]), P), P)
    # Full collective + roll: the roll torque is kept, the thrust is what gives.
    both = _wrench(thrust_torque_to_omega(jnp.array([1.0, 0.4, 0.0, 0.0]), P), P)
    np.testing.assert_allclose(both[1], roll[1], rtol=1e-4)
    hi = float(jnp.min(P.omega_max / qj.hover_omega(P)) ** 2)  # top rotor thrust / hover
    assert both[0] == pytest.approx(hi - 0.4, rel=1e-4)  # the collective shifted down
    # Yaw on top of a big roll command: roll stays, yaw is scaled down (not to zero here).
    yaw_alone = _wrench(thrust_torque_to_omega(jnp.array([0.0, 0.0, 0.0, 0.9]), P), P)
    mixed = _wrench(thrust_torque_to_omega(jnp.array([0.0, 0.8, 0.0, 0.9]), P), P)
    full_roll = _wrench(thrust_torque_to_omega(jnp.array([0.0, 0.8, 0.0, 0.0]), P), P)
    np.testing.assert_allclose(mixed[1], full_roll[1], rtol=1e-4)
    assert 0 < mixed[3] < 0.5 * yaw_alone[3]
    # The per-rotor mapping, by contrast, clips each rotor and loses the torque.
    G = thrust_torque_basis(P)
    w = hover.action_to_omega(1.0 + 0.4 * G[:, 1], P)  # full thrust + the roll pattern
    assert 0 < _wrench(w, P)[1] < 0.5 * both[1]
    # Roll/pitch larger than the rotors' range: scaled down, direction and sign kept.
    big = _wrench(thrust_torque_to_omega(jnp.array([0.0, 1.0, 1.0, 0.0]), P), P)
    assert big[1] > roll[1] and big[2] > 0 and big[1] == pytest.approx(big[2], rel=1e-4)


def test_thrust_torque_env_sizes_errors_and_baseline_flight():
    env = QuadEnv("hover", action_mode="thrust_torque", accel_obs=True)
    assert env.action_size == 4 and env.observation_size == 18 + 4 + 3
    hexa = QuadEnv("track", params="firefly_hex", action_mode="thrust_torque")
    obs, s = hexa.reset(jax.random.PRNGKey(0))
    assert hexa.action_size == 4 and obs.shape == (hexa.observation_size,) == (18 + 4 + 9,)
    obs, s, r, *_ = hexa.step(jax.random.PRNGKey(1), s, jnp.zeros(4))
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        hexa.step(jax.random.PRNGKey(1), s, jnp.zeros(6))
    with pytest.raises(ValueError, match="action_mode"):
        QuadEnv("hover", action_mode="rates")
    # The dispatchers pick the mapping of the config; the classical controller flies
    # the thrust + torque env through the inverse mixer as well as the per-rotor one.
    w = qj.hover_omega(P) * jnp.array([1.05, 0.95, 1.02, 0.98])
    a = omega_to_command(w, P, env.config.plant)
    assert a.shape == (4,)
    np.testing.assert_allclose(command_to_omega(a, P, env.config.plant), w, rtol=1e-5)
    out = evaluate(env, jax.jit(baseline_action(env)), episodes=48, seed=3)
    assert out["success"].mean() >= 0.9


@pytest.mark.parametrize(
    "mode, action",
    [
        ("thrust_torque", [0.0, 1.0, 1.0, 0.0]),  # roll + pitch: two rotors at zero thrust
        ("thrust_torque", [-1.0, 0.0, 0.0, 0.0]),  # all rotors off
        ("rotors", [-1.0, 0.3, 0.0, -1.0]),  # rotors at zero thrust
    ],
)
def test_rotor_speed_gradient_is_finite_where_rotors_are_off(mode, action):
    # sqrt(max(x, 0)) has an inf x 0 = NaN gradient at a stopped rotor; the mappings must
    # not, or one saturated drone poisons a policy gradient through the simulator.
    from quadjax.plant.actions import action_to_omega

    fn = thrust_torque_to_omega if mode == "thrust_torque" else action_to_omega
    a = jnp.array(action)
    w = fn(a, P)
    assert float(w.min()) == pytest.approx(float(P.omega_min.max()), abs=1e-3)  # some off
    jac = jax.jacobian(lambda a: fn(a, P))(a)
    assert np.all(np.isfinite(np.asarray(jac)))
    on = np.asarray(w) > float(P.omega_min.max()) + 1e-3
    # the rotors still turning depend on the action (all off: nothing does)
    assert np.all(np.abs(np.asarray(jac))[on].sum(axis=1) > 0)


@pytest.mark.parametrize(
    "task, options",
    [
        ("hover", {}),
        ("hover", {"integral_obs": True, "accel_obs": True}),
        ("track", {"lookahead": [10, 20]}),
        ("reach", {}),
    ],
)
def test_obs_layout_names_every_entry_of_the_observation(task, options):
    from quadjax.dynamics import POS, world_velocity

    env = QuadEnv(task, **options)
    lay = env.obs_layout
    covered = sorted((s.start, s.stop) for s in lay.values())
    assert covered[0][0] == 0 and covered[-1][1] == env.observation_size
    assert all(a[1] == b[0] for a, b in zip(covered, covered[1:], strict=False))
    _, s = env.reset(jax.random.PRNGKey(2))
    a = jnp.full(env.action_size, 0.2)
    out = env.step(jax.random.PRNGKey(3), s, a)
    obs, x = out.obs, out.state.x
    pos_r, vel_r, _ = env.reference(out.state, out.state.t)
    np.testing.assert_allclose(obs[lay["pos_error"]], x[POS] - pos_r, atol=1e-6)
    vel = lay["vel_error"] if task == "track" else lay["vel"]
    np.testing.assert_allclose(obs[vel], world_velocity(x) - vel_r, atol=1e-5)
    np.testing.assert_allclose(obs[lay["last_action"]], a, atol=1e-6)
    if "accel" in lay:
        assert "err_int" in lay and lay["err_int"].stop == lay["accel"].start
