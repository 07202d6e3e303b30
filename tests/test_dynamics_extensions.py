"""The model beyond the seed: aerodynamics, wind, products of inertia, ground effect and
an external wrench (``shared/model-spec.md``, "Extension"), checked against RotorPy 3.0,
finite differences and physics."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.dynamics import ground_effect_ratio, specific_force
from quadjax.rotations import quat_to_rotmat

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

AIRFRAMES = {
    # Crazyflie-sized and 450-class vehicles with every aerodynamic term on and products
    # of inertia (a few percent of the principal moments).
    "crazyflie": dict(
        mass=0.030,
        inertia=[
            [1.43e-5, 4.0e-7, -3.0e-7],
            [4.0e-7, 1.43e-5, 2.0e-7],
            [-3.0e-7, 2.0e-7, 2.89e-5],
        ],
        arm_length=0.043,
        k_thrust=2.3e-8,
        k_drag=7.8e-10,
        parasitic_drag=(2.0e-4, 3.0e-4, 5.0e-4),
        rotor_drag=(10.2506e-7, 7.553e-7),
        k_flap=2.0e-8,
        k_lift=1.0e-5,
        omega_max=2500.0,
        motor_tau=0.072,
    ),
    "quad450": dict(
        mass=1.2,
        inertia=[[0.012, -3.0e-4, 2.0e-4], [-3.0e-4, 0.013, 1.0e-4], [2.0e-4, 1.0e-4, 0.022]],
        arm_length=0.225,
        k_thrust=1.1e-5,
        k_drag=1.9e-7,
        parasitic_drag=(0.02, 0.025, 0.04),
        rotor_drag=(4.0e-4, 2.5e-4),
        k_flap=5.0e-6,
        k_lift=2.0e-3,
        omega_max=1100.0,
        motor_tau=0.03,
    ),
}


def _rotorpy_vehicle(params: qj.QuadParams):
    """RotorPy's Multirotor with the same vehicle (aero on, ground contact off)."""
    from rotorpy.vehicles.multirotor import Multirotor

    a = np.asarray(params.rotor_angles, dtype=np.float64)
    d = float(params.arm_length)
    J = np.asarray(params.inertia_matrix, dtype=np.float64)
    cd = np.asarray(params.parasitic_drag, dtype=np.float64)
    kd, kz = np.asarray(params.rotor_drag, dtype=np.float64)
    hubs = d * np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=-1)
    quad = {
        "mass": float(params.mass),
        "Ixx": J[0, 0], "Iyy": J[1, 1], "Izz": J[2, 2],
        "Ixy": J[0, 1], "Ixz": J[0, 2], "Iyz": J[1, 2],
        "num_rotors": a.size,
        "rotor_pos": {f"r{i + 1}": r for i, r in enumerate(hubs)},
        # RotorPy's yaw moment is +dir k_m w^2; quadjax's is -s_i k_drag w^2.
        "rotor_directions": -np.asarray(params.rotor_spins, dtype=np.float64),
        "c_Dx": cd[0], "c_Dy": cd[1], "c_Dz": cd[2],
        "k_eta": float(params.k_thrust), "k_m": float(params.k_drag),
        "k_d": kd, "k_z": kz, "k_h": float(params.k_lift), "k_flap": float(params.k_flap),
        "tau_m": float(params.motor_tau),
        "rotor_speed_min": float(params.omega_min), "rotor_speed_max": float(params.omega_max),
        "motor_noise_std": 0.0,
    }  # fmt: skip
    return Multirotor(quad, aero=True, enable_ground=False)


def _random_case(rng, params):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    v_body = rng.uniform(-4, 4, 3)
    w = rng.uniform(-6, 6, 3)
    w_max = float(params.omega_max)
    speeds = rng.uniform(0.2, 0.9, params.num_rotors) * w_max
    cmd = rng.uniform(0.0, 1.0, params.num_rotors) * w_max
    wind = rng.uniform(-5, 5, 3)
    x = np.concatenate([rng.uniform(-1, 1, 3), q, v_body, w, speeds])
    return x, cmd, wind


