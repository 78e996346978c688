"""Madgwick filter (6.24)–(6.34) against ``ahrs.filters.Madgwick`` and against known attitudes.

ahrs conventions (checked in its source, ahrs 0.4): scalar-first Hamilton quaternions, ``q`` the
sensor-to-earth rotation (``f = q* d q − s``), gravity reference ``[0, 0, 1]`` against the
normalised accelerometer. Ours are the same (z-up frame, accelerometer = specific force), so the
same arrays go into both: no mapping. Its one special case — a gyro sample of exactly zero norm
returns ``q`` unchanged — never occurs in a noisy stream.
"""

import numpy as np
import pytest
from ahrs.filters import Madgwick as AhrsMadgwick

from quadlab.estimation import MadgwickFilter, madgwick_update
from quadlab.estimation.defaults import ACCEL_NOISE_VAR, GYRO_NOISE_VAR, MADGWICK_BETA
from quadlab.estimation.synthetic import imu_readings, integrate_body_rates
from quadlab.model.quaternion import quat_conjugate, quat_from_euler, quat_multiply

DT = 0.005  # 200 Hz IMU


def _stream(n_veh, n_steps, seed):
    """Tumbling vehicles: smooth body rates up to ~1 rad/s, thesis gyro/accel noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * DT
    phase = rng.uniform(0, 2 * np.pi, (n_veh, 3))
    amp = rng.uniform(0.3, 1.0, (n_veh, 3))
    w_B = amp * np.sin(0.7 * t[:, None, None] + phase)
    eta0 = rng.uniform(-0.5, 0.5, (n_veh, 3))
    q = integrate_body_rates(quat_from_euler(eta0), w_B, DT)[:-1]
    imu = imu_readings(q, w_B, rng, gyro_var=GYRO_NOISE_VAR, accel_var=ACCEL_NOISE_VAR, mag_var=0.2)
    return q, imu


@pytest.mark.parametrize("use_mag", [False, True])
def test_agrees_with_ahrs(use_mag):
    n_veh, n_steps = 3, 1500
    q_true, imu = _stream(n_veh, n_steps, seed=11)
    beta = MADGWICK_BETA
    ref = AhrsMadgwick(gain=beta, Dt=DT)
    q_ref = np.tile([1.0, 0.0, 0.0, 0.0], (n_veh, 1))  # thesis start, Section 6.2.1
    q_ours = q_ref.copy()
    worst = 0.0
    for k in range(n_steps):
        mag = imu.mag[k] if use_mag else None
        q_ours = madgwick_update(q_ours, imu.gyr[k], imu.acc[k], mag, beta, DT)
        for i in range(n_veh):
            if use_mag:
                q_ref[i] = ref.updateMARG(q_ref[i], imu.gyr[k, i], imu.acc[k, i], imu.mag[k, i])
            else:
                q_ref[i] = ref.updateIMU(q_ref[i], imu.gyr[k, i], imu.acc[k, i])
        worst = max(worst, np.max(np.abs(q_ours - q_ref)))
    assert worst < 1e-6
    print(f"\nmax |q_ours - q_ahrs| over {n_steps} steps (mag={use_mag}): {worst:.2e}")


def _angle_error(q, q_true):
    """Rotation angle of q_true* ⊗ q, rad."""
    d = quat_multiply(quat_conjugate(q_true), q)
    return 2.0 * np.arccos(np.clip(np.abs(d[..., 0]), 0.0, 1.0))


def test_marg_converges_to_the_true_attitude_in_our_frame():
    """Static vehicles at known attitudes, inertial x = magnetic north: the estimate converges to
    q(η) of quadlab.model.quaternion (so R(q) = R_IB), from the thesis start [1, 0, 0, 0]."""
    rng = np.random.default_rng(5)
    eta = np.array([[0.3, -0.2, 1.0], [-0.4, 0.1, -2.5], [0.0, 0.0, 0.0], [0.2, 0.5, 3.0]])
    q_true = quat_from_euler(eta)
    n_steps = 4000  # 20 s: β = 0.5 for a fast pull-in, then the flight value
    imu = imu_readings(
        np.broadcast_to(q_true, (n_steps, 4, 4)),
        np.zeros((n_steps, 4, 3)),
        rng,
        gyro_var=GYRO_NOISE_VAR,
        accel_var=ACCEL_NOISE_VAR,
    )
    f_fast = MadgwickFilter(beta=0.5, dt=DT, use_mag=True)
    f = MadgwickFilter(beta=MADGWICK_BETA, dt=DT, use_mag=True)
    s = f.init(np.tile([1.0, 0.0, 0.0, 0.0], (4, 1)))
    for k in range(n_steps):
        q, s = (f_fast if k < 2000 else f).step(s, imu.gyr[k], imu.acc[k], imu.mag[k])
    assert np.all(_angle_error(q, q_true) < 0.02)


def test_imu_form_recovers_roll_and_pitch():
    rng = np.random.default_rng(6)
    eta = np.array([[0.3, -0.2, 0.0], [-0.4, 0.25, 0.0]])
    q_true = quat_from_euler(eta)
    n_steps = 2000
    imu = imu_readings(np.broadcast_to(q_true, (n_steps, 2, 4)), np.zeros((n_steps, 2, 3)), rng)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    for k in range(n_steps):
        # A normalised-gradient step of fixed size β Δt chatters around the minimum with that
        # amplitude: pull in with β = 0.5, finish with the flight value (β Δt = 2.5e-4 rad).
        beta = 0.5 if k < 1000 else MADGWICK_BETA
        q = madgwick_update(q, imu.gyr[k], imu.acc[k], None, beta, DT)
    # Gravity direction in the body frame is reproduced (roll and pitch; yaw unobservable).
    g_est = quat_multiply(quat_multiply(quat_conjugate(q), [0, 0, 0, 1.0]), q)[:, 1:]
    g_true = quat_multiply(quat_multiply(quat_conjugate(q_true), [0, 0, 0, 1.0]), q_true)[:, 1:]
    np.testing.assert_allclose(g_est, g_true, atol=1e-3)


def test_units_do_not_matter_and_batches_match_single_rows():
    _, imu = _stream(4, 50, seed=2)
    q = quat_from_euler(np.array([[0.1, 0.2, 0.3]] * 4))
    k = 10
    out = madgwick_update(q, imu.gyr[k], imu.acc[k], imu.mag[k], 0.05, DT)
    scaled = madgwick_update(q, imu.gyr[k], imu.acc[k] / 9.8, imu.mag[k] * 1e3, 0.05, DT)
    np.testing.assert_allclose(out, scaled, atol=1e-15)
    for i in range(4):
        single = madgwick_update(q[i], imu.gyr[k, i], imu.acc[k, i], imu.mag[k, i], 0.05, DT)
        np.testing.assert_allclose(out[i], single, atol=1e-15)
    assert out.shape == (4, 4)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-15)


def test_invalid_rows_fall_back_per_row():
    _, imu = _stream(3, 5, seed=3)
    q = quat_from_euler(np.array([[0.1, 0.2, 0.3], [0.0, -0.1, 1.0], [0.3, 0.0, -1.0]]))
    g, a, m = imu.gyr[0].copy(), imu.acc[0].copy(), imu.mag[0].copy()
    g[0] = np.nan  # row 0: no gyro -> unchanged
    a[1] = np.nan  # row 1: no accelerometer -> gyro integration only (β = 0)
    m[2] = 0.0  # row 2: no magnetometer -> IMU form
    out = madgwick_update(q, g, a, m, 0.05, DT)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[0], q[0])
    np.testing.assert_allclose(
        out[1], madgwick_update(q[1], g[1], imu.acc[0, 1], None, 0.0, DT), atol=1e-15
    )
    np.testing.assert_allclose(
        out[2], madgwick_update(q[2], g[2], a[2], None, 0.05, DT), atol=1e-15
    )


def test_argument_errors():
    q = np.array([1.0, 0, 0, 0])
    with pytest.raises(ValueError, match="beta must be finite and >= 0"):
        madgwick_update(q, [0.1, 0, 0], [0, 0, 1.0], None, -1.0, DT)
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        madgwick_update(q, [0.1, 0, 0], [0, 0, 1.0], None, 0.05, 0.0)
    with pytest.raises(ValueError, match=r"acc must have shape \(\.\.\., 3\)"):
        madgwick_update(q, [0.1, 0, 0], [0, 1.0], None, 0.05, DT)
    with pytest.raises(ValueError, match="use_mag=False: pass mag=None"):
        f = MadgwickFilter()
        f.step(f.init(q[None]), [[0.1, 0, 0]], [[0, 0, 1.0]], [[1.0, 0, 0]])
