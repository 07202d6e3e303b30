import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.rotations import quat_from_euler, quat_to_rotmat


def rest_state(q=(1.0, 0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)):
    return jnp.concatenate([jnp.zeros(3), jnp.asarray(q), jnp.asarray(v), jnp.asarray(w)])


@pytest.mark.parametrize("name", ["crazyflie_x", "crazyflie_plus", "quad450_x", "firefly_hex"])
def test_hover_is_an_equilibrium(x64, name):
    p = qj.load_params(name)
    xdot = qj.dynamics(qj.hover_state(p), qj.hover_omega(p), p)
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    np.testing.assert_allclose(
        qj.hover_omega(p), np.sqrt(p.mass * p.gravity / (p.num_rotors * p.k_thrust)), rtol=1e-9
    )


def test_hover_equilibrium_float32():
    p = qj.load_params("crazyflie_x")
    xdot = qj.dynamics(qj.hover_state(p), qj.hover_omega(p), p)
    # float32 rounding of the hover speed only: far below any physical acceleration.
    assert np.max(np.abs(xdot[7:10])) < 1e-4 and np.max(np.abs(xdot[10:13])) < 1e-3


def test_free_fall_any_attitude(x64, make_params):
    p = make_params()
    for rpy in [(0, 0, 0), (0.5, -0.3, 1.0), (np.pi, 0, 0)]:
        q = quat_from_euler(*rpy)
        xdot = qj.dynamics(rest_state(q), jnp.zeros(4), p)
        world_acc = quat_to_rotmat(q) @ xdot[7:10]
        np.testing.assert_allclose(world_acc, [0, 0, -9.81], atol=1e-12)
        np.testing.assert_allclose(xdot[10:13], 0.0, atol=1e-12)


def test_free_fall_trajectory_is_exact_parabola(x64, make_params):
    p = make_params()
    traj = qj.rollout(rest_state(), jnp.zeros((100, 4)), p, 0.01)
    t = 1.0
    np.testing.assert_allclose(traj[-1, 2], -0.5 * 9.81 * t**2, rtol=1e-12)
    np.testing.assert_allclose(traj[-1, 9], -9.81 * t, rtol=1e-12)


def _single_rotor(p, i, speed=800.0):
    u = jnp.zeros(p.num_rotors).at[i].set(speed)
    xdot = qj.dynamics(rest_state(), u, p)
    return xdot, p.k_thrust * speed**2


def test_thrust_and_moment_signs_plus_frame(x64, make_params):
    p = make_params("+", rotor_inertia=0.0)
    d, (Ixx, Iyy, _) = p.arm_length, p.inertia
    for i in range(4):
        xdot, F = _single_rotor(p, i)
        Fs = np.zeros(4)
        Fs[i] = F
        np.testing.assert_allclose(xdot[9], F / p.mass - 9.81, rtol=1e-12)  # thrust along +z
        np.testing.assert_allclose(xdot[10] * Ixx, d * (Fs[1] - Fs[3]), atol=1e-15)  # (1.25)
        np.testing.assert_allclose(xdot[11] * Iyy, d * (Fs[2] - Fs[0]), atol=1e-15)


def test_thrust_and_moment_signs_x_frame(x64, make_params):
    p = make_params("x", rotor_inertia=0.0)
    d, (Ixx, Iyy, _) = p.arm_length, p.inertia
    for i in range(4):
        xdot, F = _single_rotor(p, i)
        F1, F2, F3, F4 = np.eye(4)[i] * F
        np.testing.assert_allclose(
            xdot[10] * Ixx, d / np.sqrt(2) * (-F1 + F2 + F3 - F4), atol=1e-15
        )
        np.testing.assert_allclose(
            xdot[11] * Iyy, d / np.sqrt(2) * (-F1 - F2 + F3 + F4), atol=1e-15
        )


def test_rotor_on_positive_y_rolls_positive(x64, make_params):
    # Physical sanity independent of the formulas: lift on the +y arm rolls about +x.
    p = make_params("+", rotor_inertia=0.0)
    xdot, _ = _single_rotor(p, 1)
    assert xdot[10] > 0 and abs(xdot[11]) < 1e-12


@pytest.mark.parametrize("spin", [1.0, -1.0])
def test_yaw_reaction_opposes_rotor_spin(x64, spin, make_params):
    p = make_params({"angles_deg": [0, 120, 240], "spins": [spin, 1.0, -1.0]}, rotor_inertia=0.0)
    xdot, _ = _single_rotor(p, 0, 700.0)
    expected = -spin * p.k_drag * 700.0**2 / p.inertia[2]
    np.testing.assert_allclose(xdot[12], expected, rtol=1e-12)
    assert np.sign(xdot[12]) == -spin