@pytest.mark.parametrize("airframe", sorted(AIRFRAMES))
@pytest.mark.parametrize("frame", ["+", "x"])
def test_derivative_matches_rotorpy_with_aero_and_wind(x64, airframe, frame):
    params = qj.QuadParams.create(**AIRFRAMES[airframe], frame=frame, motor_dynamics=True)
    assert params.model_terms == (True, True, True, False)
    vehicle = _rotorpy_vehicle(params)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        x, cmd, wind = _random_case(rng, params)
        ours = np.asarray(qj.dynamics(x, cmd, params, wind=wind))
        q = x[3:7]
        R = np.asarray(quat_to_rotmat(jnp.asarray(q)))
        v_body, w = x[7:10], x[10:13]
        s = np.concatenate([x[0:3], R @ v_body, q[[1, 2, 3, 0]], w, wind, x[13:]])
        theirs = vehicle._s_dot_fn(0.0, s, cmd)
        # quadjax's body-frame dv/dt is RotorPy's world-frame acceleration R^T a - w x v.
        pairs = [
            (ours[0:3], theirs[0:3]),
            (R @ (ours[7:10] + np.cross(w, v_body)), theirs[3:6]),
            (ours[[4, 5, 6, 3]], theirs[6:10]),
            (ours[10:13], theirs[10:13]),
            (ours[13:], theirs[16:]),
        ]
        for a, b in pairs:
            err = np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)
            worst = max(worst, err)
    assert worst <= 1e-9, worst


def test_rotorpy_crazyflie_preset_coefficients(x64):
    """The shipped aero preset carries RotorPy's Crazyflie rotor drag, and matches it."""
    from rotorpy.vehicles.crazyflie_params import quad_params as cf

    params = qj.load_params("crazyflie_x_aero")
    assert params.aero and not params.full_inertia
    np.testing.assert_allclose(params.rotor_drag, [cf["k_d"], cf["k_z"]], rtol=1e-12)
    np.testing.assert_allclose(params.k_thrust, cf["k_eta"], rtol=1e-12)
    nominal = qj.load_params("crazyflie_x")
    for f in ("mass", "inertia", "arm_length", "k_thrust", "k_drag", "motor_tau"):
        np.testing.assert_array_equal(getattr(params, f), getattr(nominal, f))


# ------------------------------------------------------------------ off by default


def test_everything_off_is_bit_identical(make_params):
    """Zero coefficients, no wind, no wrench: the same bits as the seed's equations."""
    p = make_params("x")
    keyed = jax.tree_util.tree_map(lambda a: a, p)  # a copy
    assert p.model_terms == (False, False, False, False)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, 13)).astype(np.float32)
    x[:, 3:7] /= np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
    u = rng.uniform(0, 1, (64, 4)).astype(np.float32) * float(p.omega_max)
    # explicit zero forcing is not "off" (it is computed); None is
    a = qj.dynamics(x, u, p)
    b = qj.dynamics(x, u, keyed, wind=None, ext_force=None, ext_torque=None)
    np.testing.assert_array_equal(a, b)
    # with aero on at zero coefficients the numbers agree to rounding, not bit for bit
    c = qj.dynamics(x, u, p.replace(aero=True))
    np.testing.assert_allclose(c, a, rtol=1e-5, atol=1e-5)


def test_zero_coefficients_give_the_plain_model_numbers(x64, make_params):
    """Terms on with zero coefficients (and zero wind / wrench) reduce to the seed's model."""
    p = make_params("x")
    on = p.replace(aero=True, full_inertia=True)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(16, 13))
    x[:, 3:7] /= np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
    u = rng.uniform(0, 1, (16, 4)) * float(p.omega_max)
    z = np.zeros((16, 3))
    np.testing.assert_allclose(
        qj.dynamics(x, u, on, wind=z, ext_force=z, ext_torque=z),
        qj.dynamics(x, u, p),
        rtol=1e-12,
        atol=1e-12,
    )


# ------------------------------------------------------------------ physical checks


def test_parasitic_and_rotor_drag_do_negative_work(x64):
    """The drag forces (parasitic, H-force) oppose the motion: their power is negative.

    Translational lift acts along the rotor axis and adds energy; it is left out here
    (k_lift 0), as are body rates (no moment work), so the aerodynamic force is drag only.
    """
    kw = {**AIRFRAMES["quad450"], "inertia": [0.012, 0.013, 0.022], "k_lift": 0.0}
    params = qj.QuadParams.create(**kw)
    plain = params.replace(aero=False)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.uniform(-5, 5, 3)
        x = np.concatenate([np.zeros(3), q, v, np.zeros(3)])
        u = rng.uniform(100, 1000, 4)
        dv = np.asarray(qj.dynamics(x, u, params)[7:10] - qj.dynamics(x, u, plain)[7:10])
        assert float(params.mass) * np.dot(v, dv) < 0


