"""EstimationPipeline: the Feedback protocol from plain sensor samples (no sensors module)."""

import numpy as np
import pytest

from quadlab.constants import STANDARD_GRAVITY
from quadlab.control.base import Feedback, StateEstimate
from quadlab.estimation.attitude import wrap_angle
from quadlab.estimation.defaults import ACCEL_NOISE_VAR, GYRO_NOISE_VAR, POSITION_NOISE_VAR
from quadlab.estimation.pipeline import EstimationPipeline, SensorSamples
from quadlab.estimation.synthetic import EXAMPLE_MAG_FIELD_I
from quadlab.model.rotations import R_BI, euler_rate_matrix_inv

DT = 0.01
N = 3


def _truth(t, translating=True):
    """Analytic flight: position, velocity, acceleration, jerk, Euler angles and body rates.
    Gentle (|a| <= 0.29 m/s²): the attitude filters take the accelerometer as the gravity
    direction, so an acceleration a tilts their reference by about a/g."""
    k = np.arange(N)[:, None] + 1.0
    w = 0.25 * k
    p = np.concatenate((0.5 * np.sin(w * t), 0.5 * np.cos(w * t), 1.0 + 0.1 * np.sin(w * t)), 1)
    v = np.concatenate(
        (0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t), 0.1 * w * np.cos(w * t)), 1
    )
    a = np.concatenate(
        (-0.5 * w**2 * np.sin(w * t), -0.5 * w**2 * np.cos(w * t), -0.1 * w**2 * np.sin(w * t)), 1
    )
    j = np.concatenate(
        (-0.5 * w**3 * np.cos(w * t), 0.5 * w**3 * np.sin(w * t), -0.1 * w**3 * np.cos(w * t)), 1
    )
    eta = np.concatenate((0.15 * np.sin(w * t), -0.1 * np.cos(w * t), 0.3 * np.sin(0.5 * w * t)), 1)
    eta_dot = np.concatenate(
        (0.15 * w * np.cos(w * t), 0.1 * w * np.sin(w * t), 0.15 * w * np.cos(0.5 * w * t)), 1
    )
    rates = (euler_rate_matrix_inv(eta) @ eta_dot[..., None])[..., 0]
    if not translating:  # rotating in place: the accelerometer senses gravity only
        p, v, a, j = np.broadcast_to([0.0, 0.0, 1.0], p.shape), 0 * v, 0 * a, 0 * j
    x = np.concatenate((p, eta, v, rates), axis=1)
    return x, a, j


def _source(drop_position=(), translating=True):
    """Sensor samples at 100 Hz (position) and 200 Hz (IMU) with the thesis noise levels."""

    def source(t, x_true, u_applied, rng):
        imu = {"gyr": [], "acc": [], "mag": []}
        for ts in (t - DT / 2, t):
            x, a, _ = _truth(ts, translating)
            eta = x[:, 3:6]
            f_B = (R_BI(eta) @ (a + [0.0, 0.0, STANDARD_GRAVITY])[..., None])[..., 0]
            m_B = (R_BI(eta) @ np.asarray(EXAMPLE_MAG_FIELD_I)[:, None])[..., 0]
            imu["gyr"].append(x[:, 9:12] + rng.standard_normal((N, 3)) * np.sqrt(GYRO_NOISE_VAR))
            imu["acc"].append(f_B + rng.standard_normal((N, 3)) * np.sqrt(ACCEL_NOISE_VAR))
            imu["mag"].append(m_B + 0.1 * rng.standard_normal((N, 3)))
        pos = x_true[:, :3] + rng.standard_normal((N, 3)) * np.sqrt(POSITION_NOISE_VAR)
        if any(abs(t - td) < DT / 2 for td in drop_position):
            pos = None
        return SensorSamples(position=pos, **{k: np.array(v) for k, v in imu.items()})

    return source


