"""Sensors → filters → :class:`~quadlab.estimate.StateEstimate` (estimation in Fig. 7.1).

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

Attitude filters: the pipeline holds one :class:`~quadlab.estimation.protocol.AttitudeFilter`
(:data:`ATTITUDE_FILTERS` maps the ``attitude`` option to its class) and never asks which one it
is. One period runs as one compiled call, :func:`quadlab.estimation.kernels.pipeline_period`
(``compiled=True``, the default); ``compiled=False`` runs the NumPy reference
(:meth:`EstimationPipeline._observe_reference`, the filters' NumPy steps through the protocol),
which the tests compare with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadlab.constants import DEFAULT_DT, STANDARD_GRAVITY
from quadlab.estimate import StateEstimate
from quadlab.estimation import kernels as K
from quadlab.estimation.attitude import AttitudeFilterState, NonlinearAttitude
from quadlab.estimation.complementary import (
    DerivativeFilter,
    inertial_acceleration,
    jerk_filter,
    velocity_filter,
)
from quadlab.estimation.defaults import IMU_DT, MADGWICK_BETA, MAX_MISSED_UPDATES
from quadlab.estimation.kalman import KalmanState
from quadlab.estimation.madgwick import MadgwickAttitude, MadgwickState
from quadlab.estimation.protocol import AttitudeFilter, AttitudeSamples
from quadlab.model.rotations import R_BI

__all__ = [
    "ATTITUDE_FILTERS",
    "SensorSamples",
    "SensorSource",
    "EstimationPipeline",
    "PipelineState",
]

#: The attitude filters of Section 6.2 by the pipeline's ``attitude`` option; each class builds
#: itself with ``for_pipeline(dt=, beta=, use_mag=, max_missed=, compiled=)``.
ATTITUDE_FILTERS: dict[str, type[MadgwickAttitude] | type[NonlinearAttitude]] = {
    "madgwick": MadgwickAttitude,
    "nonlinear": NonlinearAttitude,
}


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
SensorSource = Callable[
    [float, np.ndarray | None, np.ndarray | None, np.random.Generator | None], SensorSamples
]


@dataclass(frozen=True, eq=False)
class PipelineState:
    """Every filter's state as two arrays (the layout of
    :func:`~quadlab.estimation.kernels.pipeline_period`), replaced on each observation.

    Attributes
    ----------
    packed : ndarray, shape (N, 24 + S)
        ``η̂, ω̂, v̂_prev, â_lin`` (3 each), the velocity and jerk filters' ``x`` (6 each), the
        attitude filter's packed state (S columns); the ``PIPE_*`` constants of
        :mod:`~quadlab.estimation.kernels`.
    missed : ndarray of int, shape (N, 7)
        Consecutive-miss counters: attitude, velocity x/y/z, jerk x/y/z.
    pipeline : EstimationPipeline
        The owner (its filters unpack the views below).
    """

    packed: np.ndarray
    missed: np.ndarray
    pipeline: EstimationPipeline = field(repr=False)

    @property
    def eta(self) -> np.ndarray:
        """Attitude estimate ``(N, 3)``, rad."""
        return self.packed[:, K.PIPE_ETA : K.PIPE_ETA + 3]

    @property
    def rate(self) -> np.ndarray:
        """Body-rate estimate ``(N, 3)``, rad/s."""
        return self.packed[:, K.PIPE_RATE : K.PIPE_RATE + 3]

    @property
    def v_prev(self) -> np.ndarray:
        """Previous velocity estimate ``(N, 3)``, m/s."""
        return self.packed[:, K.PIPE_V_PREV : K.PIPE_V_PREV + 3]

    @property
    def lin_acc(self) -> np.ndarray:
        """Linear acceleration estimated from the velocity (``acc_compensation``), m/s²."""
        return self.packed[:, K.PIPE_LIN_ACC : K.PIPE_LIN_ACC + 3]

    def _kalman(self, col: int, mcol: int, filt: DerivativeFilter) -> KalmanState:
        n = self.packed.shape[0]
        x = self.packed[:, col : col + 6].reshape(n, 3, 2)
        P = np.broadcast_to(filt.kalman.gain.P_post, (n, 3, 2, 2))
        return KalmanState(x, P, self.missed[:, mcol : mcol + 3])

    @property
    def velocity(self) -> KalmanState:
        """The velocity filter's state (batch shape (N, 3))."""
        return self._kalman(K.PIPE_VEL, K.PIPE_M_VEL, self.pipeline._velocity)

    @property
    def jerk(self) -> KalmanState | None:
        """The jerk filter's state, None without ``jerk``."""
        if self.pipeline._jerk is None:
            return None
        return self._kalman(K.PIPE_JERK, K.PIPE_M_JERK, self.pipeline._jerk)

    @property
    def attitude(self) -> MadgwickState | AttitudeFilterState:
        """The attitude filter's state."""
        return self.pipeline._att.unpack(self.packed[:, K.PIPE_ATT :], self.missed[:, K.PIPE_M_ATT])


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


