"""Minimal synthetic IMU streams for testing and demonstrating the attitude filters.

Not a sensor model (that is :mod:`quadlab.sensors`): white Gaussian noise and an additive gyro
bias on ideal readings, nothing else. Every random draw uses the injected ``rng``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadlab.constants import STANDARD_GRAVITY
from quadlab.model.quaternion import (
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_rotate,
)

__all__ = ["ImuStream", "integrate_body_rates", "imu_readings"]

#: An illustrative geomagnetic field in a z-up frame whose x axis is magnetic north, µT
#: (about 48 µT with 60° downward inclination, mid-northern latitudes).
EXAMPLE_MAG_FIELD_I = (24.0, 0.0, -41.6)


@dataclass(frozen=True, eq=False)
class ImuStream:
    """Readings along a trajectory, each shaped ``(K, N, 3)`` (time, vehicle, axis).

    Attributes
    ----------
    gyr : ndarray
        Gyro, rad/s.
    acc : ndarray
        Accelerometer (specific force, body frame), m/s².
    mag : ndarray
        Magnetometer (body frame), µT.
    """

    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray


def integrate_body_rates(q0, w_B, dt: float) -> np.ndarray:
    """Exact attitudes under piecewise-constant body rates.

    Parameters
    ----------
    q0 : array_like, shape (N, 4)
        Initial attitude (scalar-first, body-to-inertial).
    w_B : array_like, shape (K, N, 3)
        Body rate held over ``[t_k, t_k + dt)``, rad/s.
    dt : float
        Step, s.

    Returns
    -------
    ndarray, shape (K + 1, N, 4)
        ``q_0 … q_K`` with ``q_{k+1} = q_k ⊗ exp(½ ω_k Δt)``.
    """
    w_B = np.asarray(w_B, dtype=float)
    q = np.empty((w_B.shape[0] + 1,) + w_B.shape[1:-1] + (4,))
    q[0] = quat_normalize(q0)
    dq = quat_from_rotvec(w_B * dt)
    for k in range(w_B.shape[0]):
        q[k + 1] = quat_normalize(quat_multiply(q[k], dq[k]))
    return q


def imu_readings(
    q,
    w_B,
    rng: np.random.Generator,
    *,
    a_I=None,
    gyro_bias=0.0,
    gyro_var=0.0,
    accel_var=0.0,
    mag_var=0.0,
    mag_I=EXAMPLE_MAG_FIELD_I,
    g: float = STANDARD_GRAVITY,
) -> ImuStream:
    """Gyro, accelerometer and magnetometer readings for given attitudes and rates.

    ``gyr = ω_B + bias + n_g``; ``acc = R_BI (a_I + g e₃) + n_a`` (specific force, z up);
    ``mag = R_BI m_I + n_m``. Variances are per axis (scalars broadcast).

    Parameters
    ----------
    q : array_like, shape (K, N, 4)
        Attitudes at the sample instants.
    w_B : array_like, shape (K, N, 3)
        True body rates at those instants, rad/s.
    rng : numpy.random.Generator
    a_I : array_like, shape (K, N, 3), optional
        Inertial acceleration, m/s²; default zero (hovering or static).
    gyro_bias : array_like, broadcast to (K, N, 3)
        Additive gyro bias, rad/s.
    gyro_var, accel_var, mag_var : array_like, broadcast to (3,)
        White-noise variances, (rad/s)², (m/s²)², µT².
    mag_I : array_like, shape (3,)
        Geomagnetic field in the inertial frame, µT.
    g : float
        Gravity, m/s².
    """
    q = np.asarray(q, dtype=float)
    w_B = np.asarray(w_B, dtype=float)
    shape = w_B.shape
    qc = quat_conjugate(q)
    a = np.zeros(shape) if a_I is None else np.asarray(a_I, dtype=float)
    f_I = a + np.array([0.0, 0.0, g])

    def noise(var):
        return rng.standard_normal(shape) * np.sqrt(np.broadcast_to(var, (3,)))

    gyr = w_B + np.broadcast_to(gyro_bias, shape) + noise(gyro_var)
    acc = quat_rotate(qc, f_I) + noise(accel_var)
    mag = quat_rotate(qc, np.broadcast_to(np.asarray(mag_I, dtype=float), shape)) + noise(mag_var)
    return ImuStream(gyr, acc, mag)
