"""Sensors → filters → :class:`~quadlab.control.base.StateEstimate` (estimation in Fig. 7.1).

:class:`EstimationPipeline` implements the :class:`~quadlab.control.base.Feedback` protocol. It
does not model sensors: a *source* callable (for instance a wrapper over :mod:`quadlab.sensors`,
or a flight adapter) returns the samples of one control period as plain arrays in a
:class:`SensorSamples`, and the pipeline runs the filters of Chapter 6 on them:

================  ======================================  ========================================
state             filter                                  samples used
================  ======================================  ========================================
x, y, z           velocity filter value (6.15)–(6.19)     ``position`` (mocap, 100 Hz)
ẋ, ẏ, ż           velocity filter rate                    ``position``
φ, θ, ψ           Madgwick (6.24)–(6.34) or (6.35)        ``gyr``, ``acc``, ``mag`` (or ``yaw``)
p, q, r           last gyro sample (minus the bias         ``gyr``
                  estimate of (6.35) when that filter
                  is used)
ẍ, ÿ, z̈           jerk filter value (6.21)–(6.23)         ``acc`` and the attitude estimate
x⁽³⁾, y⁽³⁾, z⁽³⁾  jerk filter rate                        ``acc`` and the attitude estimate
================  ======================================  ========================================

What each architecture needs (:data:`quadlab.constants.ARCHITECTURES`):

* ``lqr-single``, ``lqr-cascade``, ``fl-static``, ``fl-static-noint``: the 12-state ``x`` only
  (``jerk=False`` is enough);
* ``fl-dynamic`` and ``fl-cascade``: also ``acc`` and ``jerk`` (the states ẍ, x⁽³⁾ … of the
  dynamic extension, eq. (5.29)): build the pipeline with ``jerk=True``.

Timing: :meth:`EstimationPipeline.observe` runs once per control period ``dt`` (0.01 s). The IMU
runs ``imu_per_period`` times faster (2 at 200 Hz); the attitude filter steps once per IMU sample,
the velocity and jerk filters once per period (the jerk filter takes the period's latest valid
accelerometer sample, rotated with the attitude estimate of that instant).

Faults: every filter follows :mod:`quadlab.estimation.faults` (absent or NaN samples → prediction
only, counted; too many in a row → :class:`~quadlab.estimation.faults.SensorTimeout`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadlab.constants import DEFAULT_DT, STANDARD_GRAVITY
from quadlab.control.base import StateEstimate
from quadlab.estimation.attitude import (
    AttitudeFilterState,
    NonlinearAttitudeFilter,
    euler_from_accel_mag,
)
from quadlab.estimation.complementary import (
    DerivativeFilter,
    inertial_acceleration,
    jerk_filter,
    velocity_filter,
)
from quadlab.estimation.defaults import IMU_DT, MADGWICK_BETA, MAX_MISSED_UPDATES
from quadlab.estimation.kalman import KalmanState
from quadlab.estimation.madgwick import MadgwickFilter, MadgwickState
from quadlab.model.quaternion import quat_from_euler, quat_to_euler
from quadlab.model.rotations import R_BI

__all__ = ["SensorSamples", "SensorSource", "EstimationPipeline", "PipelineState"]


@dataclass(frozen=True, eq=False)
class SensorSamples:
    """Sensor samples of one control period for N vehicles. Any field may be None (nothing
    arrived) or hold non-finite rows (an invalid sample).

    Attributes
    ----------
    position : ndarray, shape (N, 3), optional
        Inertial position, m (motion capture).
    gyr : ndarray, shape (M, N, 3) or (N, 3), optional
        Body rates, rad/s; M IMU samples in time order, the last at the control instant.
    acc : ndarray, shape (M, N, 3) or (N, 3), optional
        Specific force in the body frame (level and at rest: ``[0, 0, +g]``), m/s².
    mag : ndarray, shape (M, N, 3) or (N, 3), optional
        Magnetometer, body frame, any unit (its horizontal part defines the yaw reference).
    yaw : ndarray, shape (N,), optional
        Heading from another source (motion capture), rad; replaces the magnetometer heading in
        the nonlinear filter's measurement.
    attitude : ndarray, shape (N, 3), optional
        Euler angles ``[φ, θ, ψ]`` measured at the control instant by another source (the
        motion-capture rigid body), rad. When given, it is the nonlinear filter's angle
        measurement instead of ``acc``/``mag``/``yaw``: at the last IMU sub-sample (the one at
        the control instant), the earlier sub-samples of the period being prediction only
        (gyro integration). Not used by Madgwick, whose measurements are ``acc`` and ``mag``.
    """

    position: np.ndarray | None = None
    gyr: np.ndarray | None = None
    acc: np.ndarray | None = None
    mag: np.ndarray | None = None
    yaw: np.ndarray | None = None
    attitude: np.ndarray | None = None


#: ``source(t, x_true, u_applied, rng) -> SensorSamples``: the sensors of one control period.
SensorSource = Callable[[float, np.ndarray, np.ndarray, np.random.Generator], SensorSamples]


@dataclass
class PipelineState:
    """Every filter's state (one object, replaced on each observation)."""

    velocity: KalmanState
    attitude: MadgwickState | AttitudeFilterState
    jerk: KalmanState | None
    eta: np.ndarray
    rate: np.ndarray
    #: Previous velocity estimate (N, 3), m/s, and the linear acceleration estimated from it
    #: (N, 3), m/s² (used only with ``acc_compensation``).
    v_prev: np.ndarray | None = None
    lin_acc: np.ndarray | None = None