def _run(pipeline, seconds=6.0, seed=0, translating=True):
    rng = np.random.default_rng(seed)
    pipeline.reset(_truth(0.0, translating)[0], rng)
    errs = []
    for k in range(1, int(seconds / DT) + 1):
        t = k * DT
        x, a, j = _truth(t, translating)
        est = pipeline.observe(t, x, np.zeros((N, 4)), rng)
        assert isinstance(est, StateEstimate) and est.x.shape == (N, 12)
        assert np.all(np.isfinite(est.x))
        errs.append((t, est, x, a, j))
    return errs


def _rms(errs, f, t_min=2.0):
    e = np.array([f(est, x, a, j) for t, est, x, a, j in errs if t >= t_min])
    return np.sqrt((e**2).mean(axis=(0, 1)))


@pytest.mark.parametrize("translating", [False, True])
@pytest.mark.parametrize("attitude", ["madgwick", "nonlinear"])
def test_pipeline_tracks_the_state(attitude, translating):
    pipe = EstimationPipeline(_source(translating=translating), attitude=attitude, jerk=True)
    assert isinstance(pipe, Feedback)
    assert pipe.name == f"estimated-{attitude}-jerk"
    errs = _run(pipe, translating=translating)
    pos = _rms(errs, lambda est, x, a, j: est.x[:, 0:3] - x[:, 0:3])
    vel = _rms(errs, lambda est, x, a, j: est.x[:, 6:9] - x[:, 6:9])
    att = _rms(errs, lambda est, x, a, j: wrap_angle(est.x[:, 3:6] - x[:, 3:6]))
    rate = _rms(errs, lambda est, x, a, j: est.x[:, 9:12] - x[:, 9:12])
    acc = _rms(errs, lambda est, x, a, j: est.acc - a)
    jerk = _rms(errs, lambda est, x, a, j: est.jerk - j)
    print(
        f"\n{attitude}, translating={translating}: RMS pos {pos.max():.1e} m,"
        f" vel {vel.max():.1e} m/s, att {att.round(4)} rad, rate {rate.max():.3f} rad/s,"
        f" acc {acc.max():.3f} m/s², jerk {jerk.max():.3f} m/s³"
    )
    assert np.all(pos < 1e-3)
    assert np.all(vel < 0.03)
    # The gyro noise (bias-free here); the nonlinear filter's bias estimate also absorbs some of
    # the acceleration-corrupted tilt when translating.
    assert np.all(rate < (1.5 if translating else 1.2) * np.sqrt(GYRO_NOISE_VAR))
    if translating:
        # Linear acceleration (<= 0.29 m/s²) tilts the accelerometer's gravity reference by
        # up to ~a/g; the acceleration estimate inherits g × that attitude error.
        assert np.all(att < 0.03)
        assert np.all(acc < 0.2)
        assert np.all(jerk < 0.15)
    else:
        assert np.all(att < 2e-3)
        assert np.all(acc < 0.015)
        assert np.all(jerk < 0.1)


def test_pipeline_without_jerk_and_with_position_dropout():
    drops = [1.0 + 0.01 * i for i in range(10)]
    pipe = EstimationPipeline(_source(drop_position=drops), attitude="madgwick", jerk=False)
    errs = _run(pipe, seconds=2.0)
    est = errs[-1][1]
    assert est.acc is None and est.jerk is None
    assert pipe.state.velocity.missed.max() == 0  # recovered after the 10-sample dropout
    during = [e for t, e, *_ in errs if abs(t - 1.05) < 0.001][0]
    assert np.all(np.isfinite(during.x))


def test_pipeline_argument_errors():
    with pytest.raises(ValueError, match="attitude must be 'madgwick' or 'nonlinear'"):
        EstimationPipeline(_source(), attitude="ekf")
    pipe = EstimationPipeline(_source())
    with pytest.raises(RuntimeError, match=r"call reset\(x0, rng\) before observe"):
        pipe.observe(0.0, np.zeros((N, 12)), np.zeros((N, 4)), np.random.default_rng(0))