def test_steady_wind_tilts_the_hover_into_the_wind(x64):
    """A drone holding position in a steady wind leans into it at the balanced angle.

    Balance at hover with tilt theta about the axis across the wind: the rotor thrust's
    horizontal part cancels the drag of the air flowing past. Found here with Newton's
    method on (tilt, thrust); the horizontal force is then zero and the tilt tips the
    thrust upwind.
    """
    params = qj.QuadParams.create(
        mass=1.0, inertia=(0.01, 0.01, 0.02), arm_length=0.2, k_thrust=1e-5, k_drag=1e-7,
        parasitic_drag=(0.05, 0.05, 0.08), frame="x",
    )  # fmt: skip
    wind = np.array([3.0, 0.0, 0.0])  # blowing towards +x
    m, g = 1.0, 9.81
    c = 0.05  # c_Dx = c_Dz: drag -c |v_a| v_a with v_a = -R^T wind

    def forces(theta, thrust):
        # pitch by theta about +y tips body z towards +x: upwind is -x, so the lean into
        # the wind is theta < 0
        q = np.array([math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0])
        w_i = math.sqrt(thrust / (4 * 1e-5))
        x = np.concatenate([np.zeros(3), q, np.zeros(3), np.zeros(3)])
        xdot = np.asarray(qj.dynamics(x, np.full(4, w_i), params, wind=wind))
        R = np.asarray(quat_to_rotmat(jnp.asarray(q)))
        return R @ xdot[7:10]  # world acceleration (v = 0, so no w x v)

    theta, thrust = 0.0, m * g
    for _ in range(30):
        f = forces(theta, thrust)[[0, 2]]
        J = np.zeros((2, 2))
        for k, (dt, dT) in enumerate([(1e-6, 0.0), (0.0, 1e-6)]):
            J[:, k] = (forces(theta + dt, thrust + dT)[[0, 2]] - f) / 1e-6
        theta, thrust = np.array([theta, thrust]) - np.linalg.solve(J, f)
    # the force balance by hand: T sin(-theta) = c |w|^2 (drag of the wind at the body)
    # and T cos(theta) = m g: tan(-theta) = c |w|^2 / (m g)
    expected = -math.atan(c * 9.0 / (m * g))
    assert theta < 0
    assert theta == pytest.approx(expected, rel=1e-6)
    assert np.max(np.abs(forces(theta, thrust))) < 1e-9


def test_ground_effect_raises_thrust_near_the_ground_and_vanishes_far(x64, make_params):
    p = make_params("x")
    ge = p.replace(
        ground_effect=True, rotor_radius=jnp.asarray(0.1), ground_height=jnp.asarray(0.0)
    )
    u = qj.hover_omega(p)

    def az(height):
        x = qj.hover_state(p, (0.0, 0.0, height))
        return float(qj.dynamics(x, u, ge)[9]), float(qj.dynamics(x, u, p)[9])

    g = float(p.gravity)
    near, plain = az(0.1)  # one rotor radius up: ratio 1 / (1 - 1/16)
    assert plain == pytest.approx(0.0, abs=1e-12)
    assert near == pytest.approx(g * (1 / (1 - 1 / 16) - 1), rel=1e-9)
    assert az(0.02)[0] == pytest.approx(g * (4 / 3 - 1), rel=1e-9)  # the clip
    assert abs(az(10.0)[0]) < 1e-5 * g  # 100 radii: 6e-6 g
    heights = np.linspace(0.05, 2.0, 40)
    lifts = [az(h)[0] for h in heights]
    assert np.all(np.diff(lifts) <= 0)  # falls off monotonically with height
    assert float(ground_effect_ratio(jnp.inf, 0.1)) == 1.0


def test_ground_effect_counts_each_hub_height(x64, make_params):
    """A tilted drone near the ground: the lower rotor gains more, a moment results."""
    p = make_params("+").replace(
        ground_effect=True, rotor_radius=jnp.asarray(0.1), ground_height=jnp.asarray(0.0)
    )
    tilt = 0.2  # roll about +x: rotor 2 (+y) goes up, rotor 4 (-y) down
    q = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
    x = np.concatenate([[0.0, 0.0, 0.15], q, np.zeros(6)])
    xdot = qj.dynamics(x, qj.hover_omega(p), p)
    # rotor 4 (-y) nearer the ground pushes more: tau_x = d (F2 - F4) < 0
    assert float(xdot[10]) < 0


