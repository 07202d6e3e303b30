import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import quadjax as qj
from quadjax.rotations import quat_from_euler, quat_to_rotmat


def tumbling_state():
    q = quat_from_euler(0.3, -0.2, 0.9)
    return jnp.concatenate(
        [jnp.array([0.1, -0.2, 1.0]), q, jnp.array([0.5, -0.3, 0.2]), jnp.array([3.0, -2.0, 5.0])]
    )


def test_torque_free_rotation_conserves_energy_and_angular_momentum(x64, make_params):
    """Rotor gyroscopic coupling on, no net thrust or drag torque: rigid body + spinning rotors.

    Conserved: rotational energy 1/2 w.J.w and world-frame angular momentum
    R (J w + h e_z) with h = I_M sum s_i w_i (this checks the gyroscopic term's sign too).
    """
    p = make_params("+", k_drag=0.0, rotor_inertia=2e-5)
    u = jnp.array([900.0, 500.0, 900.0, 500.0])  # F1=F3, F2=F4: no thrust moments
    h = p.rotor_inertia * (p.rotor_spins @ u)
    assert abs(h) > 0.5 * float(jnp.linalg.norm(p.inertia * tumbling_state()[10:13]))
    traj = qj.rollout(tumbling_state(), jnp.tile(u, (6000, 1)), p, 5e-4)  # 3 s
    w, J = traj[:, 10:13], p.inertia
    energy = 0.5 * jnp.sum(J * w * w, axis=-1)
    R = quat_to_rotmat(traj[:, 3:7])
    L = jnp.einsum("tij,tj->ti", R, J * w + jnp.array([0, 0, 1.0]) * h)
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-9
    assert np.max(np.linalg.norm(L - L[0], axis=-1)) / np.linalg.norm(L[0]) < 1e-9


def _final(method, dt, p, T=0.4):
    n = int(round(T / dt))
    x0 = tumbling_state()
    u = jnp.array([700.0, 720.0, 690.0, 710.0])
    return qj.rollout(x0, jnp.tile(u, (n, 1)), p, dt, method=method)[-1]


@pytest.mark.parametrize(
    "method,order", [("rk4", 4.0), ("euler", 1.0), ("semi_implicit_euler", 1.0)]
)
def test_convergence_order(x64, method, order, make_params):
    p = make_params("x")
    ref = _final("rk4", 1e-4, p)
    dts = [0.01, 0.005, 0.0025] if method == "rk4" else [0.002, 0.001, 0.0005]
    errs = [float(jnp.linalg.norm(_final(method, dt, p) - ref)) for dt in dts]
    observed = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(observed - order) < 0.3), (errs, observed)


def test_quaternion_stays_normalised():
    p = qj.load_params("crazyflie_x")
    us = jnp.tile(qj.hover_omega(p) * jnp.array([1.02, 0.98, 1.02, 0.98]), (2000, 1))
    traj = qj.rollout(tumbling_state(), us, p, 0.002)
    np.testing.assert_allclose(jnp.linalg.norm(traj[:, 3:7], axis=-1), 1.0, atol=2e-6)
    assert traj.dtype == jnp.float32


def test_step_matches_rollout_and_jit_matches_eager(x64, make_params):
    p = make_params("x")
    x = tumbling_state()
    us = jnp.tile(jnp.array([700.0, 720.0, 690.0, 710.0]), (20, 1))
    for method in qj.METHODS:
        xs = [x]
        for u in us:
            xs.append(qj.step(xs[-1], u, p, 0.01, method=method))
        eager = jnp.stack(xs[1:])
        np.testing.assert_allclose(qj.rollout(x, us, p, 0.01, method=method), eager, atol=1e-12)
        jitted = jax.jit(qj.step, static_argnames="method")(x, us[0], p, 0.01, method=method)
        np.testing.assert_allclose(jitted, eager[0], atol=1e-13)
        final = qj.rollout(x, us, p, 0.01, method=method, trajectory=False)
        np.testing.assert_allclose(final, eager[-1], atol=1e-12)


def _batch(n, seed=0, dtype=jnp.float64):
    rng = np.random.default_rng(seed)
    x = np.tile(np.asarray(tumbling_state()), (n, 1))
    x[:, 7:13] += rng.normal(0, 0.5, (n, 6))
    u = 700 + rng.normal(0, 30, (n, 4))
    return jnp.asarray(x, dtype), jnp.asarray(u, dtype)


