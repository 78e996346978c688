"""Sensor models: measurement physics and noise, each with its own rate and an injected Generator.

Mocap position (100 Hz, Table 7.27), IMU accelerometer and gyroscope (200 Hz, Tables 7.28–7.29,
gyro biases of eq. 6.35), magnetometer and ultrasonic altimeter. Every sensor follows the
:class:`Sensor` protocol: ``state = s.reset(n, rng)``; ``reading, state = s.sample(t, x_true,
xdot_true, rng, state)``. Timing, random-number and fault conventions are in
:mod:`quadlab.sensors.base`; default values and their sources in :mod:`quadlab.sensors.defaults`.
"""

from quadlab.sensors.base import (
    FAULT_KINDS,
    Fault,
    Reading,
    SampleClock,
    SampledSensor,
    Sensor,
    SensorConfig,
    SensorConfigError,
    SensorState,
)
from quadlab.sensors.imu import GyroBiasState, Imu, ImuConfig, specific_force_B
from quadlab.sensors.magnetometer import Magnetometer, MagnetometerConfig
from quadlab.sensors.mocap import Mocap, MocapConfig
from quadlab.sensors.sonar import Sonar, SonarConfig
from quadlab.sensors.suite import SensorSuite, SensorSuiteConfig, SuiteState

__all__ = [
    "FAULT_KINDS",
    "Fault",
    "GyroBiasState",
    "Imu",
    "ImuConfig",
    "Magnetometer",
    "MagnetometerConfig",
    "Mocap",
    "MocapConfig",
    "Reading",
    "SampleClock",
    "SampledSensor",
    "Sensor",
    "SensorConfig",
    "SensorConfigError",
    "SensorState",
    "SensorSuite",
    "SensorSuiteConfig",
    "Sonar",
    "SonarConfig",
    "SuiteState",
    "specific_force_B",
]