def _imu_stack(v, m: int, n: int, name: str) -> np.ndarray | None:
    """IMU samples as ``(M, N, 3)``; None stays None."""
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    if v.shape == (n, 3):
        v = v[None]
    if v.ndim != 3 or v.shape[1:] != (n, 3) or v.shape[0] > m:
        raise ValueError(f"SensorSamples.{name} must have shape (M<={m}, {n}, 3), got {v.shape}")
    return v


def _latest_valid(v: np.ndarray | None, n: int) -> np.ndarray | None:
    """Per vehicle, the latest sub-sample whose row is finite (NaN where none is)."""
    if v is None:
        return None
    out = np.full((n, 3), np.nan)
    for sample in v:  # a loop over at most M IMU sub-samples, not over vehicles
        ok = np.all(np.isfinite(sample), axis=-1)
        out[ok] = sample[ok]
    return out


@dataclass(eq=False)
class EstimationPipeline:
    """The :class:`~quadlab.control.base.Feedback` built from sensor samples and the filters.

    Parameters
    ----------
    source : SensorSource
        Returns the samples of each control period.
    attitude : {"madgwick", "nonlinear"}
        Attitude filter: Madgwick (6.24)–(6.34), or the nonlinear filter (6.35) with gyro-bias
        estimation. The latter measures roll and pitch from ``acc`` and yaw from ``mag`` or,
        when given, ``yaw``: it needs one of the two.
    jerk : bool
        Run the jerk filter and fill ``StateEstimate.acc`` and ``.jerk`` (for ``fl-dynamic`` and
        ``fl-cascade``).
    dt : float
        Control period, s.
    imu_per_period : int
        IMU samples per control period (2 for 200 Hz at dt = 0.01 s).
    use_mag : bool
        Madgwick in its MARG form (the source must then give ``mag``; without it every step is a
        missed update) or IMU-only (yaw integrates the gyro). Ignored by the nonlinear filter.
    beta : float
        Madgwick gain.
    max_missed : int or None
        Passed to every filter.
    g : float
        Gravity removed from the accelerometer before the jerk filter, m/s².
    acc_compensation : bool
        Before the attitude filter takes the accelerometer as the gravity direction, subtract
        the vehicle's linear acceleration estimated from the position data: the change of the
        velocity estimate over the previous period, rotated into the body frame with the
        attitude estimate (``f_B − R_BI(η̂) â_I``). A flying vehicle's accelerometer measures
        ``R_BI (a_I + g e₃)``, which is "level" in the drag-free model of eq. (3.1); PX4's
        ``attitude_estimator_q`` compensates it the same way from GPS velocity
        (``ATT_ACC_COMP``). Used by Madgwick and by the nonlinear filter's accelerometer tilt;
        the jerk filter always gets the raw accelerometer. Default False (raw, as in
        Section 8).
    """

    source: SensorSource
    attitude: str = "madgwick"
    jerk: bool = False
    dt: float = DEFAULT_DT
    imu_per_period: int = round(DEFAULT_DT / IMU_DT)
    use_mag: bool = True
    beta: float = MADGWICK_BETA
    max_missed: int | None = MAX_MISSED_UPDATES
    g: float = STANDARD_GRAVITY
    acc_compensation: bool = False
    name: str = field(init=False)
    state: PipelineState | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        if self.attitude not in ("madgwick", "nonlinear"):
            raise ValueError(f"attitude must be 'madgwick' or 'nonlinear', got {self.attitude!r}")
        if not isinstance(self.imu_per_period, int) or self.imu_per_period < 1:
            raise ValueError(f"imu_per_period must be an int >= 1, got {self.imu_per_period!r}")
        imu_dt = self.dt / self.imu_per_period
        self.name = f"estimated-{self.attitude}" + ("-jerk" if self.jerk else "")
        self._velocity: DerivativeFilter = velocity_filter(self.dt, max_missed=self.max_missed)
        self._jerk: DerivativeFilter | None = (
            jerk_filter(self.dt, max_missed=self.max_missed) if self.jerk else None
        )
        if self.attitude == "madgwick":
            self._att = MadgwickFilter(self.beta, imu_dt, self.use_mag, self.max_missed)
        else:
            self._att = NonlinearAttitudeFilter(imu_dt, max_missed=self.max_missed)

    def reset(self, x0: np.ndarray, rng: np.random.Generator) -> None:
        """Start every filter at the state ``x0 (N, 12)`` (the thesis lets its estimators converge
        for 10 s before flight, Section 8.1); zero acceleration, jerk and bias."""
        x0 = np.asarray(x0, dtype=float)
        if x0.ndim != 2 or x0.shape[1] != 12:
            raise ValueError(f"x0 must have shape (N, 12), got {x0.shape}")
        n = x0.shape[0]
        eta = x0[:, 3:6]
        if self.attitude == "madgwick":
            att = self._att.init(quat_from_euler(eta))
        else:
            att = self._att.init(eta)
        jerk = self._jerk.init(np.zeros((n, 3))) if self._jerk is not None else None
        self.state = PipelineState(
            self._velocity.init(x0[:, 0:3], x0[:, 6:9]),
            att,
            jerk,
            eta.copy(),
            x0[:, 9:12].copy(),
            v_prev=x0[:, 6:9].copy(),
            lin_acc=np.zeros((n, 3)),
        )

    def observe(
        self, t: float, x_true: np.ndarray, u_applied: np.ndarray, rng: np.random.Generator
    ) -> StateEstimate:
        """Sample the sensors through ``source`` and advance the filters one control period."""
        if self.state is None:
            raise RuntimeError("call reset(x0, rng) before observe()")
        s = self.state
        n = s.eta.shape[0]
        m = self.imu_per_period
        samples = self.source(t, x_true, u_applied, rng)
        gyr = _imu_stack(samples.gyr, m, n, "gyr")
        acc = _imu_stack(samples.acc, m, n, "acc")
        mag = _imu_stack(samples.mag, m, n, "mag")
        n_imu = max((v.shape[0] for v in (gyr, acc, mag) if v is not None), default=m)

        def sub(v, i):
            return None if v is None or i >= v.shape[0] else v[i]

        att = s.attitude
        eta, rate = s.eta, s.rate
        for i in range(n_imu):  # a loop over IMU sub-samples (time), not over vehicles
            g_i, a_i, m_i = sub(gyr, i), sub(acc, i), sub(mag, i)
            if self.acc_compensation and a_i is not None:
                a_i = a_i - (R_BI(eta) @ s.lin_acc[..., None])[..., 0]
            if self.attitude == "madgwick":
                q, att = self._att.step(att, g_i, a_i, m_i if self.use_mag else None)
                eta = quat_to_euler(q)
                rate = att.gyr_last
            else:
                meas = None
                if samples.attitude is not None:
                    if i == n_imu - 1:
                        meas = np.asarray(samples.attitude, dtype=float)
                elif a_i is not None:
                    meas = euler_from_accel_mag(a_i, m_i)
                    if samples.yaw is not None:
                        meas[:, 2] = np.asarray(samples.yaw, dtype=float)
                est, att = self._att.step(att, g_i, meas)
                eta, rate = est.eta, est.rate

        vel, v_state = self._velocity.step(s.velocity, samples.position)
        x = np.concatenate((vel.value, eta, vel.rate, rate), axis=1)
        acc_I = jerk_I = None
        j_state = s.jerk
        if self._jerk is not None:
            f_B = _latest_valid(acc, n)
            a_meas = None if f_B is None else inertial_acceleration(f_B, eta, self.g)
            j_est, j_state = self._jerk.step(s.jerk, a_meas)
            acc_I, jerk_I = j_est.value, j_est.rate
        lin_acc = (vel.rate - s.v_prev) / self.dt if self.acc_compensation else s.lin_acc
        self.state = PipelineState(v_state, att, j_state, eta, rate, vel.rate, lin_acc)
        return StateEstimate(x=x, acc=acc_I, jerk=jerk_I)