def test_vmap_over_states_equals_python_loop(x64, make_params):
    p = make_params("x")
    x, u = _batch(5)
    batched = jax.vmap(qj.step, in_axes=(0, 0, None, None))(x, u, p, 0.01)
    loop = jnp.stack([qj.step(x[i], u[i], p, 0.01) for i in range(5)])
    np.testing.assert_allclose(batched, loop, atol=1e-13)
    # plain broadcasting without vmap gives the same
    np.testing.assert_allclose(qj.step(x, u, p, 0.01), loop, atol=1e-13)


def test_vmap_over_params_equals_python_loop(x64, make_params):
    masses, kts = [0.4, 0.5, 0.7], [8e-6, 1e-5, 1.3e-5]
    plist = [make_params("x", mass=m, k_thrust=k) for m, k in zip(masses, kts, strict=True)]
    ps = qj.stack_params(plist)
    x, u = _batch(1)
    batched = jax.vmap(qj.step, in_axes=(None, None, 0, None))(x[0], u[0], ps, 0.01)
    loop = jnp.stack([qj.step(x[0], u[0], pi, 0.01) for pi in plist])
    np.testing.assert_allclose(batched, loop, atol=1e-13)
    # per-drone physics inside one rollout
    xs, us = _batch(3)
    traj = qj.rollout(xs, jnp.tile(us, (10, 1, 1)), ps, 0.01)
    for i, pi in enumerate(plist):
        ref = qj.rollout(xs[i], jnp.tile(us[i], (10, 1)), pi, 0.01)
        np.testing.assert_allclose(traj[:, i], ref, atol=1e-12)


def test_rollout_any_batch_shape(x64, make_params):
    p = make_params("x")
    x, u = _batch(6)
    x = x.reshape(2, 3, 13)
    us = jnp.tile(u.reshape(2, 3, 4), (7, 1, 1, 1))
    traj = qj.rollout(x, us, p, 0.01)
    assert traj.shape == (7, 2, 3, 13)
    flat = qj.rollout(x.reshape(6, 13), us.reshape(7, 6, 4), p, 0.01)
    np.testing.assert_allclose(traj.reshape(7, 6, 13), flat, atol=1e-13)
    # one state broadcast against a batch of input sequences
    traj = qj.rollout(x[0, 0], us, p, 0.01)
    assert traj.shape == (7, 2, 3, 13)


def test_gradients_match_finite_differences(x64, make_params):
    p = make_params("x", body_drag=(0.01, 0.02, 0.03))
    x, u = tumbling_state(), jnp.array([700.0, 720.0, 690.0, 710.0])

    def f(x, u, mass, inertia, k_thrust, k_drag, rotor_inertia):
        pp = p.replace(
            mass=mass,
            inertia=inertia,
            k_thrust=k_thrust,
            k_drag=k_drag,
            rotor_inertia=rotor_inertia,
        )
        return qj.rollout(x, jnp.tile(u, (5, 1)), pp, 0.01)[-1]

    args = (x, u, p.mass, p.inertia, p.k_thrust, p.k_drag, p.rotor_inertia)
    # scale parameters to order 1 so finite differences are well conditioned
    scales = (1.0, 1.0, 1.0, 1e-3, 1e-5, 1e-7, 1e-5)

    def g(*z):
        return f(*(zi * si for zi, si in zip(z, scales, strict=True)))

    z = tuple(a / s for a, s in zip(args, scales, strict=True))
    check_grads(g, z, order=1, modes=("fwd", "rev"), atol=1e-5, rtol=1e-5)


