"""Sensor models: statistics, physics, timing, batching, reproducibility, faults, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlab.constants import STANDARD_GRAVITY
from quadlab.model import VehicleParams, dynamics
from quadlab.sensors import (
    Fault,
    Imu,
    ImuConfig,
    Magnetometer,
    MagnetometerConfig,
    Mocap,
    MocapConfig,
    SampleClock,
    Sensor,
    SensorConfigError,
    SensorSuite,
    SensorSuiteConfig,
    Sonar,
    SonarConfig,
)

G = STANDARD_GRAVITY
P = VehicleParams.ardrone2()

# With n samples, the sample variance has relative standard error sqrt(2/n): 0.7 % at n = 40000,
# so 4 % is more than five standard errors.
N_STAT = 40_000
VAR_RTOL = 0.04

QUIET_GYRO = dict(gyro_bias_instability_std=0.0, gyro_rate_random_walk=0.0)


def hover_state(n: int, rng: np.random.Generator, z: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Random positions and attitudes, zero velocity, at rest (zero inertial acceleration)."""
    x = np.zeros((n, 12))
    x[:, 0:2] = rng.uniform(-2, 2, (n, 2))
    x[:, 2] = z
    x[:, 3:5] = rng.uniform(-0.4, 0.4, (n, 2))
    x[:, 5] = rng.uniform(-math.pi, math.pi, n)
    return x, np.zeros((n, 12))


def one_sample(sensor, x, xdot, seed=0):
    rng = np.random.default_rng(seed)
    st = sensor.reset(x.shape[0], rng)
    reading, st = sensor.sample(0.0, x, xdot, rng, st)
    return reading, st


class RowOf:
    """A Generator stand-in that gives a lone vehicle row ``i`` of what an N-batch would draw.

    It mirrors a twin generator with the batch's seed: each ``standard_normal((1, D))`` draws
    ``(N, D)`` from the twin and returns row ``i``.
    """

    def __init__(self, seed: int, n: int, i: int) -> None:
        self._g = np.random.default_rng(seed)
        self._n = n
        self._i = i

    def standard_normal(self, shape):
        rows, cols = shape
        assert rows == 1
        return self._g.standard_normal((self._n, cols))[self._i : self._i + 1]


# -- defaults ---------------------------------------------------------------------------------
def test_defaults_are_the_thesis_tables_and_rates():
    assert MocapConfig().position_variance == (1.25e-9, 1.51e-9, 1.18e-6)  # Table 7.27
    assert ImuConfig().accel_variance == (1.87e-5, 3.62e-5, 1.08e-5)  # Table 7.28
    assert ImuConfig().gyro_variance == (6.54e-4, 2.82e-4, 2.04e-4)  # Table 7.29
    assert Imu().rate_hz == 200.0  # Section 3.2
    assert Mocap().rate_hz == 100.0  # Section 8.1
    assert SonarConfig().min_range == 0.30  # Section 8.2
    assert ImuConfig().gravity == G


# -- noise statistics -------------------------------------------------------------------------
def test_mocap_position_noise_matches_table_7_27():
    rng = np.random.default_rng(1)
    x, _ = hover_state(N_STAT, rng)
    reading, _ = one_sample(Mocap(), x, None, seed=2)
    err = reading.value - x[:, 0:3]
    var = np.var(err, axis=0, ddof=1)
    np.testing.assert_allclose(var, MocapConfig().position_variance, rtol=VAR_RTOL)
    assert np.all(np.abs(err.mean(axis=0)) < 5 * np.sqrt(np.asarray(var) / N_STAT))


def test_imu_white_noise_matches_tables_7_28_and_7_29():
    rng = np.random.default_rng(3)
    x, xdot = hover_state(N_STAT, rng)
    x[:, 9:12] = rng.normal(0.0, 0.5, (N_STAT, 3))
    imu = Imu(ImuConfig(**QUIET_GYRO))
    reading, _ = one_sample(imu, x, xdot, seed=4)
    ideal_f = G * np.stack(
        [-np.sin(x[:, 4]), np.sin(x[:, 3]) * np.cos(x[:, 4]), np.cos(x[:, 3]) * np.cos(x[:, 4])],
        axis=1,
    )
    var_a = np.var(reading.value[:, Imu.ACCEL] - ideal_f, axis=0, ddof=1)
    var_w = np.var(reading.value[:, Imu.GYRO] - x[:, 9:12], axis=0, ddof=1)
    np.testing.assert_allclose(var_a, ImuConfig().accel_variance, rtol=VAR_RTOL)
    np.testing.assert_allclose(var_w, ImuConfig().gyro_variance, rtol=VAR_RTOL)