def test_allocation_matrix_plus_matches_source_1_30(x64, make_params):
    p = make_params("+")
    kT, kd, d = p.k_thrust, p.k_drag, p.arm_length
    expected = np.array(
        [
            [kT, kT, kT, kT],
            [0, d * kT, 0, -d * kT],
            [-d * kT, 0, d * kT, 0],
            [-kd, kd, -kd, kd],
        ]
    )
    np.testing.assert_allclose(qj.allocation_matrix(p), expected, atol=1e-18)


def test_wrench_to_omega_inverts_the_mixer(x64, make_params):
    p = make_params("x")
    wrench = jnp.array([6.0, 0.05, -0.03, 0.01])
    w = qj.wrench_to_omega(wrench, p)
    np.testing.assert_allclose(qj.allocation_matrix(p) @ w**2, wrench, rtol=1e-9, atol=1e-12)
    # Infeasible demands are clipped to the motor limits, never NaN.
    w = qj.wrench_to_omega(jnp.array([1e6, 0, 0, 0]), p)
    np.testing.assert_allclose(w, p.omega_max)
    w = qj.wrench_to_omega(jnp.array([-5.0, 0, 0, 0]), p)
    np.testing.assert_allclose(w, p.omega_min)


def test_commands_saturate_at_motor_limits(x64, make_params):
    p = make_params()
    x = rest_state()
    np.testing.assert_allclose(
        qj.dynamics(x, jnp.full(4, 1e5), p), qj.dynamics(x, jnp.full(4, p.omega_max), p)
    )
    np.testing.assert_allclose(
        qj.dynamics(x, jnp.full(4, -300.0), p), qj.dynamics(x, jnp.zeros(4), p)
    )


def test_coriolis_and_euler_terms(x64, make_params):
    p = make_params(rotor_inertia=0.0)
    xdot = qj.dynamics(rest_state(v=(1.0, 0, 0), w=(0, 0, 2.0)), jnp.zeros(4), p)
    # dv = -w x v + g_body: w x v = (0, 2, 0)
    np.testing.assert_allclose(xdot[7:10], [0, -2.0, -9.81], atol=1e-12)
    w = jnp.array([1.0, 2.0, 3.0])
    xdot = qj.dynamics(rest_state(w=w), jnp.zeros(4), p)
    J = p.inertia
    np.testing.assert_allclose(xdot[10:13], -jnp.cross(w, J * w) / J, atol=1e-12)


def test_gyroscopic_term_matches_source_1_45(x64, make_params):
    p = make_params("+", k_thrust=1e-12, k_drag=0.0)  # negligible thrust torques
    om = jnp.array([900.0, 700.0, 800.0, 600.0])
    w = jnp.array([0.4, -0.7, 0.0])
    xdot = qj.dynamics(rest_state(w=w), om, p)
    IM = p.rotor_inertia
    (Ixx, Iyy, _), (w1, w2, w3, w4) = p.inertia, om
    base = -jnp.cross(w, p.inertia * w) / p.inertia
    # (1.45) rows 4-5: I_M wy (-w1 + w2 - w3 + w4) and I_M wx (w1 - w2 + w3 - w4)
    gyro_x = IM * w[1] * (-w1 + w2 - w3 + w4) / Ixx
    gyro_y = IM * w[0] * (w1 - w2 + w3 - w4) / Iyy
    thrust_tau = qj.allocation_matrix(p)[1:3] @ om**2 / jnp.array([Ixx, Iyy])
    np.testing.assert_allclose(
        xdot[10:12], base[:2] + jnp.array([gyro_x, gyro_y]) + thrust_tau, rtol=1e-10
    )


def test_linear_body_drag(x64, make_params):
    p = make_params(body_drag=(0.1, 0.2, 0.3))
    xdot = qj.dynamics(rest_state(v=(1.0, -1.0, 2.0)), qj.hover_omega(p), p)
    np.testing.assert_allclose(xdot[7:10], -np.array([0.1, -0.2, 0.6]) / p.mass, atol=1e-9)


def test_kinematics_world_velocity(x64, make_params):
    q = quat_from_euler(0.2, -0.1, 0.7)
    x = rest_state(q=q, v=(1.0, 2.0, 3.0))
    xdot = qj.dynamics(x, jnp.zeros(4), make_params())
    np.testing.assert_allclose(xdot[0:3], qj.world_velocity(x), atol=1e-12)
    np.testing.assert_allclose(xdot[0:3], quat_to_rotmat(q) @ jnp.array([1.0, 2, 3]), atol=1e-12)