#: NumPy's float64 dtype (the one instance every native float64 array has: an identity test
#: is half the cost of ``== np.float64``, and an equal dtype of another instance only takes
#: the general path).
_F64 = np.dtype(np.float64)


def _plain_imu(v, m: int, n: int) -> bool:
    """IMU samples already as the kernel takes them: float64 C-contiguous ``(m, N, 3)``."""
    return (
        type(v) is np.ndarray
        and v.dtype is _F64
        and v.shape == (m, n, 3)
        and v.flags.c_contiguous
    )


def _latest_valid(v: np.ndarray | None, n: int) -> np.ndarray | None:
    """Per vehicle, the latest sub-sample whose row is finite (NaN where none is)."""
    if v is None:
        return None
    out = np.full((n, 3), np.nan)
    for sample in v:  # a loop over at most M IMU sub-samples, not over vehicles
        ok = np.all(np.isfinite(sample), axis=-1)
        out[ok] = sample[ok]
    return out


def _dense(v: np.ndarray | None, m: int, n: int) -> np.ndarray:
    """``(m, N, 3)`` C-contiguous, NaN for absent sub-samples (what the kernel takes)."""
    if v is not None and v.shape[0] == m:
        return np.ascontiguousarray(v)
    out = np.full((m, n, 3), np.nan)
    if v is not None:
        out[: v.shape[0]] = v
    return out