def test_external_force_and_torque_frames(x64, make_params):
    p = make_params("x")
    rng = np.random.default_rng(5)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x = np.concatenate([np.zeros(3), q, np.zeros(6)])
    u = np.zeros(4)
    f_world = np.array([0.3, -0.2, float(p.mass * p.gravity)])
    xdot = np.asarray(qj.dynamics(x, u, p, ext_force=f_world))
    R = np.asarray(quat_to_rotmat(jnp.asarray(q)))
    # world acceleration = f / m + gravity: the push cancels the weight's z part
    np.testing.assert_allclose(
        R @ xdot[7:10], f_world / float(p.mass) - [0, 0, float(p.gravity)], atol=1e-12
    )
    tau = np.array([1e-3, -2e-3, 5e-4])
    xdot = np.asarray(qj.dynamics(x, u, p, ext_torque=tau))
    np.testing.assert_allclose(xdot[10:13], tau / np.asarray(p.inertia), rtol=1e-12)
    # the accelerometer reads the push (a contact force), not gravity
    np.testing.assert_allclose(
        specific_force(x, u, p, ext_force=f_world), R.T @ f_world / float(p.mass), atol=1e-12
    )


def test_products_of_inertia_conserve_angular_momentum(x64):
    """Torque-free tumbling with a full inertia: |J w| and the energy stay constant."""
    J = np.array(AIRFRAMES["quad450"]["inertia"])
    params = qj.QuadParams.create(mass=1.0, inertia=J, arm_length=0.2, k_thrust=1e-5, k_drag=1e-7)
    assert params.full_inertia
    x = np.concatenate([np.zeros(3), [1.0, 0, 0, 0], np.zeros(3), [3.0, -2.0, 5.0]])
    xs = qj.rollout(x, np.zeros((2000, 4)), params, 1e-3)
    w = np.asarray(xs[:, 10:13])
    R = np.asarray(quat_to_rotmat(xs[:, 3:7]))
    L_world = np.einsum("tij,jk,tk->ti", R, J, w)
    energy = 0.5 * np.einsum("ti,ij,tj->t", w, J, w)
    np.testing.assert_allclose(L_world, np.broadcast_to(L_world[0], L_world.shape), atol=1e-9)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-9)
    # and the products matter: a diagonal inertia drifts away from this motion
    diag = qj.QuadParams.create(
        mass=1.0, inertia=np.diag(J), arm_length=0.2, k_thrust=1e-5, k_drag=1e-7
    )
    assert (
        np.max(np.abs(np.asarray(qj.rollout(x, np.zeros((2000, 4)), diag, 1e-3))[:, 10:13] - w))
        > 0.1
    )


# ------------------------------------------------------------------ gradients


def _fd_check(f, x0, eps, rtol):
    x0 = np.asarray(x0, dtype=np.float64)
    grad = np.asarray(jax.jacfwd(f)(jnp.asarray(x0)))
    flat = x0.reshape(-1)
    for i in range(flat.size):
        e = np.zeros_like(flat)
        e[i] = eps * max(abs(flat[i]), 1e-3)
        fd = (
            np.asarray(f(jnp.asarray(x0 + e.reshape(x0.shape))))
            - np.asarray(f(jnp.asarray(x0 - e.reshape(x0.shape))))
        ) / (2 * e[i])
        g = grad.reshape(grad.shape[: grad.ndim - x0.ndim] + (-1,))[..., i]
        np.testing.assert_allclose(g, fd, rtol=rtol, atol=rtol * np.max(np.abs(fd)) + 1e-12)


@pytest.mark.parametrize(
    "field",
    ["parasitic_drag", "rotor_drag", "k_flap", "k_lift", "products_of_inertia", "rotor_radius"],
)
def test_gradients_of_a_step_wrt_new_coefficients_match_finite_differences(x64, field):
    params = qj.QuadParams.create(**AIRFRAMES["quad450"], frame="x")
    params = params.replace(ground_effect=True, rotor_radius=jnp.asarray(0.12))
    rng = np.random.default_rng(11)
    x, cmd, wind = _random_case(rng, params)
    x = x[:13]
    x[2] = 0.2  # near the ground: the ground effect acts
    u = cmd

    def f(value):
        return qj.step(x, u, params.replace(**{field: value}), 0.01, wind=wind)

    _fd_check(f, getattr(params, field), 1e-5, 1e-6)


