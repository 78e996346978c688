"""Quaternion utilities: conventions against R_IB (eq. 3.3) and scipy, round trips, batching."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadlab.model.quaternion import (
    quat_conjugate,
    quat_from_euler,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_euler,
    quat_to_matrix,
)
from quadlab.model.rotations import R_BI, R_IB


def _euler_grid(rng, n=500):
    return np.column_stack(
        (
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n),
            rng.uniform(-np.pi, np.pi, n),
        )
    )


def _random_unit(rng, shape):
    return quat_normalize(rng.standard_normal(shape + (4,)))


def test_matrix_of_euler_quaternion_is_R_IB():
    eta = _euler_grid(np.random.default_rng(0))
    np.testing.assert_allclose(quat_to_matrix(quat_from_euler(eta)), R_IB(eta), atol=1e-14)


def test_euler_quaternion_matches_scipy_intrinsic_zyx():
    # Independent reference: scipy's intrinsic Z-Y-X rotation, scalar-last.
    eta = _euler_grid(np.random.default_rng(1))
    ref = Rotation.from_euler("ZYX", eta[:, ::-1]).as_quat()  # [x, y, z, w]
    ref = np.column_stack((ref[:, 3], ref[:, :3]))
    q = quat_from_euler(eta)
    sign = np.sign(np.sum(q * ref, axis=1))[:, None]  # q and -q are one rotation
    np.testing.assert_allclose(q, sign * ref, atol=1e-14)


def test_euler_round_trip():
    eta = _euler_grid(np.random.default_rng(2))
    np.testing.assert_allclose(quat_to_euler(quat_from_euler(eta)), eta, atol=1e-12)


def test_quaternion_round_trip_through_euler():
    q = _random_unit(np.random.default_rng(3), (400,))
    back = quat_from_euler(quat_to_euler(q))
    sign = np.sign(np.sum(q * back, axis=1))[:, None]
    np.testing.assert_allclose(sign * back, q, atol=1e-12)


def test_rotate_equals_R_IB_and_conjugate_equals_R_BI():
    rng = np.random.default_rng(4)
    eta = _euler_grid(rng, 200)
    v = rng.standard_normal((200, 3))
    q = quat_from_euler(eta)
    np.testing.assert_allclose(quat_rotate(q, v), (R_IB(eta) @ v[..., None])[..., 0], atol=1e-14)
    np.testing.assert_allclose(
        quat_rotate(quat_conjugate(q), v), (R_BI(eta) @ v[..., None])[..., 0], atol=1e-14
    )
    # The rotation is the sandwich product q ⊗ [0, v] ⊗ q*.
    v4 = np.column_stack((np.zeros(200), v))
    sandwich = quat_multiply(quat_multiply(q, v4), quat_conjugate(q))
    np.testing.assert_allclose(sandwich[:, 0], 0.0, atol=1e-14)
    np.testing.assert_allclose(sandwich[:, 1:], quat_rotate(q, v), atol=1e-14)


def test_product_composes_rotations_and_inverse():
    rng = np.random.default_rng(5)
    p = _random_unit(rng, (300,))
    q = _random_unit(rng, (300,))
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(p, q)), quat_to_matrix(p) @ quat_to_matrix(q), atol=1e-14
    )
    ident = quat_multiply(q, quat_conjugate(q))
    np.testing.assert_allclose(ident, np.tile([1.0, 0.0, 0.0, 0.0], (300, 1)), atol=1e-15)
    # Hamilton product against scipy's composition (scalar-last there).
    ref = (
        Rotation.from_quat(p[:, [1, 2, 3, 0]]) * Rotation.from_quat(q[:, [1, 2, 3, 0]])
    ).as_quat()
    ref = np.column_stack((ref[:, 3], ref[:, :3]))
    pq = quat_multiply(p, q)
    sign = np.sign(np.sum(pq * ref, axis=1))[:, None]
    np.testing.assert_allclose(pq, sign * ref, atol=1e-14)


def test_euler_quaternion_is_Rz_Ry_Rx_product():
    eta = _euler_grid(np.random.default_rng(6), 50)
    z = np.zeros(50)
    qx = quat_from_euler(np.column_stack((eta[:, 0], z, z)))
    qy = quat_from_euler(np.column_stack((z, eta[:, 1], z)))
    qz = quat_from_euler(np.column_stack((z, z, eta[:, 2])))
    np.testing.assert_allclose(
        quat_multiply(qz, quat_multiply(qy, qx)), quat_from_euler(eta), atol=1e-15
    )


def test_rotvec_matches_scipy_including_tiny_angles():
    rng = np.random.default_rng(7)
    r = np.concatenate((rng.standard_normal((100, 3)), 1e-10 * rng.standard_normal((5, 3))))
    ref = Rotation.from_rotvec(r).as_quat()
    np.testing.assert_allclose(quat_from_rotvec(r), ref[:, [3, 0, 1, 2]], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(quat_from_rotvec(r), axis=1), 1.0, atol=1e-15)


def test_batched_equals_single_and_broadcasts():
    rng = np.random.default_rng(8)
    eta = _euler_grid(rng, 12).reshape(3, 4, 3)
    q = quat_from_euler(eta)
    assert q.shape == (3, 4, 4)
    np.testing.assert_array_equal(q[1, 2], quat_from_euler(eta[1, 2]))
    np.testing.assert_allclose(quat_to_matrix(q)[2, 3], R_IB(eta[2, 3]), atol=1e-15)
    # One quaternion times a batch.
    p = _random_unit(rng, ())
    out = quat_multiply(p, q)
    np.testing.assert_allclose(out[0, 1], quat_multiply(p, q[0, 1]), atol=1e-16)


def test_normalize_and_shape_errors():
    np.testing.assert_allclose(quat_normalize([2.0, 0.0, 0.0, 0.0]), [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="zero or non-finite norm"):
        quat_normalize([[1.0, 0, 0, 0], [0.0, 0, 0, 0]])
    with pytest.raises(ValueError, match="zero or non-finite norm"):
        quat_normalize([np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        quat_multiply([1.0, 0, 0], [1.0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"eta must have shape \(\.\.\., 3\)"):
        quat_from_euler([0.1, 0.2])


def test_gimbal_lock_is_finite_and_matrix_correct():
    eta = np.array([[0.3, np.pi / 2, -0.2], [0.1, -np.pi / 2, 0.4]])
    back = quat_to_euler(quat_from_euler(eta))
    assert np.all(np.isfinite(back))
    np.testing.assert_allclose(back[:, 1], eta[:, 1], atol=1e-7)
    np.testing.assert_allclose(R_IB(back), R_IB(eta), atol=1e-7)
