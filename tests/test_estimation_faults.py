"""Sensor faults: NaN or absent samples hold the prediction, are counted, and time out loudly."""

import numpy as np
import pytest

from quadlab.estimation import (
    KalmanFilter,
    KalmanModel,
    MadgwickFilter,
    NonlinearAttitudeFilter,
    SensorTimeout,
    kalman_predict,
    kalman_update,
    velocity_filter,
)
from quadlab.model.quaternion import quat_from_euler


def _kf(max_missed=3):
    F = np.array([[1.0, 0.01], [0.0, 1.0]])
    model = KalmanModel(F, np.array([[1.0, 0.0]]), np.diag([1e-6, 1e-3]), np.array([[1e-4]]))
    return KalmanFilter(model, max_missed=max_missed, sensor="position")


def test_nan_row_keeps_its_prediction_and_other_rows_update():
    kf = _kf()
    state = kf.init(np.array([[0.0, 1.0], [2.0, -1.0], [1.0, 0.0]]), np.eye(2))
    y = np.array([[0.02], [np.nan], [1.5]])
    x, new = kf.step(state, y)
    prior = kalman_predict(kf.model, state)
    np.testing.assert_array_equal(x[1], prior.x[1])  # held: prediction only
    np.testing.assert_array_equal(new.P[1], prior.P[1])
    updated = kalman_update(kf.model, prior, np.array([[0.02], [0.0], [1.5]]))
    np.testing.assert_array_equal(x[[0, 2]], updated.x[[0, 2]])
    np.testing.assert_array_equal(new.missed, [0, 1, 0])
    assert np.all(np.isfinite(new.x)) and np.all(np.isfinite(new.P))


def test_absent_measurement_is_prediction_only_and_counter_resets():
    kf = _kf(max_missed=5)
    state = kf.init(np.array([[0.0, 1.0], [0.0, 2.0]]), np.eye(2))
    for k in range(1, 4):
        x, state = kf.step(state, None)
        np.testing.assert_allclose(x[:, 0], [0.01 * k, 0.02 * k], atol=1e-15)  # coasting
        np.testing.assert_array_equal(state.missed, [k, k])
    _, state = kf.step(state, np.array([[0.04], [np.inf]]))
    np.testing.assert_array_equal(state.missed, [0, 4])


def test_timeout_after_max_missed_consecutive_updates():
    kf = _kf(max_missed=3)
    state = kf.init(np.zeros((2, 2)))
    for _ in range(3):  # exactly max_missed misses are tolerated
        _, state = kf.step(state, np.array([[0.0], [np.nan]]))
    with pytest.raises(SensorTimeout, match=r"position: 4 consecutive missed updates") as info:
        kf.step(state, np.array([[0.0], [np.nan]]))
    assert info.value.rows == (1,)
    assert info.value.max_missed == 3
    # No limit: never raises.
    unlimited = _kf(max_missed=None)
    s = unlimited.init(np.zeros((1, 2)))
    for _ in range(200):
        x, s = unlimited.step(s, None)
    assert s.missed[0] == 200 and np.all(np.isfinite(x))


def test_invalid_max_missed_is_rejected():
    with pytest.raises(ValueError, match="max_missed must be >= 0"):
        _kf(max_missed=-1)
    with pytest.raises(ValueError, match="max_missed must be a non-negative int or None"):
        _kf(max_missed=2.5)


def test_velocity_filter_per_axis_dropout_and_recovery():
    vf = velocity_filter(max_missed=20)
    v_true = np.array([[0.3, -0.2, 0.1]])
    state = vf.init(np.zeros((1, 3)), v_true)
    for k in range(1, 100):
        p = v_true * k * 0.01
        if 40 <= k < 55:
            p = p.copy()
            p[0, 2] = np.nan  # the altitude sensor drops out for 15 samples
        est, state = vf.step(state, p)
        assert np.all(np.isfinite(est.value)) and np.all(np.isfinite(est.rate))
        if 40 <= k < 55:
            assert state.missed[0, 2] == k - 39 and state.missed[0, 0] == 0
            np.testing.assert_allclose(est.rate[0, 2], 0.1, atol=1e-9)  # holds the rate
    np.testing.assert_allclose(est.rate, v_true, atol=1e-9)
    np.testing.assert_array_equal(state.missed, 0)
    with pytest.raises(SensorTimeout, match=r"batch index \(0, 2\)"):
        for _ in range(21):
            _, state = vf.step(state, np.array([[0.0, 0.0, np.nan]]))


def test_madgwick_filter_holds_gyro_counts_and_times_out():
    f = MadgwickFilter(dt=0.005, use_mag=True, max_missed=2)
    q0 = quat_from_euler(np.array([[0.1, -0.1, 0.5], [0.0, 0.0, 0.0]]))
    s = f.init(q0)
    gyr = np.array([[0.1, 0.2, -0.1], [0.0, 0.05, 0.0]])
    acc = np.array([[0.0, 0.0, 9.8], [0.0, 0.0, 9.8]])
    mag = np.array([[20.0, 0.0, -40.0], [20.0, 0.0, -40.0]])
    q1, s1 = f.step(s, gyr, acc, mag)
    # Row 0 loses its gyro: the last valid rate is held, the step counts as missed.
    q2, s2 = f.step(s1, np.array([[np.nan] * 3, gyr[1]]), acc, mag)
    q2_ref, _ = f.step(s1, gyr, acc, mag)
    np.testing.assert_allclose(q2[0], q2_ref[0], atol=1e-15)
    np.testing.assert_array_equal(s2.missed, [1, 0])
    # Nothing at all arrives: gyro held, no correction; still finite.
    q3, s3 = f.step(s2, None, None, None)
    assert np.all(np.isfinite(q3))
    np.testing.assert_array_equal(s3.missed, [2, 1])
    with pytest.raises(SensorTimeout, match=r"IMU: 3 consecutive missed updates"):
        f.step(s3, None, acc, mag)


def test_attitude_filter_prediction_only_without_measurement():
    f = NonlinearAttitudeFilter(0.01, max_missed=5)
    eta0 = np.array([[0.1, 0.05, 1.0]])
    s = f.init(eta0, b0=[[0.01, 0.0, 0.0]])
    gyr = np.array([[0.21, 0.0, 0.0]])
    est, s1 = f.step(s, gyr, np.array([[np.nan, 0.05, 1.0]]))
    # No correction: η̂ moves by Δt T(η̂)(ω − b̂) and the biases only propagate.
    T = np.array([[1.0, np.sin(0.1) * np.tan(0.05), np.cos(0.1) * np.tan(0.05)]])
    np.testing.assert_allclose(est.eta[0, 0], 0.1 + 0.01 * (T @ (gyr - [0.01, 0, 0]).T)[0, 0])
    np.testing.assert_allclose(s1.b2, s.b2, atol=0)
    np.testing.assert_array_equal(s1.missed, [1])
    for _ in range(4):
        est, s1 = f.step(s1, None, None)
        assert np.all(np.isfinite(est.eta))
    with pytest.raises(SensorTimeout, match="attitude: 6 consecutive"):
        f.step(s1, gyr, None)
    # A valid step resets the count.
    _, s2 = f.step(s1, gyr, eta0)
    np.testing.assert_array_equal(s2.missed, [0])