def test_motor_dynamics_first_order_lag(x64, make_params):
    p = make_params(motor_dynamics=True, motor_tau=0.05)
    x = jnp.concatenate([rest_state(), jnp.full(4, 300.0)])
    xdot = qj.dynamics(x, jnp.full(4, 800.0), p)
    np.testing.assert_allclose(xdot[13:], (800.0 - 300.0) / 0.05)
    # Thrust comes from the rotor state, not the command.
    np.testing.assert_allclose(xdot[9], 4 * p.k_thrust * 300.0**2 / p.mass - 9.81, rtol=1e-12)
    traj = qj.rollout(x, jnp.full((200, 4), 800.0), p, 0.001)
    t = 0.2
    np.testing.assert_allclose(traj[-1, 13:], 800 - 500 * np.exp(-t / 0.05), rtol=1e-8)


def test_asymmetric_motor_lag_rises_and_falls_with_their_own_time_constants(x64, make_params):
    p = make_params(motor_dynamics=True, motor_tau=0.05, motor_tau_down=0.2)
    x = jnp.concatenate([rest_state(), jnp.array([300.0, 300.0, 900.0, 900.0])])
    cmd = jnp.full(4, 600.0)  # rotors 0, 1 spin up, 2, 3 spin down
    xdot = qj.dynamics(x, cmd, p)
    np.testing.assert_allclose(xdot[13:], [300 / 0.05, 300 / 0.05, -300 / 0.2, -300 / 0.2])
    t = 0.15
    traj = qj.rollout(x, jnp.tile(cmd, (150, 1)), p, 0.001)
    np.testing.assert_allclose(traj[-1, 13:15], 600 - 300 * np.exp(-t / 0.05), rtol=1e-8)
    np.testing.assert_allclose(traj[-1, 15:], 600 + 300 * np.exp(-t / 0.2), rtol=1e-8)
    # The default fall time constant is the rise one: the symmetric model, bit for bit.
    sym = make_params(motor_dynamics=True, motor_tau=0.05)
    same = make_params(motor_dynamics=True, motor_tau=0.05, motor_tau_down=0.05)
    a = qj.rollout(x, jnp.tile(cmd, (50, 1)), sym, 0.001)
    np.testing.assert_array_equal(a, qj.rollout(x, jnp.tile(cmd, (50, 1)), same, 0.001))
    with pytest.raises(ValueError, match="motor_tau_down"):
        make_params(motor_tau_down=0.0)


def test_motor_spin_up_reaction_conserves_yaw_momentum(x64, make_params):
    """With no aerodynamic torque, spinning one rotor up turns the body the other way."""
    p = make_params("+", motor_dynamics=True, k_drag=0.0, k_thrust=1e-12, rotor_inertia=1e-4)
    x = jnp.concatenate([rest_state(), jnp.zeros(4)])
    traj = qj.rollout(x, jnp.tile(jnp.array([1000.0, 0, 0, 0]), (300, 1)), p, 1e-3)
    Lz = p.inertia[2] * traj[:, 12] + p.rotor_inertia * traj[:, 13:] @ p.rotor_spins
    np.testing.assert_allclose(Lz, 0.0, atol=1e-12)
    assert traj[-1, 12] < -1.0  # body yaw rate opposite to the +z spinning rotor


def test_hover_state_with_motor_dynamics(x64, make_params):
    p = make_params(motor_dynamics=True)
    x = qj.hover_state(p, position=(1.0, 2.0, 3.0))
    assert x.shape == (17,)
    np.testing.assert_allclose(qj.dynamics(x, qj.hover_omega(p), p), 0.0, atol=1e-9)


def test_shape_errors_are_clear(make_params):
    p = make_params()
    with pytest.raises(ValueError, match=r"x: expected shape \(\.\.\., 13\)"):
        qj.dynamics(jnp.zeros(12), jnp.zeros(4), p)
    with pytest.raises(ValueError, match="u: expected shape.*4 rotors"):
        qj.dynamics(jnp.zeros(13), jnp.zeros(6), p)
    with pytest.raises(ValueError, match="do not broadcast"):
        qj.dynamics(jnp.zeros((3, 13)), jnp.zeros((2, 4)), p)
    with pytest.raises(ValueError, match="13 \\+ n"):
        qj.dynamics(jnp.zeros(13), jnp.zeros(4), make_params(motor_dynamics=True))
    with pytest.raises(ValueError, match="params: expected QuadParams"):
        qj.dynamics(jnp.zeros(13), jnp.zeros(4), {"mass": 1.0})