def test_gyro_variance_includes_the_stationary_bias_instability():
    rng = np.random.default_rng(5)
    x, xdot = hover_state(N_STAT, rng)
    sigma = 0.02
    imu = Imu(ImuConfig(gyro_bias_instability_std=sigma, gyro_rate_random_walk=0.0))
    reading, _ = one_sample(imu, x, xdot, seed=6)
    var_w = np.var(reading.value[:, Imu.GYRO], axis=0, ddof=1)
    np.testing.assert_allclose(var_w, np.asarray(ImuConfig().gyro_variance) + sigma**2, rtol=0.04)


def test_magnetometer_and_sonar_noise_match_their_configs():
    rng = np.random.default_rng(7)
    x, _ = hover_state(N_STAT, rng, z=2.0)
    mag = Magnetometer(MagnetometerConfig(variance=(0.1, 0.2, 0.4)))
    ideal = Magnetometer(MagnetometerConfig(noise=False))
    r, _ = one_sample(mag, x, None, seed=8)
    r0, _ = one_sample(ideal, x, None)
    np.testing.assert_allclose(np.var(r.value - r0.value, axis=0), (0.1, 0.2, 0.4), rtol=VAR_RTOL)

    sonar = Sonar(SonarConfig(variance=4e-4))
    r, _ = one_sample(sonar, x, None, seed=9)
    d = x[:, 2] / (np.cos(x[:, 3]) * np.cos(x[:, 4]))
    assert r.valid.all()
    np.testing.assert_allclose(np.var(r.value[:, 0] - d), 4e-4, rtol=VAR_RTOL)


# -- accelerometer physics --------------------------------------------------------------------
def test_accelerometer_at_rest_level_reads_plus_g_on_body_z():
    x = np.zeros((1, 12))
    xdot = dynamics(x, [P.m * P.g, 0.0, 0.0, 0.0], P)  # hover: thrust balances weight
    np.testing.assert_allclose(xdot[:, 6:9], 0.0, atol=1e-12)
    reading, _ = one_sample(Imu(ImuConfig(noise=False)), x, xdot)
    np.testing.assert_allclose(reading.value[0, Imu.ACCEL], [0.0, 0.0, G], atol=1e-12)


def test_accelerometer_at_rest_level_with_noise_averages_to_plus_g():
    x = np.zeros((N_STAT, 12))
    reading, _ = one_sample(Imu(), x, np.zeros_like(x), seed=10)
    mean = reading.value[:, Imu.ACCEL].mean(axis=0)
    np.testing.assert_allclose(mean, [0.0, 0.0, G], atol=1e-4)


def test_accelerometer_tilted_at_rest_reads_gravity_in_body_axes():
    phi, theta, psi = 0.3, -0.2, 1.0
    x = np.zeros((1, 12))
    x[0, 3:6] = phi, theta, psi
    reading, _ = one_sample(Imu(ImuConfig(noise=False)), x, np.zeros_like(x))
    expected = G * np.array(
        [-math.sin(theta), math.sin(phi) * math.cos(theta), math.cos(phi) * math.cos(theta)]
    )
    np.testing.assert_allclose(reading.value[0, Imu.ACCEL], expected, atol=1e-12)


def test_accelerometer_reads_zero_in_free_fall():
    rng = np.random.default_rng(11)
    x, _ = hover_state(50, rng)
    x[:, 6:12] = rng.normal(0.0, 1.0, (50, 6))
    xdot = dynamics(x, np.zeros(4), P)
    np.testing.assert_allclose(xdot[:, 8], -G)
    reading, _ = one_sample(Imu(ImuConfig(noise=False)), x, xdot)
    np.testing.assert_allclose(reading.value[:, Imu.ACCEL], 0.0, atol=1e-12)


