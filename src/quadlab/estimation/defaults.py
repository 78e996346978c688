"""Estimator defaults: every number the thesis gives for the filters, once, with its source.

Variances are per axis ``[x, y, z]`` (or body ``[p, q, r]`` / ``[a_x, a_y, a_z]``). The thesis
prints the variance units as m, m·s⁻² and rad·s⁻¹; as variances they are m², (m/s²)² and
(rad/s)².

Values the thesis does not give (the gyro-bias and angle-measurement noise of the nonlinear
attitude filter of Section 6.2.2, the missed-update limit) are marked **assumed**; each is used
only through these names so that one edit changes every consumer.
"""

from __future__ import annotations

import numpy as np

from quadlab.constants import DEFAULT_DT, STANDARD_GRAVITY


def _frozen(a) -> np.ndarray:
    """A read-only float array, so that a default cannot be edited in place by a consumer."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


__all__ = [
    "DEFAULT_DT",
    "IMU_DT",
    "POSITION_NOISE_VAR",
    "ACCEL_NOISE_VAR",
    "GYRO_NOISE_VAR",
    "VELOCITY_KQ",
    "JERK_KQ",
    "MADGWICK_BETA",
    "GYRO_BIAS_CORRELATION_TIME",
    "GYRO_BIAS_INSTABILITY_VAR",
    "GYRO_RATE_RANDOM_WALK_VAR",
    "ANGLE_MEASUREMENT_VAR",
    "MAX_MISSED_UPDATES",
]

#: IMU sampling period, s (the AR.Drone 2.0 IMU board runs at 200 Hz, Section 8.1).
IMU_DT = 0.005

#: Position measurement noise variance [x, y, z], m² (Table 7.27); the velocity filters' ᴷR.
POSITION_NOISE_VAR = _frozen([1.25e-9, 1.51e-9, 1.18e-6])

#: Accelerometer noise variance [a_x, a_y, a_z] (body axes), (m/s²)² (Table 7.28); the jerk
#: filters' ᴷR, applied to the inertial x, y, z axes in that order (near hover R_IB ≈ I).
ACCEL_NOISE_VAR = _frozen([1.87e-5, 3.62e-5, 1.08e-5])

#: Gyroscope noise variance [p, q, r], (rad/s)² (Table 7.29).
GYRO_NOISE_VAR = _frozen([6.54e-4, 2.82e-4, 2.04e-4])

#: ᴷQ of the velocity filters (6.18), one diag(position, velocity) per axis x, y, z
#: (Table 7.30), shape (3, 2, 2); units m² and (m/s)² per step.
VELOCITY_KQ = _frozen(
    [
        np.diag([1e-8, 25e-4]),
        np.diag([1e-8, 25e-4]),
        np.diag([25e-8, 4e-4]),
    ]
)

#: ᴷQ of the jerk filters (6.22), one diag(acceleration, jerk) per axis x, y, z (Table 7.31),
#: shape (3, 2, 2); units (m/s²)² and (m/s³)² per step.
JERK_KQ = _frozen(
    [
        np.diag([1e-6, 9e-4]),
        np.diag([4e-6, 16e-4]),
        np.diag([1e-6, 9e-4]),
    ]
)

#: Madgwick gain β of eq. (6.25) in flight, rad/s (Section 6.2.1; the thesis's flight value).
MADGWICK_BETA = 0.05

#: **Assumed.** Correlation time of the gyro bias-instability state b_ω1 of (6.35), s, per axis
#: (the diagonal of T_BI). A first-order Gauss–Markov process; typical of a MEMS gyro.
GYRO_BIAS_CORRELATION_TIME = _frozen([100.0, 100.0, 100.0])

#: **Assumed.** Stationary variance of the bias-instability state b_ω1, (rad/s)², per axis
#: (σ = 0.005 rad/s ≈ 0.29 °/s, a consumer MEMS gyro's in-run bias variation).
GYRO_BIAS_INSTABILITY_VAR = _frozen(np.full(3, 0.005**2))

#: **Assumed.** Rate-random-walk intensity of the bias state b_ω2, (rad/s)²/s, per axis
#: (σ_rrw = 1e-4 rad/s/√s: b_ω2 wanders by 1e-3 rad/s in 100 s). The same three gyro-bias
#: numbers as the simulated IMU of ``quadlab.sensors.defaults``, so that the gains are optimal
#: for the sensor the simulation has. It sets the filter's slowest error mode (time constant
#: ≈ 700 s at Δt = 0.01 s): an *uncalibrated* constant bias is ~90 % learned in 10 s, ~97 % in
#: 30 s, and the rest slowly; the thesis removes the start-up offset first (Section 8.1), which
#: :meth:`~quadlab.estimation.attitude.NonlinearAttitudeFilter.init` takes as ``b0``.
GYRO_RATE_RANDOM_WALK_VAR = _frozen(np.full(3, 1e-4**2))

#: **Assumed.** Variance of the Euler-angle measurement η_k fed to the filter of (6.35),
#: rad², per axis [φ, θ, ψ]. Roll and pitch are the accelerometer-tilt noise of Table 7.28
#: (σ_a²/g², from f_y for roll and f_x for pitch), inflated ×100 because in flight the
#: accelerometer also senses the vehicle's own acceleration; yaw assumes a heading sensor with
#: σ = 0.01 rad (the thesis gives none).
ANGLE_MEASUREMENT_VAR = _frozen(
    [
        100.0 * ACCEL_NOISE_VAR[1] / STANDARD_GRAVITY**2,
        100.0 * ACCEL_NOISE_VAR[0] / STANDARD_GRAVITY**2,
        0.01**2,
    ]
)

#: **Assumed.** Consecutive missed updates a filter tolerates (prediction only, estimate held);
#: one more raises :class:`~quadlab.estimation.faults.SensorTimeout`. 50 steps is 0.5 s at the
#: 100 Hz position rate, 0.25 s at the 200 Hz IMU rate.
MAX_MISSED_UPDATES = 50