def test_broadcasting_over_batches_of_states_and_params(x64, make_params):
    ps = qj.stack_params([make_params(mass=m) for m in (0.4, 0.5, 0.6)])
    x = jnp.tile(rest_state(), (3, 1))
    u = jnp.full((3, 4), 500.0)
    out = qj.dynamics(x, u, ps)
    for i, m in enumerate((0.4, 0.5, 0.6)):
        np.testing.assert_allclose(
            out[i], qj.dynamics(x[i], u[i], make_params(mass=m)), rtol=1e-12, atol=1e-10
        )
    # params batched, one shared state
    np.testing.assert_allclose(qj.dynamics(rest_state(), u[0], ps), out, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("motor_dynamics", [False, True])
def test_specific_force_is_the_non_gravitational_acceleration(x64, motor_dynamics, make_params):
    """Accelerometer: dv/dt + w x v - R^T g, for a tumbling, dragged, off-hover state."""
    p = make_params(body_drag=(0.1, 0.2, 0.3), motor_dynamics=motor_dynamics)
    q = quat_from_euler(0.4, -0.7, 1.1)
    v, w = jnp.array([0.5, -1.0, 2.0]), jnp.array([1.0, -2.0, 0.5])
    u = jnp.array([700.0, 900.0, 800.0, 600.0])
    x = rest_state(q=q, v=v, w=w)
    if motor_dynamics:
        x = jnp.concatenate([x, u])  # rotor speeds in the state; the command differs
        cmd = jnp.zeros(4)
    else:
        cmd = u
    xdot = qj.dynamics(x, cmd, p)
    g_body = quat_to_rotmat(q).T @ jnp.array([0.0, 0.0, -9.81])
    expect = xdot[7:10] + jnp.cross(w, v) - g_body
    np.testing.assert_allclose(qj.specific_force(x, cmd, p), expect, atol=1e-10)
    # Thrust along body z: k_T sum w^2 / m (plus drag), independent of attitude.
    thrust = p.k_thrust * jnp.sum(u**2) / p.mass
    np.testing.assert_allclose(expect[2], thrust - 0.3 * 2.0 / p.mass, rtol=1e-12)


def test_specific_force_at_hover_and_in_free_fall(x64):
    p = qj.load_params("crazyflie_x")
    f = qj.specific_force(qj.hover_state(p), qj.hover_omega(p), p)
    np.testing.assert_allclose(f, [0.0, 0.0, 9.81], atol=1e-9)
    x = rest_state(q=quat_from_euler(2.0, 0.3, 0.0))
    np.testing.assert_allclose(qj.specific_force(x, jnp.zeros(4), p), 0.0, atol=1e-12)
    # Commands above the motor limit read as the limit (saturation).
    f_max = qj.specific_force(x, jnp.full(4, 1e6), p)[2]
    np.testing.assert_allclose(f_max, 4 * p.k_thrust * p.omega_max**2 / p.mass, rtol=1e-12)


def test_state_layout_slices_name_the_entries_the_dynamics_use():
    p = qj.load_params("crazyflie_x")
    x = qj.hover_state(p, position=(1.0, 2.0, 3.0))
    assert x.shape[-1] == qj.STATE_SIZE
    np.testing.assert_allclose(x[qj.POS], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(x[qj.QUAT], [1.0, 0.0, 0.0, 0.0])
    # Yawed 90 degrees, 1 m/s forward in the body frame: the drone moves along world +y.
    x = x.at[qj.QUAT].set(qj.quat_from_euler(0.0, 0.0, jnp.pi / 2))
    x = x.at[qj.VEL_BODY].set(jnp.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(qj.world_velocity(x), [0.0, 1.0, 0.0], atol=1e-6)
    x1 = qj.step(x, qj.hover_omega(p) * jnp.ones(4), p, 0.01)
    np.testing.assert_allclose(x1[qj.POS] - x[qj.POS], [0.0, 0.01, 0.0], atol=1e-5)
    x = x.at[qj.RATE].set(jnp.array([0.0, 0.0, 1.0]))  # yawing at 1 rad/s
    x1 = qj.step(x, qj.hover_omega(p) * jnp.ones(4), p, 0.01)
    yaw = qj.euler_from_quat(x1[qj.QUAT])[2] - qj.euler_from_quat(x[qj.QUAT])[2]
    np.testing.assert_allclose(yaw, 0.01, rtol=1e-3)