def test_accelerometer_in_flight_reads_thrust_over_mass_on_body_z():
    # Eq. (3.1) has thrust as the only non-gravity force, so the specific force is [0, 0, T/m].
    rng = np.random.default_rng(12)
    x, _ = hover_state(200, rng)
    x[:, 6:12] = rng.normal(0.0, 1.0, (200, 6))
    u = np.zeros((200, 4))
    u[:, 0] = rng.uniform(0.0, 10.0, 200)
    u[:, 1:] = rng.normal(0.0, 0.01, (200, 3))
    reading, _ = one_sample(Imu(ImuConfig(noise=False)), x, dynamics(x, u, P))
    expected = np.zeros((200, 3))
    expected[:, 2] = u[:, 0] / P.m
    np.testing.assert_allclose(reading.value[:, Imu.ACCEL], expected, atol=1e-12)


# -- gyroscope bias processes (eq. 6.35) ------------------------------------------------------
def test_gyro_reads_body_rates_plus_both_biases():
    rng = np.random.default_rng(13)
    x, xdot = hover_state(8, rng)
    x[:, 9:12] = rng.normal(0.0, 1.0, (8, 3))
    imu = Imu(ImuConfig(gyro_variance=0.0, gyro_bias_instability_std=0.01))
    st = imu.reset(8, rng)
    for k in range(5):
        reading, st = imu.sample(k / 200, x, xdot, rng, st)
    bias = st.internal
    assert np.all(bias.instability != 0.0) and np.all(bias.random_walk != 0.0)
    np.testing.assert_allclose(reading.value[:, Imu.GYRO], x[:, 9:12] + bias.total, atol=1e-15)


def run_bias(config: ImuConfig, n: int, seconds: float, seed: int):
    """Gyro-bias history over ``seconds`` at the config rate: (times, instability, random walk)."""
    imu = Imu(config)
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 12))
    st = imu.reset(n, rng)
    times, b1, b2 = [], [], []
    for k in range(round(seconds * config.rate_hz) + 1):
        t = k / config.rate_hz
        _, st = imu.sample(t, x, x, rng, st)
        times.append(t)
        b1.append(st.internal.instability)
        b2.append(st.internal.random_walk)
    return np.array(times), np.array(b1), np.array(b2)


def test_gauss_markov_bias_is_stationary_with_exponential_correlation():
    sigma, tau = 1e-3, 2.0
    cfg = ImuConfig(
        rate_hz=10.0,
        gyro_bias_instability_std=sigma,
        gyro_bias_correlation_time=tau,
        gyro_rate_random_walk=0.0,
    )
    t, b1, b2 = run_bias(cfg, 20_000, 10.0, seed=14)
    assert np.all(b2 == 0.0)
    for k in (0, 50, 100):  # t = 0, 5, 10 s: variance stays sigma²
        np.testing.assert_allclose(np.var(b1[k], axis=0), sigma**2, rtol=0.05)
    k0 = 50
    for lag in (5, 10, 20, 40):  # 0.5 … 4 s
        rho = np.mean(b1[k0] * b1[k0 + lag], axis=0) / sigma**2
        np.testing.assert_allclose(rho, math.exp(-(t[k0 + lag] - t[k0]) / tau), atol=0.03)


def test_gauss_markov_statistics_do_not_depend_on_call_spacing():
    # The exact discretisation: one 4 s step gives the same correlation as forty 0.1 s steps.
    sigma, tau, n = 1e-3, 2.0, 20_000
    cfg = ImuConfig(
        rate_hz=10.0,
        gyro_bias_instability_std=sigma,
        gyro_bias_correlation_time=tau,
        gyro_rate_random_walk=0.0,
    )
    imu = Imu(cfg)
    rng = np.random.default_rng(15)
    x = np.zeros((n, 12))
    st = imu.reset(n, rng)
    b_start = st.internal.instability
    _, st = imu.sample(4.0, x, x, rng, st)  # 39 instants skipped
    assert st.missed == 40
    rho = np.mean(b_start * st.internal.instability, axis=0) / sigma**2
    np.testing.assert_allclose(rho, math.exp(-4.0 / tau), atol=0.03)
    np.testing.assert_allclose(np.var(st.internal.instability, axis=0), sigma**2, rtol=0.05)


def test_rate_random_walk_variance_grows_linearly():
    K = 1e-3
    cfg = ImuConfig(rate_hz=20.0, gyro_bias_instability_std=0.0, gyro_rate_random_walk=K)
    t, b1, b2 = run_bias(cfg, 20_000, 4.0, seed=16)
    assert np.all(b1 == 0.0)
    assert np.all(b2[0] == 0.0)  # starts at zero (after the start-up calibration)
    for seconds in (1.0, 2.0, 4.0):
        k = round(seconds * 20)
        np.testing.assert_allclose(np.var(b2[k], axis=0), K**2 * seconds, rtol=0.05)
    var = np.var(b2[1:], axis=1).mean(axis=1)
    slope = np.polyfit(t[1:], var, 1)
    np.testing.assert_allclose(slope[0], K**2, rtol=0.05)
    assert abs(slope[1]) < 0.02 * K**2 * 4.0