def test_gradient_wrt_wind_and_wrench_match_finite_differences(x64):
    params = qj.QuadParams.create(**AIRFRAMES["crazyflie"], frame="x")
    rng = np.random.default_rng(12)
    x, cmd, wind = _random_case(rng, params)
    x = x[:13]
    _fd_check(lambda wv: qj.step(x, cmd, params, 0.01, wind=wv), wind, 1e-5, 1e-6)
    _fd_check(
        lambda f: qj.step(x, cmd, params, 0.01, ext_force=f),
        np.array([0.01, -0.02, 0.1]),
        1e-5,
        1e-6,
    )
    _fd_check(
        lambda t: qj.step(x, cmd, params, 0.01, ext_torque=t),
        np.array([1e-5, 2e-5, -1e-5]),
        1e-5,
        1e-6,
    )


def test_parasitic_drag_gradient_is_finite_at_zero_airspeed(make_params):
    p = make_params("x").replace(aero=True)
    x = qj.hover_state(p)

    def f(cd):
        return jnp.sum(qj.step(x, qj.hover_omega(p), p.replace(parasitic_drag=cd), 0.01))

    g = jax.grad(f)(jnp.full(3, 0.1))
    gx = jax.grad(lambda xx: jnp.sum(qj.step(xx, qj.hover_omega(p), p, 0.01)))(x)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(gx))


# ------------------------------------------------------------------ rollouts and batches


def test_rollout_forcing_constant_and_per_step(x64, make_params):
    p = make_params("x").replace(aero=True, parasitic_drag=jnp.asarray([0.05, 0.05, 0.05]))
    x0 = np.tile(np.asarray(qj.hover_state(p)), (3, 1))
    T = 3
    us = np.broadcast_to(np.asarray(qj.hover_omega(p)), (T, 3, 4))
    wind_const = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, -1.0]])
    wind_steps = np.broadcast_to(wind_const, (T, 3, 3)) * np.arange(1, T + 1)[:, None, None]
    for wind in (wind_const, wind_steps):
        xs = qj.rollout(x0, us, p, 0.01, wind=wind)
        x = x0
        for t in range(T):
            w_t = wind if wind.ndim == 2 else wind[t]
            x = qj.step(x, us[t], p, 0.01, wind=w_t)
            np.testing.assert_allclose(xs[t], x, rtol=1e-12, atol=1e-14)
    # one wind for the whole batch broadcasts
    xs = qj.rollout(x0, us, p, 0.01, ext_force=np.array([0.0, 0.0, 0.1]))
    assert xs.shape == (T, 3, 13)


def test_bad_forcing_and_coefficients_raise_naming_the_argument(make_params):
    p = make_params("x")
    x = qj.hover_state(p)
    u = qj.hover_omega(p)
    with pytest.raises(ValueError, match="wind"):
        qj.dynamics(x, u, p, wind=np.zeros(2))
    with pytest.raises(ValueError, match="ext_force"):
        qj.step(x, u, p, 0.01, ext_force=np.zeros((5, 3)))  # would enlarge the batch
    with pytest.raises(ValueError, match="ext_torque"):
        qj.rollout(x, np.tile(u, (4, 1)), p, 0.01, ext_torque=np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="wind: per-step values need 4 rows"):
        qj.rollout(x, np.tile(u, (4, 1)), p, 0.01, wind=np.zeros((3, 3)))
    base = dict(mass=1.0, inertia=(0.01, 0.01, 0.02), arm_length=0.2, k_thrust=1e-5, k_drag=1e-7)
    for bad, name in [
        (dict(parasitic_drag=(0.1, -0.1, 0.0)), "parasitic_drag"),
        (dict(rotor_drag=(math.inf, 0.0)), "rotor_drag"),
        (dict(k_flap=-1.0), "k_flap"),
        (dict(k_lift=math.nan), "k_lift"),
        (dict(inertia=[[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, -0.02]]), "inertia"),
        (dict(inertia=[[0.01, 0.001, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.02]]), "inertia"),
        (dict(ground_effect=True), "rotor_radius"),
        (dict(ground_effect=True, rotor_radius=-0.1), "rotor_radius"),
    ]:
        with pytest.raises(ValueError, match=name):
            qj.QuadParams.create(**{**base, **bad})


