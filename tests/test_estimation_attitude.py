"""Nonlinear attitude filter (6.35): gain design, exact LTI error dynamics, bias estimation.

Accuracy figures quoted in docs/estimation.md:

    OPENBLAS_NUM_THREADS=1 .venv/bin/pytest tests/test_estimation_attitude.py -s \
        -k "biased or drifting or tumbling"
"""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from quadlab.estimation import (
    AttitudeNoise,
    NonlinearAttitudeFilter,
    attitude_filter_gains,
    attitude_filter_system,
    euler_from_accel_mag,
    wrap_angle,
)
from quadlab.estimation.defaults import ACCEL_NOISE_VAR, GYRO_NOISE_VAR
from quadlab.estimation.synthetic import imu_readings
from quadlab.model.quaternion import quat_from_euler
from quadlab.model.rotations import euler_rate_matrix, euler_rate_matrix_inv

DT = 0.01


def _error_cov(A, C, Q, R, K):
    """Steady covariance of the predictor error e⁺ = (A − K C) e + w − K v, for any gain K."""
    Acl = A - K @ C
    return solve_discrete_lyapunov(Acl, Q + K @ R @ K.T)


def test_gains_are_the_optimal_steady_state_predictor_gains():
    noise = AttitudeNoise()
    gains = attitude_filter_gains(DT, noise)
    A, C, Q, R = attitude_filter_system(DT, noise)
    assert np.all(np.abs(gains.poles) < 1.0)
    rng = np.random.default_rng(0)
    for axis in range(3):
        K = np.array([[gains.K1[axis]], [gains.K2[axis]], [gains.K3[axis]]])
        P = _error_cov(A[axis], C, Q[axis], R[axis], K)
        # The gain's error covariance is the DARE solution ...
        np.testing.assert_allclose(P, gains.P_prior[axis], rtol=1e-6, atol=1e-14)
        # ... and every perturbed (still stabilising) gain does worse.
        for _ in range(20):
            dK = K * (1.0 + 0.05 * rng.standard_normal(K.shape))
            if np.max(np.abs(np.linalg.eigvals(A[axis] - dK @ C))) >= 1.0:
                continue
            assert np.trace(_error_cov(A[axis], C, Q[axis], R[axis], dK)) > np.trace(P)


def test_gains_follow_the_noise_model():
    base = attitude_filter_gains(DT)
    trust_gyro_less = attitude_filter_gains(DT, AttitudeNoise(gyro_var=4.0 * GYRO_NOISE_VAR))
    assert np.all(trust_gyro_less.K1 > base.K1)
    with pytest.raises(ValueError, match="correlation_time must be > 0"):
        AttitudeNoise(correlation_time=0.0)
    with pytest.raises(ValueError, match="smaller than every correlation time"):
        attitude_filter_gains(1.0, AttitudeNoise(correlation_time=0.5))


def test_transformed_error_dynamics_are_exactly_lti_during_large_maneuvers():
    """Noise-free truth discretised as the filter's model, η_{k+1} = η_k + Δt T(η_k)(ω_k − b):
    ẽ_k = T⁻¹(η_{k-1})(η_k − η̂_k) and b̃ = b̂ − b obey the LTI recursion of the module docstring
    at any attitude (here |φ|, |θ| beyond 0.8 rad): the Lyapunov transformation of Section 6.2.2.
    """
    f = NonlinearAttitudeFilter(DT, max_missed=None)
    g = f.gains
    tau = f.noise.correlation_time
    n_veh, n_steps = 3, 1500
    t = np.arange(n_steps) * DT
    # Euler rates of a large, bounded maneuver; the body rates that produce them at the truth.
    amp = np.array([[0.9, 0.8, 2.0], [0.6, 1.0, 1.0], [1.0, 0.5, 3.0]])
    freq = np.array([0.8, 0.6, 0.3])
    eta_dot = amp * freq * np.cos(np.outer(t, freq))[:, None]
    b1_true = np.array([[0.02, -0.01, 0.005]] * n_veh)
    b2_true = np.array([[-0.01, 0.015, 0.02]] * n_veh)
    eta = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    state = f.init(eta + [0.05, -0.04, 0.1])
    eta_hat = state.eta
    z = None
    peak = np.zeros(2)
    for k in range(n_steps):
        e_t = (euler_rate_matrix_inv(state.eta_prev) @ wrap_angle(eta - state.eta)[..., None])[
            ..., 0
        ]
        beta1 = state.b1 - b1_true
        beta2 = state.b2 - b2_true
        if z is None:
            z = (e_t, beta1, beta2)
        else:
            np.testing.assert_allclose(e_t, z[0], atol=1e-12)
            np.testing.assert_allclose(beta1, z[1], atol=1e-12)
            np.testing.assert_allclose(beta2, z[2], atol=1e-12)
        peak = np.maximum(peak, np.abs(eta[:, :2]).max(axis=0))
        w = (euler_rate_matrix_inv(eta) @ eta_dot[k][..., None])[..., 0]
        gyr = w + b1_true + b2_true
        _, state = f.step(state, gyr, wrap_angle(eta))
        # Truth and the LTI error recursion, one step.
        eta = eta + DT * (euler_rate_matrix(eta) @ w[..., None])[..., 0]
        b1_true = (1.0 - DT / tau) * b1_true
        z = (
            (1.0 - g.K1) * z[0] + DT * (z[1] + z[2]),
            (1.0 - DT / tau) * z[1] + g.K2 * z[0],
            z[2] + g.K3 * z[0],
        )
        eta_hat = state.eta
    assert np.all(np.isfinite(eta_hat))
    print(f"\npeak |φ|, |θ| = {peak.round(2)} rad")
    assert np.all(peak > 0.79) and peak[1] < 1.2  # large angles, clear of the singularity
    # And the recursion is stable: the error has decayed.
    assert np.max(np.abs(z[0])) < 1e-3