# -- altimeter --------------------------------------------------------------------------------
def level_at(heights) -> np.ndarray:
    x = np.zeros((len(heights), 12))
    x[:, 2] = heights
    return x


def test_altimeter_reads_nothing_below_0_30_m_or_above_max_range():
    heights = [0.0, 0.29, 0.2999, 0.30, 0.31, 1.0, 5.9, 6.1]
    sonar = Sonar(SonarConfig(noise=False))
    reading, _ = one_sample(sonar, level_at(heights), None)
    np.testing.assert_array_equal(reading.valid, [0, 0, 0, 1, 1, 1, 1, 0])
    np.testing.assert_allclose(reading.value[reading.valid, 0], [0.30, 0.31, 1.0, 5.9])
    # "hold" with nothing held yet: NaN.
    assert np.all(np.isnan(reading.value[~reading.valid, 0]))


def test_altimeter_holds_last_valid_value_when_out_of_range():
    sonar = Sonar(SonarConfig(noise=False))
    rng = np.random.default_rng(0)
    st = sonar.reset(2, rng)
    r, st = sonar.sample(0.0, level_at([1.0, 0.1]), None, rng, st)
    np.testing.assert_array_equal(r.valid, [True, False])
    r, st = sonar.sample(0.04, level_at([0.2, 0.5]), None, rng, st)
    np.testing.assert_array_equal(r.valid, [False, True])
    np.testing.assert_allclose(r.value[:, 0], [1.0, 0.5])  # row 0 holds 1.0
    np.testing.assert_array_equal(r.fresh, [True, True])


@pytest.mark.parametrize(
    ("mode", "expected"), [("nan", [np.nan, 1.0, np.nan]), ("clip", [0.30, 1.0, 6.0])]
)
def test_altimeter_out_of_range_modes(mode, expected):
    reading, _ = one_sample(
        Sonar(SonarConfig(noise=False, out_of_range=mode)), level_at([0.1, 1.0, 8.0]), None
    )
    np.testing.assert_array_equal(reading.valid, [False, True, False])
    np.testing.assert_allclose(reading.value[:, 0], expected)


def test_altimeter_measures_slant_range_and_not_when_inverted():
    x = level_at([1.0, 1.0, 0.29])
    x[0, 3] = 0.2
    x[1, 3] = math.pi  # upside down: the sonar looks at the ceiling
    x[2, 4] = 0.5  # 0.29 / cos 0.5 = 0.33 m of slant range: valid
    reading, _ = one_sample(Sonar(SonarConfig(noise=False)), x, None)
    np.testing.assert_array_equal(reading.valid, [True, False, True])
    np.testing.assert_allclose(
        reading.value[[0, 2], 0], [1.0 / math.cos(0.2), 0.29 / math.cos(0.5)]
    )


