"""Linear models against the thesis equations and against the nonlinear model's Jacobian."""

import numpy as np
import pytest

from quadlab import linear
from quadlab.model import VehicleParams, dynamics

P = VehicleParams.ardrone2()


def _jacobians(x0, u0, eps=1e-6):
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    for i in range(12):
        d = np.zeros(12)
        d[i] = eps
        A[:, i] = (dynamics(x0 + d, u0, P) - dynamics(x0 - d, u0, P)) / (2 * eps)
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        B[:, j] = (dynamics(x0, u0 + d, P) - dynamics(x0, u0 - d, P)) / (2 * eps)
    return A, B


def test_hover_subsystems_are_blocks_of_the_nonlinear_jacobian():
    A, B = _jacobians(np.zeros(12), np.array([P.m * P.g, 0, 0, 0]))
    # height (3.23): z̈ = u_z / m
    assert B[8, 0] == pytest.approx(1 / P.m, rel=1e-8)
    # (3.37), (3.49): ẍ = g θ, ÿ = −g φ at ψ = 0
    assert A[6, 4] == pytest.approx(P.g, rel=1e-8)
    assert A[7, 3] == pytest.approx(-P.g, rel=1e-8)
    # attitude (3.32), (3.45), (3.57): angular accelerations 1/I
    np.testing.assert_allclose(np.diag(B[9:12, 1:4]), [1 / P.Ix, 1 / P.Iy, 1 / P.Iz], rtol=1e-8)
    hs = linear.height(P)
    assert hs.B[1, 0] == pytest.approx(B[8, 0], rel=1e-8)
    xs = linear.x_inertial(P)
    assert xs.A[1, 2] == pytest.approx(A[6, 4], rel=1e-8)
    assert xs.B[3, 0] == pytest.approx(B[10, 2], rel=1e-8)
    ys = linear.y_inertial(P)
    assert ys.A[1, 2] == pytest.approx(A[7, 3], rel=1e-8)
    assert ys.B[3, 0] == pytest.approx(B[9, 1], rel=1e-8)
    assert linear.yaw(P).B[1, 0] == pytest.approx(B[11, 3], rel=1e-8)


def test_outer_models_5_5_and_5_8():
    np.testing.assert_array_equal(linear.x_outer(P).B.ravel(), [0, P.g])
    np.testing.assert_array_equal(linear.y_outer(P).B.ravel(), [0, -P.g])


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_integrator_chain_is_r_integrators(r):
    s = linear.integrator_chain(r)
    # transfer function 1/s^r: all poles at 0 and Markov parameters C A^k B = [k == r-1]
    np.testing.assert_allclose(np.linalg.eigvals(s.A), 0)
    for k in range(r):
        markov = (s.C @ np.linalg.matrix_power(s.A, k) @ s.B).item()
        assert markov == (1.0 if k == r - 1 else 0.0)
    with pytest.raises(ValueError, match="r must be an integer >= 1"):
        linear.integrator_chain(0)


def test_integral_augmentation_4_21_4_22():
    s = linear.augment_integral(linear.height(P))
    np.testing.assert_array_equal(s.A, [[0, 1, 0], [0, 0, 0], [-1, 0, 0]])
    np.testing.assert_array_equal(s.B.ravel(), [0, 1 / P.m, 0])
    assert list(s.state_labels) == ["z", "vz", "int_z"]
