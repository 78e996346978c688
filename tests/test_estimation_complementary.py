"""Complementary velocity and jerk filters of Section 6.1.1 (Tables 7.27, 7.28, 7.30, 7.31).

Accuracy figures quoted in docs/estimation.md come from ``test_accuracy_on_synthetic_trajectory``:

    OPENBLAS_NUM_THREADS=1 .venv/bin/pytest tests/test_estimation_complementary.py -s -k accuracy
"""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from quadlab.constants import STANDARD_GRAVITY
from quadlab.estimation import (
    body_velocity,
    inertial_acceleration,
    inertial_acceleration_from_body_derivative,
    jerk_filter,
    velocity_filter,
)
from quadlab.estimation.defaults import (
    ACCEL_NOISE_VAR,
    JERK_KQ,
    POSITION_NOISE_VAR,
    VELOCITY_KQ,
)
from quadlab.model.rotations import R_BI, R_IB, euler_rate_matrix_inv

DT = 0.01


def _trajectory(t):
    """A horizontal circle (r = 1 m, 0.5 rad/s) with a vertical oscillation: p, v, a, jerk."""
    r, w, az, wz = 1.0, 0.5, 0.3, 0.8
    c, s = np.cos(w * t), np.sin(w * t)
    cz, sz = np.cos(wz * t), np.sin(wz * t)
    p = np.stack((r * c, r * s, 1.0 + az * sz), -1)
    v = np.stack((-r * w * s, r * w * c, az * wz * cz), -1)
    a = np.stack((-r * w**2 * c, -r * w**2 * s, -az * wz**2 * sz), -1)
    j = np.stack((r * w**3 * s, -r * w**3 * c, -az * wz**3 * cz), -1)
    return p, v, a, j


def test_defaults_are_the_thesis_tables():
    np.testing.assert_array_equal(POSITION_NOISE_VAR, [1.25e-9, 1.51e-9, 1.18e-6])  # Table 7.27
    np.testing.assert_array_equal(ACCEL_NOISE_VAR, [1.87e-5, 3.62e-5, 1.08e-5])  # Table 7.28
    np.testing.assert_array_equal(VELOCITY_KQ[0], np.diag([1e-8, 25e-4]))  # Table 7.30
    np.testing.assert_array_equal(VELOCITY_KQ[2], np.diag([25e-8, 4e-4]))
    np.testing.assert_array_equal(JERK_KQ[1], np.diag([4e-6, 16e-4]))  # Table 7.31
    f = velocity_filter()
    np.testing.assert_array_equal(f.KR, POSITION_NOISE_VAR)
    np.testing.assert_array_equal(jerk_filter().KQ, JERK_KQ)
    with pytest.raises(ValueError, match="read-only"):
        POSITION_NOISE_VAR[0] = 1.0