# -- magnetometer and mocap -------------------------------------------------------------------
def test_magnetometer_rotates_the_earth_field_into_the_body():
    m_I = np.array(MagnetometerConfig().field_I)
    x = np.zeros((3, 12))
    x[1, 5] = math.pi / 2  # nose along inertial +y
    rng = np.random.default_rng(17)
    x[2, 3:6] = rng.uniform(-1.0, 1.0, 3)
    reading, _ = one_sample(Magnetometer(MagnetometerConfig(noise=False)), x, None)
    np.testing.assert_allclose(reading.value[0], m_I, atol=1e-12)
    np.testing.assert_allclose(reading.value[1], [0.0, -m_I[0], m_I[2]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(reading.value, axis=1), np.linalg.norm(m_I))


def test_mocap_attitude_output_is_wrapped():
    x = np.zeros((1, 12))
    x[0, :6] = 0.1, 0.2, 0.3, 0.05, -0.04, 3.5
    mocap = Mocap(MocapConfig(attitude=True, noise=False))
    assert mocap.channels == ("x", "y", "z", "phi", "theta", "psi")
    reading, _ = one_sample(mocap, x, None)
    np.testing.assert_allclose(reading.value[0], [0.1, 0.2, 0.3, 0.05, -0.04, 3.5 - 2 * math.pi])
    np.testing.assert_allclose(reading.channel("psi", "x"), [[3.5 - 2 * math.pi, 0.1]])


# -- timing -----------------------------------------------------------------------------------
def test_sampling_schedule_with_1ms_substeps():
    suite = SensorSuite()
    rng = np.random.default_rng(18)
    x = level_at([1.0])
    st = suite.reset(1, rng)
    fresh_at = {name: [] for name in suite.sensors}
    t = 0.0
    for _ in range(100):  # 0.1 s; t accumulates 0.001 as a substep loop does
        readings, st = suite.sample(t, x, np.zeros_like(x), rng, st)
        for name, r in readings.items():
            if r.fresh[0]:
                fresh_at[name].append(round(t, 9))
        t += 0.001
    np.testing.assert_allclose(fresh_at["imu"], np.arange(20) * 0.005)
    np.testing.assert_allclose(fresh_at["mocap"], np.arange(10) * 0.01)
    np.testing.assert_allclose(fresh_at["magnetometer"], np.arange(10) * 0.01)
    np.testing.assert_allclose(fresh_at["sonar"], [0.0, 0.04, 0.08])
    assert all(s.missed == 0 for s in st.states.values())


def test_imu_called_only_at_control_ticks_counts_missed_samples():
    imu = Imu()
    rng = np.random.default_rng(19)
    x = level_at([1.0])
    st = imu.reset(1, rng)
    for k in range(11):  # 0 … 0.1 s at 100 Hz
        r, st = imu.sample(k * 0.01, x, np.zeros_like(x), rng, st)
        assert r.fresh[0]
    assert st.missed == 10  # the instants 0.005, 0.015, …, 0.095 s
    assert st.last_index == 20


def test_sample_clock_instants():
    clock = SampleClock(200.0)
    np.testing.assert_allclose(clock.instants(0.0, 0.01), [0.005, 0.01])
    np.testing.assert_allclose(clock.instants(0.0099, 0.02), [0.01, 0.015, 0.02])
    # within 1e-6 of a period of 0.01 s counts as 0.01 s, which (t_start, t_end] excludes
    np.testing.assert_allclose(clock.instants(0.0099999999, 0.02), [0.015, 0.02])
    assert clock.index(0.1 + 0.2) == 60  # 0.30000000000000004 s is instant 60
    assert SampleClock(25.0, t0=1.0).index(0.5) < 0
    np.testing.assert_allclose(
        SensorSuite().instants(0.0, 0.04), [0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.035, 0.04]
    )


def test_held_reading_between_samples():
    mocap = Mocap()
    rng = np.random.default_rng(20)
    x = level_at([1.0])
    st = mocap.reset(1, rng)
    r0, st = mocap.sample(0.0, x, None, rng, st)
    r1, st = mocap.sample(0.004, x + 1.0, None, rng, st)
    assert not r1.fresh[0]
    np.testing.assert_array_equal(r1.value, r0.value)
    assert r1.t_sample[0] == 0.0


# -- batching and reproducibility -------------------------------------------------------------
SENSORS = [
    Mocap(MocapConfig(attitude=True)),
    Imu(ImuConfig(gyro_bias_instability_std=0.01, gyro_rate_random_walk=0.01)),
    Magnetometer(),
    Sonar(),
]


@pytest.mark.parametrize("sensor", SENSORS, ids=lambda s: s.name)
def test_batched_equals_looped_single(sensor):
    n, seed = 4, 21
    rng = np.random.default_rng(99)
    x, _ = hover_state(n, rng, z=0.0)
    x[:, 2] = [0.2, 0.8, 1.5, 3.0]
    x[:, 6:12] = rng.normal(0.0, 0.3, (n, 6))
    xdot = dynamics(x, np.array([5.0, 0.01, -0.01, 0.0]), P)
    times = np.arange(7) / sensor.rate_hz

    g = np.random.default_rng(seed)
    st = sensor.reset(n, g)
    batch = []
    for t in times:
        r, st = sensor.sample(t, x, xdot, g, st)
        batch.append(r.value)
    for i in range(n):
        gi = RowOf(seed, n, i)
        sti = sensor.reset(1, gi)
        for k, t in enumerate(times):
            ri, sti = sensor.sample(t, x[i : i + 1], xdot[i : i + 1], gi, sti)
            np.testing.assert_allclose(ri.value[0], batch[k][i], rtol=1e-14, atol=1e-15)


def run_suite(seed: int, config: SensorSuiteConfig | None = None):
    suite = SensorSuite(config)
    rng = np.random.default_rng(seed)
    x = level_at([0.5, 1.0])
    xdot = np.zeros_like(x)
    st = suite.reset(2, rng)
    out = []
    for k in range(50):
        readings, st = suite.sample(k * 0.001, x, xdot, rng, st)
        out.append(np.concatenate([r.value for r in readings.values()], axis=1))
    return np.array(out), rng


def test_reproducible_for_a_fixed_seed():
    a, _ = run_suite(42)
    b, _ = run_suite(42)
    c, _ = run_suite(43)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_no_noise_gives_exact_values_and_draws_nothing():
    cfg = SensorSuiteConfig().without_noise()
    assert not any(getattr(cfg, f).noise for f in ("mocap", "imu", "magnetometer", "sonar"))
    values, rng = run_suite(7, cfg)
    untouched = np.random.default_rng(7)
    assert rng.bit_generator.state == untouched.bit_generator.state
    last = values[-1]
    np.testing.assert_allclose(last[:, 0:3], [[0, 0, 0.5], [0, 0, 1.0]], atol=0)  # mocap
    np.testing.assert_allclose(last[:, 3:9], [[0, 0, G, 0, 0, 0]] * 2, atol=1e-12)  # imu
    np.testing.assert_allclose(last[:, 12], [0.5, 1.0])  # sonar


# -- faults -----------------------------------------------------------------------------------
def run_mocap_with(fault: Fault, n: int = 2, steps: int = 6):
    mocap = Mocap(MocapConfig(noise=False, faults=(fault,)))
    rng = np.random.default_rng(0)
    st = mocap.reset(n, rng)
    out = []
    for k in range(steps):
        x = level_at([1.0 + k] * n)
        r, st = mocap.sample(k * 0.01, x, None, rng, st)
        out.append(r)
    return out


def test_nan_fault_delivers_nan_samples_in_its_window():
    out = run_mocap_with(Fault("nan", start=0.02, stop=0.04))
    for k, r in enumerate(out):
        assert r.fresh.all() and r.valid.all()
        assert np.isnan(r.value).all() == (k in (2, 3))
    np.testing.assert_allclose(out[4].value[:, 2], 5.0)


def test_dropout_fault_stops_delivery_and_holds_for_chosen_vehicles():
    out = run_mocap_with(Fault("dropout", start=0.02, vehicles=(1,)))
    for k, r in enumerate(out):
        np.testing.assert_array_equal(r.fresh, [True, k < 2])
        np.testing.assert_allclose(r.value[:, 2], [1.0 + k, 1.0 + min(k, 1)])
        np.testing.assert_allclose(r.t_sample, [k * 0.01, min(k, 1) * 0.01])


def test_fault_on_a_row_outside_the_batch_is_an_error():
    with pytest.raises(ValueError, match=r"names a row >= the batch size 2"):
        run_mocap_with(Fault("nan", vehicles=(2,)))


def test_invalid_fault_flags_samples_and_holds_value():
    out = run_mocap_with(Fault("invalid", start=0.03, stop=0.05))
    np.testing.assert_array_equal([r.valid[0] for r in out], [1, 1, 1, 0, 0, 1])
    np.testing.assert_allclose([r.value[0, 2] for r in out], [1, 2, 3, 3, 3, 6])
    assert all(r.fresh.all() for r in out)
    np.testing.assert_allclose([r.as_update()[0, 2] for r in out], [1, 2, 3, np.nan, np.nan, 6])


def test_as_update_is_nan_between_samples_and_when_invalid():
    sonar = Sonar(SonarConfig(noise=False))
    rng = np.random.default_rng(0)
    st = sonar.reset(2, rng)
    r, st = sonar.sample(0.0, level_at([1.0, 0.1]), None, rng, st)
    np.testing.assert_allclose(r.as_update()[:, 0], [1.0, np.nan])
    r, st = sonar.sample(0.01, level_at([1.0, 1.0]), None, rng, st)  # between 25 Hz samples
    assert not r.fresh.any() and np.isnan(r.as_update()).all()


def test_gyro_bias_keeps_drifting_during_a_dropout():
    cfg = ImuConfig(gyro_rate_random_walk=0.1, faults=(Fault("dropout"),))
    imu = Imu(cfg)
    rng = np.random.default_rng(22)
    x = level_at([1.0])
    st = imu.reset(1, rng)
    for k in range(4):
        r, st = imu.sample(k * 0.005, x, np.zeros_like(x), rng, st)
        assert not r.fresh[0] and not r.valid[0]
    assert np.all(st.internal.random_walk != 0.0)


# -- validation and interface -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: ImuConfig(rate_hz=0.0), r"rate_hz must be finite and > 0"),
        (lambda: ImuConfig(accel_variance=(-1.0, 0.0, 0.0)), r"accel_variance\[0\].*>= 0"),
        (lambda: ImuConfig(gyro_variance=(1.0, 2.0)), r"gyro_variance must be a number or 3"),
        (lambda: ImuConfig(gyro_bias_correlation_time=0.0), r"gyro_bias_correlation_time\[0\]"),
        (lambda: ImuConfig(gravity=float("nan")), r"gravity must be a finite number"),
        (lambda: MocapConfig(noise="yes"), r"noise must be true or false"),
        (lambda: MocapConfig(position_variance="big"), r"position_variance must be a number"),
        (lambda: MagnetometerConfig(field_I=(0, 0, 0)), r"field_I must be a non-zero"),
        (lambda: SonarConfig(max_range=0.2), r"max_range must be > min_range \(0.3 m\)"),
        (lambda: SonarConfig(out_of_range="zero"), r"out_of_range must be one of"),
        (lambda: Fault("explode"), r"Fault.kind must be one of"),
        (lambda: Fault("nan", start=2.0, stop=1.0), r"Fault.stop must be > Fault.start"),
        (lambda: Fault("nan", vehicles=(-1,)), r"Fault.vehicles must be batch indices"),
        (lambda: MocapConfig(faults=("nan",)), r"faults\[0\] must be a Fault"),
        (lambda: MocapConfig.from_mapping({"rate": 1.0}), r"unknown MocapConfig option.*'rate'"),
        (lambda: SensorSuiteConfig.from_mapping({"gps": {}}), r"unknown sensor\(s\) \['gps'\]"),
    ],
)
def test_config_errors_name_the_field_and_range(build, match):
    with pytest.raises(SensorConfigError, match=match):
        build()