def test_euler_from_accel_mag_recovers_the_attitude():
    rng = np.random.default_rng(1)
    eta = np.column_stack(
        (rng.uniform(-1.2, 1.2, 200), rng.uniform(-1.2, 1.2, 200), rng.uniform(-3.1, 3.1, 200))
    )
    q = quat_from_euler(eta)
    imu = imu_readings(q[None], np.zeros((1, 200, 3)), rng)
    np.testing.assert_allclose(euler_from_accel_mag(imu.acc[0], imu.mag[0]), eta, atol=1e-12)
    assert np.all(np.isnan(euler_from_accel_mag(imu.acc[0])[:, 2]))


def _run_static(bias, n_steps, seed, noise_scale=1.0):
    rng = np.random.default_rng(seed)
    n_veh = bias.shape[-2]
    eta_true = np.column_stack(
        (rng.uniform(-0.3, 0.3, n_veh), rng.uniform(-0.3, 0.3, n_veh), rng.uniform(-3, 3, n_veh))
    )
    q = np.broadcast_to(quat_from_euler(eta_true), (n_steps, n_veh, 4))
    imu = imu_readings(
        q,
        np.zeros((n_steps, n_veh, 3)),
        rng,
        gyro_bias=bias,
        gyro_var=GYRO_NOISE_VAR * noise_scale,
        accel_var=ACCEL_NOISE_VAR * noise_scale,
        mag_var=0.05 * noise_scale,
    )
    meas = euler_from_accel_mag(imu.acc, imu.mag)
    f = NonlinearAttitudeFilter(DT)
    state = f.init(meas[0])
    bias_hat = np.empty((n_steps, n_veh, 3))
    eta_hat = np.empty((n_steps, n_veh, 3))
    for k in range(n_steps):
        est, state = f.step(state, imu.gyr[k], meas[k])
        bias_hat[k], eta_hat[k] = est.bias, est.eta
    return eta_true, eta_hat, bias_hat, state


def test_stationary_biased_gyro_bias_converges():
    """Static vehicles, constant gyro biases up to 0.02 rad/s (≈ 1.1 °/s, four times the modelled
    bias instability), not calibrated out at start, thesis noise levels."""
    rng = np.random.default_rng(2)
    bias = rng.uniform(-0.02, 0.02, (6, 3))
    eta_true, eta_hat, bias_hat, state = _run_static(bias, 3000, seed=3)
    last = slice(2000, None)  # 20-30 s
    bias_err = bias_hat[last].mean(axis=0) - bias
    att_err = wrap_angle(eta_hat[last] - eta_true)
    rms_att = np.sqrt((att_err**2).mean(axis=(0, 1)))
    print(
        f"\nstatic, |b| <= 0.02 rad/s: mean bias error (20-30 s) max = {np.abs(bias_err).max():.1e}"
        f" rad/s; attitude RMS φ, θ, ψ = {rms_att.round(5)} rad, max |e| = "
        f"{np.abs(att_err).max():.1e} rad"
    )
    assert np.all(np.abs(bias_err) < 1.5e-3)
    assert np.all(rms_att < 2e-3)
    # The estimate is the sum of the two bias states.
    np.testing.assert_allclose(state.b1 + state.b2, bias_hat[-1], atol=1e-15)