def test_accuracy_on_synthetic_trajectory():
    """Thesis noise levels on a trajectory with known derivatives; 8 vehicles, 30 s at 100 Hz."""
    rng = np.random.default_rng(20240601)
    n_veh, n_steps = 8, 3000
    t = np.arange(n_steps) * DT
    p, v, a, j = _trajectory(t)
    p_meas = p[:, None] + rng.standard_normal((n_steps, n_veh, 3)) * np.sqrt(POSITION_NOISE_VAR)
    a_meas = a[:, None] + rng.standard_normal((n_steps, n_veh, 3)) * np.sqrt(ACCEL_NOISE_VAR)
    vf, jf = velocity_filter(), jerk_filter()
    sv = vf.init(p_meas[0], np.broadcast_to(v[0], (n_veh, 3)))
    sj = jf.init(a_meas[0], np.broadcast_to(j[0], (n_veh, 3)))
    v_hat = np.empty((n_steps, n_veh, 3))
    j_hat = np.empty((n_steps, n_veh, 3))
    a_hat = np.empty((n_steps, n_veh, 3))
    for k in range(1, n_steps):
        ev, sv = vf.step(sv, p_meas[k])
        ej, sj = jf.step(sj, a_meas[k])
        v_hat[k], j_hat[k], a_hat[k] = ev.rate, ej.rate, ej.value
    keep = slice(100, None)  # after 1 s
    err_v = v_hat[keep] - v[keep, None]
    err_j = j_hat[keep] - j[keep, None]
    err_a = a_hat[keep] - a[keep, None]
    figures = {
        "velocity m/s": err_v,
        "acceleration m/s^2": err_a,
        "jerk m/s^3": err_j,
    }
    for name, e in figures.items():
        mx = np.abs(e).max(axis=(0, 1))
        rms = np.sqrt((e**2).mean(axis=(0, 1)))
        print(f"\n{name:>20}: max |e| x,y,z = {mx.round(4)}, RMS = {rms.round(4)}")
    rms_v = np.sqrt((err_v**2).mean(axis=(0, 1)))
    rms_j = np.sqrt((err_j**2).mean(axis=(0, 1)))
    # Noise floor: x, y ~ √2 σ_p / Δt = 5e-3 m/s; z is 30× noisier (Table 7.27).
    assert np.all(rms_v < [0.007, 0.007, 0.025])
    assert np.all(np.abs(err_v).max(axis=(0, 1)) < [0.035, 0.035, 0.1])
    # Jerk amplitude is 0.125 m/s³ (x, y) and 0.154 m/s³ (z).
    assert np.all(rms_j < [0.045, 0.05, 0.04])
    assert np.all(np.abs(err_j).max(axis=(0, 1)) < [0.2, 0.25, 0.18])
    # No lag bias: the error means are far below the RMS.
    assert np.all(np.abs(err_v.mean(axis=(0, 1))) < 0.05 * rms_v)
    assert np.all(np.abs(err_j.mean(axis=(0, 1))) < 0.05 * rms_j)


@pytest.mark.parametrize("steady_state", [True, False])
def test_constant_velocity_is_tracked_exactly(steady_state):
    vf = velocity_filter(steady_state=steady_state)
    v_true = np.array([[0.05, -0.3, 0.2], [1.0, 0.0, -0.5]])
    p0 = np.array([[0.0, 1.0, 2.0], [-1.0, 0.5, 1.0]])
    state = vf.init(p0)  # starts at zero velocity
    for k in range(1, 1500):
        est, state = vf.step(state, p0 + v_true * k * DT)
    np.testing.assert_allclose(est.rate, v_true, atol=1e-9)
    np.testing.assert_allclose(est.value, p0 + v_true * 1499 * DT, atol=1e-9)


def test_constant_jerk_is_tracked_exactly():
    jf = jerk_filter()
    j_true = np.array([[0.2, -0.1, 0.05]])
    state = jf.init(np.zeros((1, 3)))
    for k in range(1, 1500):
        est, state = jf.step(state, j_true * k * DT)
    np.testing.assert_allclose(est.rate, j_true, atol=1e-9)