def test_new_fields_round_trip_through_yaml_and_batch(tmp_path):
    p = qj.QuadParams.create(
        **AIRFRAMES["crazyflie"], frame="x", ground_effect=True, rotor_radius=0.023
    )
    path = qj.save_params(p, tmp_path / "v.yaml", source="test")
    back = qj.load_params(path)
    assert back.model_terms == p.model_terms
    for f in (
        "inertia",
        "products_of_inertia",
        "parasitic_drag",
        "rotor_drag",
        "k_flap",
        "k_lift",
        "rotor_radius",
    ):
        np.testing.assert_array_equal(getattr(back, f), getattr(p, f))
    batch = qj.stack_params([p, back])
    assert batch.rotor_drag.shape == (2, 2) and batch.products_of_inertia.shape == (2, 3)
    x = np.tile(np.asarray(qj.hover_state(p)), (2, 1))
    out = qj.step(x, np.tile(np.asarray(qj.hover_omega(p)), (2, 1)), batch, 0.01, wind=np.ones(3))
    np.testing.assert_allclose(out[0], out[1])
    with pytest.raises(ValueError, match="model terms"):
        qj.stack_params([p, p.replace(aero=False)])


def _ground_share(x, cmd, wind, p):
    """NumPy, rotor by rotor: what the ground effect adds to (dv_z, dw) of the aero model."""
    q, v, w = x[3:7], x[7:10], x[10:13]
    R = np.asarray(quat_to_rotmat(jnp.asarray(q)))
    va = v - R.T @ wind
    speeds = np.clip(cmd, float(p.omega_min), float(p.omega_max))
    ang = np.asarray(p.rotor_angles)
    d, R_p = float(p.arm_length), float(p.rotor_radius)
    fz, tau = 0.0, np.zeros(3)
    for i, wi in enumerate(speeds):
        r_i = d * np.array([math.cos(ang[i]), math.sin(ang[i]), 0.0])
        v_i = va + np.cross(w, r_i)
        z = max(x[2] + (R @ r_i)[2] - float(p.ground_height), 0.5 * R_p)
        ratio = 1.0 / (1.0 - (R_p / (4.0 * z)) ** 2)
        share = (ratio - 1.0) * (
            float(p.k_thrust) * wi**2 + float(p.k_lift) * (v_i[0] ** 2 + v_i[1] ** 2)
        )
        fz += share
        tau += np.cross(r_i, [0.0, 0.0, share])
    Ixx, Iyy, Izz = np.asarray(p.inertia)
    Ixy, Ixz, Iyz = np.asarray(p.products_of_inertia)
    J = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    return fz / float(p.mass), np.linalg.solve(J, tau)  # dw is affine in the torque


def test_ground_effect_adds_each_rotors_share_to_the_aero_wrench(x64):
    """Aero on, near the ground: each rotor's thrust and translational lift grow by the
    factor of its own hub height, as a rotor-by-rotor NumPy sum says; one shared
    parameter set (a matrix product over the rotors) and a batch of them (elementwise
    sums) agree."""
    a = qj.QuadParams.create(**AIRFRAMES["quad450"], frame="x")
    b = qj.QuadParams.create(**AIRFRAMES["crazyflie"], frame="+")
    rng = np.random.default_rng(21)
    near = []
    for p in (a, b):
        ge = p.replace(ground_effect=True, rotor_radius=jnp.asarray(0.1))
        x, cmd, wind = _random_case(rng, p)
        x = x[:13]
        x[2] = 0.12  # hubs within about one radius: factors from 1.01 to the clip's 4/3
        dv_z, dw = _ground_share(x, cmd, wind, ge)
        assert abs(dv_z) > 0.05  # m/s^2: a large effect here, not a rounding-level check
        diff = np.asarray(qj.dynamics(x, cmd, ge, wind=wind) - qj.dynamics(x, cmd, p, wind=wind))
        np.testing.assert_allclose(diff[9], dv_z, rtol=1e-10)
        np.testing.assert_allclose(diff[10:13], dw, rtol=1e-9, atol=1e-9 * np.abs(dw).max())
        np.testing.assert_array_equal(diff[:9], 0.0)
        near.append((ge, x, cmd, wind))
    b_x = near[1][0].replace(rotor_angles=a.rotor_angles)  # one rotor layout: stackable
    sets = (near[0][0], b_x)
    batch = qj.stack_params(list(sets))
    xs, us, winds = (np.stack([c[k] for c in near]) for k in (1, 2, 3))
    together = qj.dynamics(xs, us, batch, wind=winds)
    for i, p in enumerate(sets):
        np.testing.assert_allclose(
            together[i], qj.dynamics(xs[i], us[i], p, wind=winds[i]), rtol=1e-12, atol=1e-12
        )