@dataclass(eq=False)
class EstimationPipeline:
    """The :class:`~quadlab.control.base.Feedback` built from sensor samples and the filters.

    Parameters
    ----------
    source : SensorSource
        Returns the samples of each control period.
    attitude : {"madgwick", "nonlinear"}
        Attitude filter (:data:`ATTITUDE_FILTERS`): Madgwick (6.24)–(6.34), or the nonlinear
        filter (6.35) with gyro-bias estimation. The latter measures roll and pitch from ``acc``
        and yaw from ``mag`` or, when given, ``yaw``: it needs one of the two.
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
    compiled : bool
        Run each period as one compiled call (default) or with the NumPy reference filters
        (the same numbers to rounding; tested).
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
    compiled: bool = True
    name: str = field(init=False)
    state: PipelineState | None = field(init=False, default=None, repr=False)
    _kernel_args: tuple | None = field(init=False, default=None, repr=False)
    _switches: tuple = field(init=False, default=(), repr=False)  # flags[0, 2, 3, 5] as set
    _no_yaw: np.ndarray | None = field(init=False, default=None, repr=False)  # zeros, never read

    def __post_init__(self) -> None:
        if self.attitude not in ATTITUDE_FILTERS:
            raise ValueError(
                f"attitude must be {' or '.join(repr(k) for k in ATTITUDE_FILTERS)}, "
                f"got {self.attitude!r}"
            )
        if not isinstance(self.imu_per_period, int) or self.imu_per_period < 1:
            raise ValueError(f"imu_per_period must be an int >= 1, got {self.imu_per_period!r}")
        imu_dt = self.dt / self.imu_per_period
        self.name = f"estimated-{self.attitude}" + ("-jerk" if self.jerk else "")
        self._velocity: DerivativeFilter = velocity_filter(
            self.dt, max_missed=self.max_missed, compiled=self.compiled
        )
        self._jerk: DerivativeFilter | None = (
            jerk_filter(self.dt, max_missed=self.max_missed, compiled=self.compiled)
            if self.jerk
            else None
        )
        self._att: AttitudeFilter = ATTITUDE_FILTERS[self.attitude].for_pipeline(
            dt=imu_dt,
            beta=self.beta,
            use_mag=self.use_mag,
            max_missed=self.max_missed,
            compiled=self.compiled,
        )
        self._K_vel = self._velocity.kernel_arrays[0]
        self._K_jerk = self._jerk.kernel_arrays[0] if self._jerk is not None else np.zeros((3, 2))

    def kernel_arguments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(flags, par, K_vel, K_jerk)`` of :func:`~quadlab.estimation.kernels.pipeline_period`
        for this pipeline (``flags[0, 2, 3]``, the period's sub-sample count and the yaw and
        attitude switches, are set per call: here ``imu_per_period``, 0, 0)."""
        flags = np.zeros(K.PIPE_FLAGS_SIZE, dtype=np.int64)
        flags[0] = self.imu_per_period
        flags[1] = self._att.kernel_kind
        flags[4] = int(self.jerk)
        flags[5] = int(self.acc_compensation)
        flags[6] = -1 if self.max_missed is None else int(self.max_missed)
        par = np.concatenate((self._att.kernel_params(), [float(self.g), float(self.dt)]))
        return flags, par, self._K_vel, self._K_jerk

    @property
    def attitude_filter(self) -> AttitudeFilter:
        """The attitude filter the pipeline runs."""
        return self._att

    def reset(self, x0: np.ndarray, rng: np.random.Generator | None) -> None:
        """Start every filter at the state ``x0 (N, 12)`` (the thesis lets its estimators converge
        for 10 s before flight, Section 8.1); zero acceleration, jerk and bias."""
        x0 = np.asarray(x0, dtype=float)
        if x0.ndim != 2 or x0.shape[1] != 12:
            raise ValueError(f"x0 must have shape (N, 12), got {x0.shape}")
        n = x0.shape[0]
        att_packed, att_missed = self._att.pack(self._att.reset(x0[:, 3:6]))
        vel = self._velocity.init(x0[:, 0:3], x0[:, 6:9])
        packed = np.zeros((n, K.PIPE_FLOAT_BASE + self._att.state_size))
        packed[:, K.PIPE_ETA : K.PIPE_ETA + 3] = x0[:, 3:6]
        packed[:, K.PIPE_RATE : K.PIPE_RATE + 3] = x0[:, 9:12]
        packed[:, K.PIPE_V_PREV : K.PIPE_V_PREV + 3] = x0[:, 6:9]
        packed[:, K.PIPE_VEL : K.PIPE_VEL + 6] = vel.x.reshape(n, 6)
        packed[:, K.PIPE_ATT :] = att_packed  # lin_acc and the jerk filter start at zero
        missed = np.zeros((n, K.PIPE_INT_SIZE), dtype=np.int64)
        missed[:, K.PIPE_M_ATT] = att_missed
        self.state = PipelineState(packed, missed, self)

    def adopt_state(self, packed: np.ndarray, missed: np.ndarray) -> None:
        """Continue from the packed state ``(N, 24 + S)`` and counters ``(N, 7)`` (the layout of
        :class:`PipelineState`) that a compiled loop running this pipeline's
        :func:`~quadlab.estimation.kernels.pipeline_period` left (``quadlab.sim.loop_estimated``).
        """
        if self.state is None:
            raise RuntimeError("call reset(x0, rng) before adopt_state()")
        if packed.shape != self.state.packed.shape or missed.shape != self.state.missed.shape:
            raise ValueError(
                f"adopt_state: shapes {packed.shape}, {missed.shape} do not match the pipeline's "
                f"{self.state.packed.shape}, {self.state.missed.shape}"
            )
        self.state = PipelineState(packed, missed, self)

    def observe(
        self,
        t: float,
        x_true: np.ndarray | None,
        u_applied: np.ndarray | None,
        rng: np.random.Generator | None,
    ) -> StateEstimate:
        """Sample the sensors through ``source`` and advance the filters one control period."""
        if self.state is None:
            raise RuntimeError("call reset(x0, rng) before observe()")
        samples = self.source(t, x_true, u_applied, rng)
        if not self.compiled:
            return self._observe_reference(samples)
        s = self.state
        n = s.packed.shape[0]
        m = self.imu_per_period
        gyr, acc, mag = samples.gyr, samples.acc, samples.mag
        if _plain_imu(gyr, m, n) and _plain_imu(acc, m, n) and _plain_imu(mag, m, n):
            m_used = m  # the kernel's form already (a flight software's period): no copies
        else:
            gyr = _imu_stack(gyr, m, n, "gyr")
            acc = _imu_stack(acc, m, n, "acc")
            mag = _imu_stack(mag, m, n, "mag")
            m_used = max((v.shape[0] for v in (gyr, acc, mag) if v is not None), default=m)
            gyr, acc, mag = _dense(gyr, m, n), _dense(acc, m, n), _dense(mag, m, n)
        pos = samples.position
        pos = np.full((n, 3), np.nan) if pos is None else np.ascontiguousarray(pos, dtype=float)
        if pos.shape != (n, 3):
            raise ValueError(f"SensorSamples.position must have shape ({n}, 3), got {pos.shape}")
        if self._kernel_args is None:
            self._kernel_args = self.kernel_arguments()
        flags, par, K_vel, K_jerk = self._kernel_args
        # acc_compensation is read per call, as the reference path does: a caller may switch it
        # between periods (the flight's onboard program compensates only once the vehicle has
        # left calibration); the flags are written only when one changes
        yaw_on, att_on = samples.yaw is not None, samples.attitude is not None
        switches = (m_used, yaw_on, att_on, bool(self.acc_compensation))
        if switches != self._switches:
            flags[0], flags[2], flags[3], flags[5] = switches
            self._switches = switches
        # (not read without a yaw; C-contiguous like a given one, so the kernel compiles once)
        if samples.yaw is None:
            yaw = self._no_yaw
            if yaw is None or yaw.shape[0] != n:
                yaw = self._no_yaw = np.zeros(n)
        else:
            yaw = np.ascontiguousarray(samples.yaw, float)
        if yaw.shape != (n,):
            raise ValueError(f"SensorSamples.yaw must have shape ({n},), got {yaw.shape}")
        att = pos if samples.attitude is None else np.ascontiguousarray(samples.attitude, float)
        packed = np.empty_like(s.packed)
        missed = np.empty_like(s.missed)
        x = np.empty((n, 12))
        acc_I = np.empty((n, 3)) if self.jerk else x
        jerk_I = np.empty((n, 3)) if self.jerk else x
        code = K.pipeline_period(
            s.packed, s.missed, pos, gyr, acc, mag,
            yaw, att, flags, par, K_vel, K_jerk, packed, missed, x, acc_I, jerk_I,
        )  # fmt: skip
        if code != K.PIPE_OK:
            self._raise_for(code, samples)
        self.state = PipelineState(packed, missed, self)
        if not self.jerk:
            return StateEstimate(x=x)
        return StateEstimate(x=x, acc=acc_I, jerk=jerk_I)

    def _raise_for(self, code: int, samples: SensorSamples) -> None:
        """The error of a non-zero :func:`~quadlab.estimation.kernels.pipeline_period` code: the
        reference path, run on the same samples, raises the exact error (a timeout's rows and
        count at the step where the reference stops)."""
        if code == K.PIPE_SINGULAR:
            raise ValueError("theta is at ±π/2, where T(eta) of (3.4) is singular")
        self._observe_reference(samples)
        raise RuntimeError(  # pragma: no cover - the two paths disagree: a bug
            f"the compiled pipeline reported code {code}, the reference raised nothing"
        )

    def _observe_reference(self, samples: SensorSamples) -> StateEstimate:
        """:meth:`observe` with the NumPy reference filters, through the attitude protocol."""
        s = self.state
        assert s is not None  # observe() checked it
        n = s.packed.shape[0]
        m = self.imu_per_period
        gyr = _imu_stack(samples.gyr, m, n, "gyr")
        acc = _imu_stack(samples.acc, m, n, "acc")
        mag = _imu_stack(samples.mag, m, n, "mag")
        n_imu = max((v.shape[0] for v in (gyr, acc, mag) if v is not None), default=m)

        def sub(v, i):
            return None if v is None or i >= v.shape[0] else v[i]

        att = s.attitude
        eta, rate = s.eta, s.rate
        for i in range(n_imu):  # a loop over IMU sub-samples (time), not over vehicles
            a_i = sub(acc, i)
            if self.acc_compensation and a_i is not None:
                a_i = a_i - (R_BI(eta) @ s.lin_acc[..., None])[..., 0]
            imu = AttitudeSamples(
                gyr=sub(gyr, i),
                acc=a_i,
                mag=sub(mag, i),
                attitude=samples.attitude if i == n_imu - 1 else None,
                yaw=samples.yaw,
                attitude_source=samples.attitude is not None,
            )
            out, att = self._att.step(att, imu)
            eta, rate = out.eta, out.rate

        vel, v_state = self._velocity.step(s.velocity, samples.position)
        x = np.concatenate((vel.value, eta, vel.rate, rate), axis=1)
        acc_I = jerk_I = None
        j_state = s.jerk
        if self._jerk is not None:
            f_B = _latest_valid(acc, n)
            a_meas = None if f_B is None else inertial_acceleration(f_B, eta, self.g)
            assert s.jerk is not None  # reset() made it with the jerk filter
            j_est, j_state = self._jerk.step(s.jerk, a_meas)
            acc_I, jerk_I = j_est.value, j_est.rate
        lin_acc = (vel.rate - s.v_prev) / self.dt if self.acc_compensation else s.lin_acc
        att_packed, att_missed = self._att.pack(att)
        packed = np.empty_like(s.packed)
        packed[:, K.PIPE_ETA : K.PIPE_ETA + 3] = eta
        packed[:, K.PIPE_RATE : K.PIPE_RATE + 3] = rate
        packed[:, K.PIPE_V_PREV : K.PIPE_V_PREV + 3] = vel.rate
        packed[:, K.PIPE_LIN_ACC : K.PIPE_LIN_ACC + 3] = lin_acc
        packed[:, K.PIPE_VEL : K.PIPE_VEL + 6] = v_state.x.reshape(n, 6)
        packed[:, K.PIPE_JERK : K.PIPE_JERK + 6] = (
            0.0 if j_state is None else j_state.x.reshape(n, 6)
        )
        packed[:, K.PIPE_ATT :] = att_packed
        missed = np.zeros_like(s.missed)
        missed[:, K.PIPE_M_ATT] = att_missed
        missed[:, K.PIPE_M_VEL : K.PIPE_M_VEL + 3] = v_state.missed
        if j_state is not None:
            missed[:, K.PIPE_M_JERK : K.PIPE_M_JERK + 3] = j_state.missed
        self.state = PipelineState(packed, missed, self)
        return StateEstimate(x=x, acc=acc_I, jerk=jerk_I)