def test_jacobians_against_central_differences(x64, make_params):
    p = make_params("x")
    x, u = tumbling_state(), jnp.array([700.0, 720.0, 690.0, 710.0])
    for dt in (None, 0.01):
        A, B = qj.linearize(x, u, p, dt=dt)
        f = (
            (lambda x, u: qj.dynamics(x, u, p))
            if dt is None
            else (lambda x, u, dt=dt: qj.step(x, u, p, dt))
        )
        eps = 1e-6
        A_fd = jnp.stack(
            [(f(x + eps * e, u) - f(x - eps * e, u)) / (2 * eps) for e in jnp.eye(13)], 1
        )
        B_fd = jnp.stack(
            [(f(x, u + eps * e) - f(x, u - eps * e)) / (2 * eps) for e in jnp.eye(4)], 1
        )
        np.testing.assert_allclose(A, A_fd, atol=1e-6, rtol=1e-6)
        np.testing.assert_allclose(B, B_fd, atol=1e-8, rtol=1e-6)
    As, Bs = qj.linearize(jnp.stack([x, x]), jnp.stack([u, u]), p)
    assert As.shape == (2, 13, 13) and Bs.shape == (2, 13, 4)


def test_linearised_hover_is_a_double_integrator_chain(x64):
    p = qj.load_params("quad450_x")
    A, B = qj.linearize(qj.hover_state(p), qj.hover_omega(p), p)
    np.testing.assert_allclose(A[0:3, 7:10], np.eye(3), atol=1e-12)  # dp/dv
    # Gravity seen in the body frame: a positive roll (q1) lifts body y, so g pulls along -y.
    np.testing.assert_allclose(A[8, 4], -2 * 9.81, atol=1e-9)
    np.testing.assert_allclose(A[7, 5], 2 * 9.81, atol=1e-9)
    assert np.all(B[9] > 0)  # every rotor lifts


def test_bad_step_arguments(make_params):
    p = make_params()
    x, u = jnp.zeros(13).at[3].set(1.0), jnp.zeros(4)
    with pytest.raises(ValueError, match="method: unknown integrator"):
        qj.step(x, u, p, 0.01, method="rk45")
    bad = (0.0, -0.01, float("nan"), "0.01", True, None)
    concrete = (jnp.asarray(-0.01), jnp.asarray(0.0), np.array(True), np.float32(np.inf))
    for dt in bad + concrete + (jnp.asarray(1j),):
        with pytest.raises(ValueError, match="dt"):
            qj.step(x, u, p, dt)
        with pytest.raises(ValueError, match="dt"):
            qj.rollout(x, jnp.zeros((2, 4)), p, dt)
    for dt in (jnp.asarray(0.01), np.float32(0.01), np.array(0.01)):  # any concrete array type
        assert qj.step(x, u, p, dt).shape == (13,)
    traced = jax.jit(lambda dt: qj.step(x, u, p, dt))(0.01)  # traced dt passes through
    assert traced.shape == (13,)
    with pytest.raises(ValueError, match=r"us: expected shape \(T, \.\.\., n\)"):
        qj.rollout(x, jnp.zeros(4), p, 0.01)
    with pytest.raises(ValueError, match="u: expected shape"):
        qj.rollout(x, jnp.zeros((5, 3)), p, 0.01)


def test_rollout_of_zero_steps(make_params):
    p = make_params()
    x = jnp.broadcast_to(qj.hover_state(p), (3, 13))
    assert qj.rollout(x, jnp.zeros((0, 3, 4)), p, 0.01).shape == (0, 3, 13)
    np.testing.assert_array_equal(
        qj.rollout(x, jnp.zeros((0, 3, 4)), p, 0.01, trajectory=False), x
    )


def test_mixed_precision_promotes_in_rollout_as_in_step(x64, make_params):
    p64 = make_params()
    with jax.enable_x64(False):
        p32 = make_params()
    x32 = jnp.asarray(qj.hover_state(p64), jnp.float32)
    u64 = jnp.broadcast_to(qj.hover_omega(p64), (3, 4))
    cases = [
        (x32, u64, p32, 0.01),  # float64 inputs
        (x32, u64.astype(jnp.float32), p32, np.float64(0.01)),  # float64 dt
        (x32, u64.astype(jnp.float32), p64, 0.01),  # float64 parameters
        (x32, u64.astype(jnp.float32), p32, 0.01),  # all float32
    ]
    for x0, us, p, dt in cases:
        traj = qj.rollout(x0, us, p, dt)
        one = qj.step(x0, us[0], p, dt)
        assert traj.dtype == one.dtype
        np.testing.assert_allclose(traj[0], one, rtol=1e-6, atol=1e-7)
    assert [qj.rollout(*c).dtype for c in cases] == [jnp.float64] * 3 + [jnp.float32]