def test_drifting_bias_is_tracked():
    """The bias model of (6.35) itself: Gauss–Markov b_ω1 (σ = 5 mrad/s, τ = 100 s) plus a rate
    random walk b_ω2, sampled exactly; 60 s, thesis noise."""
    rng = np.random.default_rng(7)
    n_veh, n_steps = 6, 6000
    a = np.exp(-DT / 100.0)
    b1 = 0.005 * rng.standard_normal((n_veh, 3))
    b2 = np.zeros((n_veh, 3))
    bias = np.empty((n_steps, n_veh, 3))
    for k in range(n_steps):
        bias[k] = b1 + b2
        b1 = a * b1 + 0.005 * np.sqrt(1 - a * a) * rng.standard_normal((n_veh, 3))
        b2 = b2 + 1e-4 * np.sqrt(DT) * rng.standard_normal((n_veh, 3))
    _, _, bias_hat, _ = _run_static(bias, n_steps, seed=8)
    after = slice(1000, None)
    rms_err = np.sqrt(((bias_hat[after] - bias[after]) ** 2).mean(axis=(0, 1)))
    rms_bias = np.sqrt((bias[after] ** 2).mean(axis=(0, 1)))
    print(f"\ndrifting bias: RMS error {rms_err.round(5)} rad/s vs RMS bias {rms_bias.round(5)}")
    assert np.all(rms_err < 2e-3)
    assert np.all(rms_err < 0.4 * rms_bias)


def test_noise_free_bias_converges_to_the_true_bias():
    """Uncalibrated constant bias, no noise: fast first, then the slow mode of the design."""
    bias = np.array([[0.03, -0.02, 0.01], [-0.04, 0.0, 0.05]])
    _, eta_hat, bias_hat, _ = _run_static(bias, 3000, seed=4, noise_scale=0.0)
    err = np.abs(bias_hat - bias).max(axis=(1, 2))
    assert err[999] < 0.12 * 0.05  # 10 s: within 12 % of the largest bias
    assert err[-1] < 0.04 * 0.05  # 30 s: within 4 %
    assert np.all(np.diff(err[1000:]) <= 1e-12)  # and still shrinking
    # With the start-up offset removed (b0, Section 8.1) there is nothing left to learn.
    f = NonlinearAttitudeFilter(DT)
    s = f.init(np.zeros((2, 3)), b0=bias)
    for _ in range(100):
        est, s = f.step(s, bias, np.zeros((2, 3)))
    np.testing.assert_allclose(est.bias, bias, atol=1e-15)


def test_tumbling_vehicle_attitude_error_stays_small():
    """Large attitude changes (truth in continuous time, not the filter's discretisation), gyros
    biased, thesis noise, attitude measured from a (non-accelerating) accelerometer and a
    magnetometer."""
    rng = np.random.default_rng(5)
    n_veh, n_steps = 4, 2000
    t = np.arange(n_steps) * DT
    amp = rng.uniform(0.3, 0.7, (n_veh, 3)) * [1.0, 1.0, 3.0]
    freq = rng.uniform(0.3, 1.0, (n_veh, 3))
    eta_true = amp * np.sin(freq * t[:, None, None])
    eta_dot = amp * freq * np.cos(freq * t[:, None, None])
    w_B = (euler_rate_matrix_inv(eta_true) @ eta_dot[..., None])[..., 0]
    bias = rng.uniform(-0.03, 0.03, (n_veh, 3))
    imu = imu_readings(
        quat_from_euler(eta_true),
        w_B,
        rng,
        gyro_bias=bias,
        gyro_var=GYRO_NOISE_VAR,
        accel_var=ACCEL_NOISE_VAR,
        mag_var=0.05,
    )
    meas = euler_from_accel_mag(imu.acc, imu.mag)
    f = NonlinearAttitudeFilter(DT)
    state = f.init(meas[0])
    err, rate_err = [], []
    for k in range(n_steps - 1):
        est, state = f.step(state, imu.gyr[k], meas[k])
        err.append(wrap_angle(est.eta - eta_true[k + 1]))  # est.eta is η̂_{k+1}
        rate_err.append(est.rate - w_B[k])
    err = np.array(err)[500:]
    rate_err = np.array(rate_err)[500:]
    rms = np.sqrt((err**2).mean(axis=(0, 1)))
    rms_rate = np.sqrt((rate_err**2).mean(axis=(0, 1)))
    print(
        f"\ntumbling: attitude RMS φ, θ, ψ = {rms.round(4)} rad, max {np.abs(err).max():.4f};"
        f" bias-corrected rate RMS = {rms_rate.round(4)} rad/s"
    )
    assert np.all(rms < 3e-3)
    # The corrected rate is the gyro noise (σ ≈ 0.014-0.026 rad/s) plus a small bias residual.
    assert np.all(rms_rate < 1.1 * np.sqrt(GYRO_NOISE_VAR))
