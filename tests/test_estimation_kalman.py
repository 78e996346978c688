"""Discrete Kalman filter (6.6)–(6.12): against filterpy, convergence to the DARE gain, batching."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter as FilterpyKF

from quadlab.estimation import (
    KalmanFilter,
    KalmanModel,
    KalmanState,
    kalman_gain,
    kalman_predict,
    kalman_update,
    steady_state_gain,
)


def _model(dt=0.01, with_input=True):
    F = np.array([[1.0, dt, 0.5 * dt**2], [0.0, 1.0, dt], [0.0, 0.0, 0.98]])
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    Q = np.diag([1e-8, 1e-5, 1e-3])
    Q[0, 1] = Q[1, 0] = 2e-7
    R = np.array([[1e-4, 2e-5], [2e-5, 4e-3]])
    G = np.array([[0.0], [dt], [0.0]]) if with_input else None
    return KalmanModel(F, H, Q, R, G)


def test_recursive_filter_matches_filterpy_step_by_step():
    rng = np.random.default_rng(0)
    model = _model()
    x0 = np.array([0.1, -0.2, 0.05])
    P0 = np.diag([1.0, 0.5, 0.2])
    ref = FilterpyKF(dim_x=3, dim_z=2, dim_u=1)
    ref.F, ref.H, ref.Q, ref.R, ref.B = model.F, model.H, model.Q, model.R, model.G
    ref.x = x0[:, None].copy()
    ref.P = P0.copy()
    kf = KalmanFilter(model, max_missed=None)
    state = kf.init(x0, P0)
    for k in range(300):
        u = np.array([np.sin(0.05 * k)])
        y = np.array([np.cos(0.02 * k), 0.3]) + rng.standard_normal(2) * [1e-2, 6e-2]
        x, state = kf.step(state, y, u)
        ref.predict(u=u[:, None])
        ref.update(y[:, None])
        np.testing.assert_allclose(x, ref.x[:, 0], rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(state.P, ref.P, rtol=1e-9, atol=1e-15)


def test_recursive_gain_converges_to_dare_gain():
    model = _model(with_input=False)
    ss = steady_state_gain(model.F, model.H, model.Q, model.R)
    state = KalmanState(np.zeros(3), 10.0 * np.eye(3))
    for _ in range(5000):
        state = kalman_predict(model, state)
        K = kalman_gain(model, state.P)
        state = kalman_update(model, state, np.zeros(2))
    np.testing.assert_allclose(K, ss.K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(state.P, ss.P_post, rtol=1e-9, atol=1e-15)
    # P_prior solves the filter Riccati equation.
    F, H, Q, R, P = model.F, model.H, model.Q, model.R, ss.P_prior
    S = H @ P @ H.T + R
    residual = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(S, H @ P @ F.T) + Q - P
    assert np.max(np.abs(residual)) < 1e-12 * np.max(np.abs(P))
    # The steady-state estimator is stable.
    assert np.max(np.abs(np.linalg.eigvals((np.eye(3) - ss.K @ H) @ F))) < 1.0


def test_steady_state_step_is_fixed_gain_update():
    model = _model()
    kf = KalmanFilter(model, steady_state=True)
    K = kf.gain.K
    x0 = np.array([[0.0, 1.0, 0.0], [0.5, -0.5, 0.1]])
    state = kf.init(x0)
    y = np.array([[0.02, 0.01], [0.49, 0.12]])
    u = np.array([[0.3], [-0.1]])
    x, state = kf.step(state, y, u)
    x_prior = x0 @ model.F.T + u @ model.G.T
    expected = x_prior + (y - x_prior @ model.H.T) @ K.T
    np.testing.assert_allclose(x, expected, atol=1e-15)
    np.testing.assert_array_equal(state.P, np.broadcast_to(kf.gain.P_post, (2, 3, 3)))


def test_recursive_and_steady_state_agree_after_convergence():
    rng = np.random.default_rng(1)
    model = _model(with_input=False)
    rec = KalmanFilter(model)
    ss = KalmanFilter(model, steady_state=True)
    s_rec = rec.init(np.zeros(3), 5.0 * np.eye(3))
    s_ss = ss.init(np.zeros(3))
    for k in range(3000):
        y = np.array([np.sin(0.01 * k), 0.1]) + 1e-2 * rng.standard_normal(2)
        x_rec, s_rec = rec.step(s_rec, y)
        x_ss, s_ss = ss.step(s_ss, y)
    np.testing.assert_allclose(x_rec, x_ss, atol=1e-9)


def test_batched_models_equal_single_runs():
    rng = np.random.default_rng(2)
    dts = np.array([0.01, 0.02, 0.005])
    F = np.stack([np.array([[1.0, dt], [0.0, 1.0]]) for dt in dts])
    H = np.array([[1.0, 0.0]])
    Q = np.stack([np.diag([1e-6, q]) for q in (1e-3, 4e-3, 1e-4)])
    R = np.array([[[1e-4]], [[1e-3]], [[1e-5]]])
    batched = KalmanFilter(KalmanModel(F, H, Q, R))
    x0 = rng.standard_normal((3, 2))
    ys = rng.standard_normal((50, 3, 1))
    state = batched.init(x0, np.eye(2))
    for y in ys:
        xb, state = batched.step(state, y)
    for i in range(3):
        single = KalmanFilter(KalmanModel(F[i], H, Q[i], R[i]))
        s = single.init(x0[i], np.eye(2))
        for y in ys[:, i]:
            xs, s = single.step(s, y)
        np.testing.assert_allclose(xb[i], xs, rtol=1e-12, atol=1e-14)
    gains = steady_state_gain(F, H, Q, R).K
    for i in range(3):
        np.testing.assert_allclose(gains[i], steady_state_gain(F[i], H, Q[i], R[i]).K, rtol=1e-12)


def test_model_validation_messages():
    F, H = np.eye(2), np.array([[1.0, 0.0]])
    with pytest.raises(ValueError, match="Q must be symmetric"):
        KalmanModel(F, H, np.array([[1.0, 0.1], [0.0, 1.0]]), np.eye(1))
    with pytest.raises(ValueError, match="R must be positive definite"):
        KalmanModel(F, H, np.eye(2), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        KalmanModel(F, H, np.diag([1.0, -1.0]), np.eye(1))
    with pytest.raises(ValueError, match=r"H must have trailing shape \(1, 2\)"):
        KalmanModel(F, np.ones((1, 3)), np.eye(2), np.eye(1))
    with pytest.raises(ValueError, match="must be finite"):
        KalmanModel(F * np.nan, H, np.eye(2), np.eye(1))
    model = KalmanModel(F, H, np.eye(2), np.eye(1))
    with pytest.raises(ValueError, match="no input matrix G"):
        kalman_predict(model, KalmanState(np.zeros(2), np.eye(2)), u=[1.0])
    with_g = KalmanModel(F, H, np.eye(2), np.eye(1), G=np.ones((2, 1)))
    with pytest.raises(ValueError, match="u must be finite"):
        kalman_predict(with_g, KalmanState(np.zeros(2), np.eye(2)), u=[np.nan])