def test_guarded_step_keeps_a_diverged_drone_out_of_shared_gradients(make_params):
    p = make_params()
    x, u = qj.hover_state(p), qj.hover_omega(p)
    xs = jnp.stack([x, x.at[10:13].set(1e25), x.at[0].set(0.1)])  # drone 1 diverges
    us = jnp.stack([u * 1.01, u, u * 0.99])

    def loss(k, step, xs, us, rows):
        pk = p.replace(k_thrust=k)

        def body(x, _):
            x = step(x, us, pk, 0.01)
            return x, x[rows, 2]

        return jax.lax.scan(body, xs, None, length=5)[1].sum()

    keep = jnp.array([0, 2])
    grad = jax.jit(jax.grad(loss), static_argnums=1)
    plain = grad(p.k_thrust, qj.step, xs, us, keep)
    assert not np.isfinite(float(plain))  # the problem: 0 * NaN from the diverged drone
    guarded = grad(p.k_thrust, qj.step_guarded, xs, us, keep)
    # The reference: the same loss with drone 1 healthy (a copy of drone 0; it is not read,
    # and drones share only k_thrust), so the compiled plain gradient serves again.
    healthy = grad(p.k_thrust, qj.step, xs.at[1].set(xs[0]), us, keep)
    np.testing.assert_allclose(guarded, healthy, rtol=1e-5)
    frozen = jax.jit(lambda xs, us: qj.step_guarded(xs, us, p, 0.01))(xs, us)
    np.testing.assert_array_equal(frozen[1], xs[1])  # frozen, not NaN
    one = jax.jit(lambda x, u: qj.step(x, u, p, 0.01))(xs[0], us[0])
    np.testing.assert_allclose(frozen[0], one, rtol=1e-5, atol=1e-6)
    # per-drone parameters: the diverged drone's own parameters get zero gradient
    ps = qj.stack_params([p, p, p])
    g = jax.jit(jax.grad(lambda m: qj.step_guarded(xs, us, ps.replace(mass=m), 0.01)[:, 9].sum()))(
        ps.mass
    )
    assert np.all(np.isfinite(np.asarray(g))) and float(g[1]) == 0.0 and float(g[0]) != 0.0


def test_float64_when_user_enables_x64(x64, make_params):
    p = make_params()
    assert qj.step(qj.hover_state(p), qj.hover_omega(p), p, 0.01).dtype == jnp.float64


def test_rollout_sharded_on_two_host_devices(run_on_two_host_devices):
    code = textwrap.dedent(
        """
        import os
        import jax, jax.numpy as jnp, numpy as np
        import quadjax as qj
        assert jax.local_device_count() == 2, jax.devices()
        p = qj.load_params("crazyflie_x")
        rng = np.random.default_rng(0)
        x0 = np.tile(np.asarray(qj.hover_state(p)), (64, 1))
        x0[:, 7:13] += rng.normal(0, 0.2, (64, 6))
        us = np.asarray(qj.hover_omega(p)) + rng.normal(0, 10, (20, 64, 4))
        x0, us = jnp.asarray(x0, jnp.float32), jnp.asarray(us, jnp.float32)
        ref = qj.rollout(x0, us, p, 0.002)
        out = qj.rollout_sharded(x0, us, p, 0.002)
        assert len(out.sharding.device_set) == 2, out.sharding
        np.testing.assert_allclose(np.asarray(out), np.asarray(ref), rtol=1e-6, atol=1e-6)
        ps = qj.stack_params([p.replace(mass=p.mass * (1 + 0.01 * i)) for i in range(64)])
        out = qj.rollout_sharded(x0, us, ps, 0.002)
        np.testing.assert_allclose(np.asarray(out), np.asarray(qj.rollout(x0, us, ps, 0.002)),
                                   rtol=1e-6, atol=1e-6)
        print("SHARDED_OK")
        """
    )
    run_on_two_host_devices(code, "SHARDED_OK")


def test_rollout_sharded_rejects_uneven_batch(make_params):
    p = make_params()
    with pytest.raises(ValueError, match="does not split evenly"):
        qj.rollout_sharded(
            jnp.zeros((3, 13)), jnp.zeros((2, 3, 4)), p, 0.01, devices=jax.devices() * 2
        )