def test_constant_acceleration_lag_matches_closed_form():
    """Noise-free constant acceleration: the velocity error converges to
    e = (I − (I − KH)F)⁻¹ (I − KH) w with w = [a Δt²/2, a Δt] (independent closed form)."""
    vf = velocity_filter()
    acc = np.array([0.5, -0.2, 1.0])
    state = vf.init(np.zeros((1, 3)))
    for k in range(1, 3000):
        t = k * DT
        est, state = vf.step(state, (0.5 * acc * t**2)[None])
    F = np.array([[1.0, DT], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    for axis in range(3):
        K = vf.gain[axis][:, None]
        w = acc[axis] * np.array([0.5 * DT**2, DT])
        A = (np.eye(2) - K @ H) @ F
        e = np.linalg.solve(np.eye(2) - A, (np.eye(2) - K @ H) @ w)
        v_true = acc[axis] * 2999 * DT
        np.testing.assert_allclose(v_true - est.rate[0, axis], e[1], rtol=1e-6, atol=1e-12)


def test_noise_only_variance_matches_lyapunov_prediction():
    """Measurement noise alone: the velocity-estimate variance is Σ[1,1] of
    Σ = A Σ Aᵀ + K R Kᵀ, A = (I − KH)F (the steady-state filter driven by white noise)."""
    rng = np.random.default_rng(3)
    vf = velocity_filter()
    n_veh, n_steps = 256, 1200
    state = vf.init(np.zeros((n_veh, 3)))
    sigma = np.sqrt(POSITION_NOISE_VAR)
    rates = []
    for k in range(n_steps):
        est, state = vf.step(state, rng.standard_normal((n_veh, 3)) * sigma)
        if k >= 200:
            rates.append(est.rate)
    var_emp = np.var(np.array(rates), axis=(0, 1))
    F = np.array([[1.0, DT], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    for axis in range(3):
        K = vf.gain[axis][:, None]
        A = (np.eye(2) - K @ H) @ F
        S = solve_discrete_lyapunov(A, K @ K.T * POSITION_NOISE_VAR[axis])
        np.testing.assert_allclose(var_emp[axis], S[1, 1], rtol=0.05)


def test_body_velocity_is_eq_6_20():
    rng = np.random.default_rng(4)
    eta = rng.uniform(-1.0, 1.0, (20, 3))
    v_I = rng.standard_normal((20, 3))
    v_B = body_velocity(v_I, eta)
    np.testing.assert_allclose(v_B, (R_BI(eta) @ v_I[..., None])[..., 0], atol=1e-15)
    np.testing.assert_allclose((R_IB(eta) @ v_B[..., None])[..., 0], v_I, atol=1e-14)


def _attitude(t):
    eta = np.stack((0.2 * np.sin(t), 0.15 * np.cos(0.7 * t), 0.5 * t), -1)
    eta_dot = np.stack((0.2 * np.cos(t), -0.105 * np.sin(0.7 * t), 0.5 + 0 * t), -1)
    w_B = (euler_rate_matrix_inv(eta) @ eta_dot[..., None])[..., 0]
    return eta, w_B


def test_inertial_acceleration_from_specific_force():
    t = np.linspace(0.0, 10.0, 101)
    _, v, a, _ = _trajectory(t)
    eta, _ = _attitude(t)
    f_B = (R_BI(eta) @ (a + [0.0, 0.0, STANDARD_GRAVITY])[..., None])[..., 0]
    np.testing.assert_allclose(inertial_acceleration(f_B, eta), a, atol=1e-13)
    # Static and level: the accelerometer reads +g up, and the inertial acceleration is zero.
    np.testing.assert_allclose(
        inertial_acceleration([[0.0, 0.0, STANDARD_GRAVITY]], [[0.0, 0.0, 0.3]]), 0.0, atol=1e-15
    )


def test_eq_6_21_holds_for_the_derivative_of_body_velocity():
    """(6.21) R_IB(ᴮa + ω × ᴮv) = a_I when ᴮa = d/dt(R_BI v_I) (central differences, h = 1e-5)."""
    t = np.linspace(0.5, 10.0, 50)
    h = 1e-5
    _, v, a, _ = _trajectory(t)
    eta, w_B = _attitude(t)

    def v_body(tt):
        return body_velocity(_trajectory(tt)[1], _attitude(tt)[0])

    vdot_B = (v_body(t + h) - v_body(t - h)) / (2 * h)
    a_621 = inertial_acceleration_from_body_derivative(vdot_B, w_B, body_velocity(v, eta), eta)
    np.testing.assert_allclose(a_621, a, atol=1e-8)
    # Without the ω × v term it is wrong by |ω||v| ~ 0.25 m/s² on this trajectory.
    naive = (R_IB(eta) @ vdot_B[..., None])[..., 0]
    assert np.max(np.abs(naive - a)) > 0.1


def test_input_shape_errors():
    vf = velocity_filter()
    with pytest.raises(ValueError, match=r"y0 must have shape \(N, 3\)"):
        vf.init(np.zeros(3))
    state = vf.init(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"position must have shape \(N, 3\)"):
        vf.step(state, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"KQ must have shape \(3, 2, 2\)"):
        velocity_filter(KQ=np.eye(2))
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        velocity_filter(0.0)