def test_config_from_mapping_round_trip():
    cfg = SensorSuiteConfig.from_mapping(
        {
            "imu": {"rate_hz": 400.0, "accel_bias": [0.1, 0.0, 0.0]},
            "sonar": {"faults": [{"kind": "dropout", "start": 1.0, "vehicles": [0]}]},
        }
    )
    assert cfg.imu.rate_hz == 400.0 and cfg.imu.accel_bias == (0.1, 0.0, 0.0)
    assert cfg.sonar.faults == (Fault("dropout", start=1.0, vehicles=(0,)),)
    assert cfg.mocap == MocapConfig()


def test_sample_rejects_wrong_shapes_and_missing_xdot():
    imu = Imu()
    rng = np.random.default_rng(0)
    st = imu.reset(2, rng)
    with pytest.raises(ValueError, match=r"x_true must have shape \(2, 12\)"):
        imu.sample(0.0, np.zeros((3, 12)), np.zeros((3, 12)), rng, st)
    with pytest.raises(ValueError, match="needs xdot_true"):
        imu.sample(0.0, np.zeros((2, 12)), None, rng, st)
    with pytest.raises(ValueError, match="batch size"):
        imu.reset(0, rng)


@pytest.mark.parametrize("sensor", SENSORS, ids=lambda s: s.name)
def test_every_sensor_conforms_to_the_protocol(sensor):
    assert isinstance(sensor, Sensor)
    assert len(sensor.units) == len(sensor.channels)
    rng = np.random.default_rng(23)
    n = 3
    x = level_at([1.0] * n)
    st = sensor.reset(n, rng)
    assert np.isnan(st.held.value).all() and not st.held.valid.any()
    reading, st = sensor.sample(0.0, x, np.zeros_like(x), rng, st)
    assert reading.value.shape == (n, len(sensor.channels))
    assert reading.valid.shape == reading.fresh.shape == reading.t_sample.shape == (n,)
    assert reading.channels == sensor.channels and reading.fresh.all()
    assert np.isfinite(reading.value).all()
