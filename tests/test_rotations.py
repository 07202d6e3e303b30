import jax
import jax.numpy as jnp
import numpy as np

from quadjax import rotations as rot


def _random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return jnp.asarray(q / np.linalg.norm(q, axis=-1, keepdims=True))


def test_rotation_matrix_is_orthonormal_and_proper(x64):
    R = rot.quat_to_rotmat(_random_quats(50))
    eye = jnp.broadcast_to(jnp.eye(3), R.shape)
    np.testing.assert_allclose(R @ jnp.swapaxes(R, -1, -2), eye, atol=1e-12)
    np.testing.assert_allclose(jnp.linalg.det(R), 1.0, atol=1e-12)


def test_hamilton_product_composes_rotations(x64):
    a, b = _random_quats(20, 1), _random_quats(20, 2)
    np.testing.assert_allclose(
        rot.quat_to_rotmat(rot.quat_mul(a, b)),
        rot.quat_to_rotmat(a) @ rot.quat_to_rotmat(b),
        atol=1e-12,
    )


def test_body_to_world_convention(x64):
    # 90 degrees about world z: body x axis points along world y.
    q = rot.quat_from_axis_angle(jnp.array([0.0, 0, 1]), jnp.pi / 2)
    np.testing.assert_allclose(rot.quat_rotate(q, jnp.array([1.0, 0, 0])), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12)


def test_euler_round_trip(x64):
    rpy = jnp.array([[0.3, -0.4, 2.0], [-1.2, 0.7, -3.0], [0.0, 0.0, 0.0]])
    q = rot.quat_from_euler(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    np.testing.assert_allclose(rot.euler_from_quat(q), rpy, atol=1e-12)
    # roll alone is a rotation about body x
    R = rot.quat_to_rotmat(rot.quat_from_euler(0.5, 0.0, 0.0))
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R[2, 1], np.sin(0.5), atol=1e-12)


def test_rotmat_to_quat_round_trip(x64):
    q = rot.quat_canonical(_random_quats(100, 3))
    np.testing.assert_allclose(rot.rotmat_to_quat(rot.quat_to_rotmat(q)), q, atol=1e-10)


def test_third_row_jacobian_matches_source_1_47_to_1_51(x64):
    """dR_{3,:}/dq by autodiff equals the source's analytic columns (1.48)-(1.51)."""
    for q in _random_quats(10, 4):
        J = jax.jacfwd(lambda q: rot.quat_to_rotmat(q)[2, :])(q)
        q0, q1, q2, q3 = q
        analytic = jnp.stack(
            [
                jnp.array([-2 * q2, 2 * q1, 0.0]),  # (1.48) d/dq0
                jnp.array([2 * q3, 2 * q0, -4 * q1]),  # (1.49) d/dq1
                jnp.array([-2 * q0, 2 * q3, -4 * q2]),  # (1.50) d/dq2
                jnp.array([2 * q1, 2 * q2, 0.0]),  # (1.51) d/dq3
            ],
            axis=1,
        )
        np.testing.assert_allclose(J, analytic, atol=1e-12)
