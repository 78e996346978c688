"""Speed of the closed loop beside plain baselines, in one run on one machine (issue 10, item 4).

The benchmark harness of ``quadlab bench`` (a harness, not a study: it measures the program, not
the thesis). :func:`run_bench` returns a
:class:`BenchReport` whose :meth:`~BenchReport.to_dict` is the command's JSON;
:func:`bench_architecture` (:class:`BenchResult`) times one architecture for the study's units.

Measured (each the best of ``repeat`` runs after a warm-up that loads or compiles the Numba
kernels; wall-clock, so figures from a shared machine vary — nothing is concluded from them):

* ``single_true_state_rt`` — simulated s per wall s, one vehicle, true-state feedback, a combined
  step ``[1, −1, 1, 0.5]`` for ``single_s`` simulated seconds; the slowest architecture (every
  architecture is in ``architectures``);
* ``single_estimated_rt`` — the same with the sensors and estimators of Fig. 7.1 in the loop
  (:class:`~quadlab.sim.sensing.EstimatedFeedback`, noise on) flying the thesis trajectory; the
  slowest architecture × attitude filter;
* ``batch_plant_steps_per_s`` — 1 ms plant steps per wall s for ``batch`` vehicles (each its own
  mass and inertia), true-state feedback, the slowest architecture;
* ``madgwick_single_per_s`` — Madgwick MARG updates per s for one vehicle, one call of the
  compiled kernel from Python per sample (``madgwick_single_api_per_s``: the public
  ``MadgwickFilter.step``; ``madgwick_single_in_loop_per_s``: inside compiled code, as the
  loop pays); ``madgwick_batch_per_s`` — the kernel over ``batch`` vehicles per call;
* ``control_step_us`` — what the flight software pays each 10 ms period for one vehicle:
  ``EstimationPipeline.observe`` (jerk filter on, pre-drawn sensor samples) + ``controller.step``,
  median and 99th percentile over ``periods`` periods (of the run, of ``repeat``, with the lowest
  median), the worst architecture × filter;
* ``baseline`` — a plain NumPy RK4 of the same 12-state model (one vehicle × real time and batch
  plant-steps/s, plant only), ``ahrs``'s Madgwick (if installed) and rotorpy (if installed:
  ``pip install 'quadlab[bench]'``), with the ratios of quadlab's figures to them;
* ``machine`` — CPU model, cores, load, versions;
* ``study`` (``run_bench(study=True)``) — whole ``quadlab study`` runs, each figure the best of two
  (:mod:`quadlab.bench_study`).

The compiled paths are what :func:`quadlab.sim.simulate.simulate` runs by default: one vehicle
single-threaded; a batch of at least ``quadlab.sim.loop.LANES_MIN_BATCH`` vehicles in SIMD lanes
on all of Numba's threads (``machine.numba_threads``). ``control_step_us`` times the public calls
(``observe`` + ``step``) with the samples already float64 C-contiguous, the kernels' form, as a
flight software prepares them.
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from quadlab.bench_latency import Latency, best_latency
from quadlab.bench_study import STUDY_FIGURES, StudyTimes, measure_study
from quadlab.constants import ARCHITECTURES, DEFAULT_DT, DEFAULT_SUBSTEP
from quadlab.control.factory import make_controller
from quadlab.model.params import VehicleParams, as_batch, stack_params
from quadlab.sim.references import step_reference
from quadlab.sim.simulate import simulate

__all__ = [
    "run_bench",
    "judge_targets",
    "machine_info",
    "numpy_rk4_baseline",
    "TARGETS",
    "ArchitectureSpeed",
    "Baseline",
    "BenchReport",
    "BenchResult",
    "BenchSettings",
    "Latency",
    "MachineInfo",
    "MadgwickSpeed",
    "Ratios",
    "RotorpyBaseline",
    "TargetVerdict",
    "bench_architecture",
]

ATTITUDE_FILTERS = ("madgwick", "nonlinear")
#: The issue's targets (value, "min" or "max" meaning the figure must be at least / at most).
TARGETS = {
    "single_true_state_rt": (800.0, "min"),
    "single_estimated_rt": (500.0, "min"),
    "batch_plant_steps_per_s": (20e6, "min"),
    "madgwick_single_per_s": (300e3, "min"),
    "madgwick_batch_per_s": (5e6, "min"),
    "control_step_us.p50": (20.0, "max"),
    "control_step_us.p99": (50.0, "max"),
    "study_full_s": (30.0, "max"),  # these three only with the study timings (bench_study)
    "study_quick_s": (8.0, "max"),
    "first_run_compile_s": (20.0, "max"),
}


def _best(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up: Numba cache load / compile, first-touch of buffers
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@dataclass(frozen=True)
class MachineInfo:
    """The machine of a run: CPU model, cores (all, usable by this process), 1/5/15-minute load
    average, versions, BLAS and Numba threads, platform."""

    cpu: str
    cores: int | None
    usable_cores: int | None
    load_average_1_5_15: list[float] | None
    python: str
    numpy: str
    numba: str
    openblas_threads: Any
    numba_threads: int
    platform: str


def machine_info() -> MachineInfo:
    """CPU model, cores, load and the versions that matter for speed."""
    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if "model name" in line)
    except (OSError, StopIteration):
        pass
    try:
        load = list(os.getloadavg())
    except OSError:  # pragma: no cover - not on Linux
        load = None
    try:
        usable: int | None = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        usable = os.cpu_count()
    return MachineInfo(
        cpu=cpu,
        cores=os.cpu_count(),
        usable_cores=usable,
        load_average_1_5_15=load,
        python=platform.python_version(),
        numpy=np.__version__,
        numba=numba.__version__,
        openblas_threads=_blas_threads(),
        numba_threads=numba.get_num_threads(),
        platform=platform.platform(),
    )


def _blas_threads():
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return os.environ.get("OPENBLAS_NUM_THREADS")
    return [i.get("num_threads") for i in threadpool_info()] or None


def limit_blas_threads():
    """One BLAS thread in this process, without restarting it (threadpoolctl if installed; the
    environment variable otherwise, which only helps if NumPy's BLAS has not started yet)."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(limits=1)


# -- quadlab's figures ---------------------------------------------------------------------
_REF = step_reference([1.0, -1.0, 1.0, 0.5])


def _true_state_rt(arch: str, seconds: float, repeat: int) -> float:
    p = VehicleParams.ardrone2()
    ctrl = make_controller(arch, p)
    return seconds / _best(lambda: simulate(ctrl, p, _REF, seconds), repeat)


def _grid(n: int) -> object:
    rng = np.random.default_rng(0)
    nominal = VehicleParams.ardrone2()
    scales = rng.uniform(0.8, 1.2, size=(n, 2))
    return stack_params([nominal.scaled(float(a), float(b)) for a, b in scales])


def _batch_steps(arch: str, plant, seconds: float, repeat: int) -> float:
    ctrl = make_controller(arch, VehicleParams.ardrone2())
    wall = _best(lambda: simulate(ctrl, plant, _REF, seconds), repeat)
    return plant.size * round(seconds / DEFAULT_SUBSTEP) / wall


def _estimated_rt(arch: str, attitude: str, seconds: float, repeat: int) -> float:
    from quadlab.sim.sensing import EstimatedFeedback
    from quadlab.sim.trajectory import thesis_trajectory
    from quadlab.studies.track import TRACK_SENSORS

    p = VehicleParams.ardrone2()
    traj = thesis_trajectory()
    r0 = np.asarray(traj(0.0), dtype=float)
    x0 = np.zeros(12)
    x0[0:3], x0[5] = r0[0:3], r0[3]

    # Built once, as for the true-state figure (simulate resets both): the figure is the run,
    # not the LQR/Kalman design of the controller and the filters.
    ctrl = make_controller(arch, p)
    fb = EstimatedFeedback(p, ctrl, attitude, sensors=TRACK_SENSORS)

    def run():
        simulate(ctrl, p, traj, seconds, x0, feedback=fb, seed=0)

    return seconds / _best(run, repeat)


def _madgwick(batch: int, repeat: int) -> MadgwickSpeed:
    from numba import njit

    from quadlab.estimation import MadgwickFilter
    from quadlab.estimation import attitude_kernels as K

    rng = np.random.default_rng(3)
    n_s = 20000
    gyr = 0.1 * rng.standard_normal((n_s, 1, 3))
    acc = np.array([0.0, 0.0, 9.80665]) + 0.1 * rng.standard_normal((n_s, 1, 3))
    mag = np.array([20.0, 0.0, -40.0]) + rng.standard_normal((n_s, 1, 3))
    beta, dt = 0.05, 0.005

    def kernel_calls():
        s = np.zeros((1, 7))
        s[0, 0] = 1.0
        m = np.zeros(1, dtype=np.int64)
        for k in range(n_s):
            K.madgwick_filter_rows(s, m, gyr[k], acc[k], mag[k], True, beta, dt, s, m)

    f = MadgwickFilter(beta=beta, dt=dt, use_mag=True, max_missed=None)
    n_api = 5000

    def api_calls():
        st = f.init(np.array([[1.0, 0.0, 0.0, 0.0]]))
        for k in range(n_api):
            _, st = f.step(st, gyr[k], acc[k], mag[k])

    @njit(cache=False)
    def stream(s, m, gyr, acc, mag, beta, dt):  # pragma: no cover - compiled
        for k in range(gyr.shape[0]):
            K.madgwick_filter_rows(s, m, gyr[k], acc[k], mag[k], True, beta, dt, s, m)

    def in_loop():
        s = np.zeros((1, 7))
        s[0, 0] = 1.0
        stream(s, np.zeros(1, dtype=np.int64), gyr, acc, mag, beta, dt)

    gb = 0.1 * rng.standard_normal((batch, 3))
    ab = np.array([0.0, 0.0, 9.80665]) + 0.1 * rng.standard_normal((batch, 3))
    mb = np.array([20.0, 0.0, -40.0]) + rng.standard_normal((batch, 3))
    sb = np.zeros((batch, 7))
    sb[:, 0] = 1.0
    mm = np.zeros(batch, dtype=np.int64)
    steps = 20

    def batch_calls():
        for _ in range(steps):
            K.madgwick_filter_rows(sb, mm, gb, ab, mb, True, beta, dt, sb, mm)

    return MadgwickSpeed(
        madgwick_single_per_s=n_s / _best(kernel_calls, repeat),
        madgwick_single_api_per_s=n_api / _best(api_calls, repeat),
        madgwick_single_in_loop_per_s=n_s / _best(in_loop, repeat),
        madgwick_batch_per_s=batch * steps / _best(batch_calls, repeat),
    )


# -- baselines -------------------------------------------------------------------------------
def _numpy_dynamics(x, u, m, Ix, Iy, Iz, g):
    """Eqs. (3.11)–(3.13) in plain vectorized NumPy (the baseline a user would write)."""
    phi, th, psi = x[:, 3], x[:, 4], x[:, 5]
    p, q, r = x[:, 9], x[:, 10], x[:, 11]
    sf, cf, st = np.sin(phi), np.cos(phi), np.sin(th)
    ct, sp, cp = np.cos(th), np.sin(psi), np.cos(psi)
    a = u[:, 0] / m
    out = np.empty_like(x)
    out[:, 0:3] = x[:, 6:9]
    out[:, 3] = p + (q * sf + r * cf) * st / ct
    out[:, 4] = q * cf - r * sf
    out[:, 5] = (q * sf + r * cf) / ct
    out[:, 6] = (cf * st * cp + sf * sp) * a
    out[:, 7] = (cf * st * sp - sf * cp) * a
    out[:, 8] = cf * ct * a - g
    out[:, 9] = ((Iy - Iz) * q * r + u[:, 1]) / Ix
    out[:, 10] = ((Iz - Ix) * p * r + u[:, 2]) / Iy
    out[:, 11] = ((Ix - Iy) * p * q + u[:, 3]) / Iz
    return out


def numpy_rk4_baseline(n: int, steps: int, h: float = DEFAULT_SUBSTEP) -> float:
    """Wall time of ``steps`` classical RK4 steps of ``n`` vehicles in plain NumPy, hovering."""
    p = VehicleParams.ardrone2()
    x = np.zeros((n, 12))
    x[:, 3:6] = 0.05
    u = np.zeros((n, 4))
    u[:, 0] = p.m * p.g
    par = (p.m, p.Ix, p.Iy, p.Iz, p.g)
    t0 = time.perf_counter()
    for _ in range(steps):
        k1 = _numpy_dynamics(x, u, *par)
        k2 = _numpy_dynamics(x + 0.5 * h * k1, u, *par)
        k3 = _numpy_dynamics(x + 0.5 * h * k2, u, *par)
        k4 = _numpy_dynamics(x + h * k3, u, *par)
        x = x + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
    return time.perf_counter() - t0


def _ahrs_madgwick(repeat: int) -> float | None:
    try:
        from ahrs.filters import Madgwick
    except ImportError:
        return None
    rng = np.random.default_rng(4)
    n = 3000
    gyr = 0.1 * rng.standard_normal((n, 3))
    acc = np.array([0.0, 0.0, 9.80665]) + 0.1 * rng.standard_normal((n, 3))
    mag = np.array([20.0, 0.0, -40.0]) + rng.standard_normal((n, 3))
    f = Madgwick(gain=0.05, Dt=0.005)

    def run():
        q = np.array([1.0, 0.0, 0.0, 0.0])
        for k in range(n):
            q = f.updateMARG(q, gyr=gyr[k], acc=acc[k], mag=mag[k])

    return n / _best(run, repeat)


def _rotorpy(seconds: float) -> RotorpyBaseline | None:
    try:
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    try:  # pragma: no cover - optional dependency
        vehicle = Multirotor(quad_params)
        state = vehicle.initial_state
        hover = np.full(4, math.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
        steps = round(seconds / DEFAULT_DT)
        t0 = time.perf_counter()
        for _ in range(steps):
            state = vehicle.step(state, {"cmd_motor_speeds": hover}, DEFAULT_DT)
        wall = time.perf_counter() - t0
        return RotorpyBaseline(seconds / wall, note="Multirotor.step at 10 ms, plant only")
    except Exception as exc:  # pragma: no cover - optional dependency
        return RotorpyBaseline(error=f"{type(exc).__name__}: {exc}")


# -- the whole run ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ArchitectureSpeed:
    """One architecture's figures (module docstring).

    Attributes
    ----------
    single_true_state_rt : float
        Simulated s per wall s, one vehicle, true state.
    batch_plant_steps_per_s : float
        1 ms plant steps per wall s over the batch.
    single_estimated_rt : dict
        Attitude filter → simulated s per wall s with the estimators in the loop.
    control_step_us : dict
        Attitude filter → :class:`Latency` (µs).
    """

    single_true_state_rt: float
    batch_plant_steps_per_s: float
    single_estimated_rt: dict[str, float]
    control_step_us: dict[str, Latency]


@dataclass(frozen=True)
class MadgwickSpeed:
    """Madgwick MARG updates per wall s (module docstring)."""

    madgwick_single_per_s: float
    madgwick_single_api_per_s: float
    madgwick_single_in_loop_per_s: float
    madgwick_batch_per_s: float


@dataclass(frozen=True)
class RotorpyBaseline:
    """rotorpy's ``Multirotor.step`` at 10 ms, plant only: simulated s per wall s, or the error
    it raised (JSON: only the fields that are set)."""

    single_rt: float | None = None
    note: str | None = None
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}


@dataclass(frozen=True)
class Ratios:
    """quadlab's figure over the baseline's (None when the baseline is not installed)."""

    single_true_state_vs_numpy_rk4: float
    single_estimated_vs_numpy_rk4: float
    batch_vs_numpy_rk4: float
    madgwick_single_vs_ahrs: float | None
    single_true_state_vs_rotorpy: float | None


@dataclass(frozen=True)
class Baseline:
    """The plain baselines: NumPy RK4 (simulated s per wall s, plant steps per wall s), ``ahrs``'s
    Madgwick (updates per wall s) and rotorpy (None when not installed)."""

    numpy_rk4_single_rt: float
    numpy_rk4_batch_plant_steps_per_s: float
    ahrs_madgwick_single_per_s: float | None
    rotorpy: RotorpyBaseline | None


@dataclass(frozen=True)
class TargetVerdict:
    """One figure against its target of :data:`TARGETS`."""

    value: float
    target: float
    met: bool


@dataclass(frozen=True)
class BenchSettings:
    """The run's sizes: simulated seconds (s), vehicles, periods, repeats and time steps (s)."""

    single_s: float
    estimated_s: float
    batch: int
    batch_s: float
    periods: int
    repeat: int
    dt_s: float
    substep_s: float


@dataclass(frozen=True)
class BenchReport:
    """Every figure of :func:`run_bench` (module docstring): per architecture, the slowest of
    them (the worst latency), Madgwick, the baselines, the verdicts, the settings, the machine.
    :meth:`to_dict` is ``quadlab bench --json`` (without ``command``)."""

    architectures: dict[str, ArchitectureSpeed]
    madgwick: MadgwickSpeed
    baseline: Baseline
    settings: BenchSettings
    machine: MachineInfo
    study: StudyTimes | None = None

    @property
    def single_true_state_rt(self) -> float:
        return min(a.single_true_state_rt for a in self.architectures.values())

    @property
    def batch_plant_steps_per_s(self) -> float:
        return min(a.batch_plant_steps_per_s for a in self.architectures.values())

    @property
    def single_estimated_rt(self) -> float:
        return min(min(a.single_estimated_rt.values()) for a in self.architectures.values())

    @property
    def control_step_us(self) -> Latency:
        lat = [v for a in self.architectures.values() for v in a.control_step_us.values()]
        return Latency(max(v.p50 for v in lat), max(v.p99 for v in lat))

    @property
    def ratios(self) -> Ratios:
        b = self.baseline
        rotorpy = None if b.rotorpy is None else b.rotorpy.single_rt
        ahrs = b.ahrs_madgwick_single_per_s
        return Ratios(
            single_true_state_vs_numpy_rk4=self.single_true_state_rt / b.numpy_rk4_single_rt,
            single_estimated_vs_numpy_rk4=self.single_estimated_rt / b.numpy_rk4_single_rt,
            batch_vs_numpy_rk4=self.batch_plant_steps_per_s / b.numpy_rk4_batch_plant_steps_per_s,
            madgwick_single_vs_ahrs=None
            if ahrs is None
            else self.madgwick.madgwick_single_per_s / ahrs,
            single_true_state_vs_rotorpy=None
            if rotorpy is None
            else self.single_true_state_rt / rotorpy,
        )

    def figures(self) -> dict[str, float]:
        """The figures :data:`TARGETS` names, by those names."""
        lat = self.control_step_us
        return {
            "single_true_state_rt": self.single_true_state_rt,
            "single_estimated_rt": self.single_estimated_rt,
            "batch_plant_steps_per_s": self.batch_plant_steps_per_s,
            "madgwick_single_per_s": self.madgwick.madgwick_single_per_s,
            "madgwick_batch_per_s": self.madgwick.madgwick_batch_per_s,
            "control_step_us.p50": lat.p50,
            "control_step_us.p99": lat.p99,
            **(self.study.figures() if self.study is not None else {}),
        }

    @property
    def targets(self) -> dict[str, TargetVerdict]:
        return judge_targets(self.figures())

    def to_dict(self) -> dict[str, Any]:
        b = self.baseline
        return {
            "architectures": {k: asdict(a) for k, a in self.architectures.items()},
            "single_true_state_rt": self.single_true_state_rt,
            "batch_plant_steps_per_s": self.batch_plant_steps_per_s,
            "single_estimated_rt": self.single_estimated_rt,
            "control_step_us": asdict(self.control_step_us),
            **asdict(self.madgwick),
            "baseline": {
                **asdict(self.baseline),
                "rotorpy": None if b.rotorpy is None else b.rotorpy.to_dict(),
                "ratios": asdict(self.ratios),
            },
            "targets": {k: asdict(v) for k, v in self.targets.items()},
            **({"study": self.study.to_dict()} if self.study is not None else {}),
            "settings": asdict(self.settings),
            "machine": asdict(self.machine),
        }


def run_bench(
    *,
    architectures=ARCHITECTURES,
    single_s: float = 20.0,
    estimated_s: float = 10.0,
    batch: int = 10_000,
    batch_s: float = 0.2,
    periods: int = 3000,
    repeat: int = 3,
    progress: Callable[[str], None] | None = None,
    study: bool = False,
) -> BenchReport:
    """Every figure of the module docstring (:class:`BenchReport`); ``study``: the study too."""
    say = progress or (lambda msg: None)
    for name, v in (("single_s", single_s), ("estimated_s", estimated_s), ("batch_s", batch_s)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number of seconds > 0, got {v!r}")
    if batch < 1 or periods < 10 or repeat < 1:
        raise ValueError("batch must be >= 1, periods >= 10 and repeat >= 1")
    per: dict[str, ArchitectureSpeed] = {}
    plant = _grid(batch)
    for arch in architectures:
        say(f"{arch}: one vehicle, true state")
        rt = _true_state_rt(arch, single_s, repeat)
        say(f"{arch}: {batch} vehicles")
        steps = _batch_steps(arch, plant, batch_s, max(1, repeat - 1))
        est = {}
        lat = {}
        for att in ATTITUDE_FILTERS:
            say(f"{arch}: one vehicle, estimators ({att})")
            est[att] = _estimated_rt(arch, att, estimated_s, max(1, repeat - 1))
            lat[att] = best_latency(arch, att, periods, repeat)
        per[arch] = ArchitectureSpeed(rt, steps, est, lat)
    say("Madgwick")
    mad = _madgwick(batch, repeat)
    say("baselines")
    n_single = round(min(single_s, 5.0) / DEFAULT_SUBSTEP)
    np_single = n_single * DEFAULT_SUBSTEP / numpy_rk4_baseline(1, n_single)
    np_batch_steps = 50
    np_batch = batch * np_batch_steps / numpy_rk4_baseline(batch, np_batch_steps)
    baseline = Baseline(np_single, np_batch, _ahrs_madgwick(repeat), _rotorpy(min(single_s, 5.0)))
    settings = BenchSettings(
        single_s, estimated_s, batch, batch_s, periods, repeat, DEFAULT_DT, DEFAULT_SUBSTEP
    )
    times = measure_study(say) if study else None
    return BenchReport(per, mad, baseline, settings, machine_info(), times)


def judge_targets(figures: dict[str, float]) -> dict[str, TargetVerdict]:
    """Each figure of :data:`TARGETS` that ``figures`` has (by the same names) against its
    target; the study timings are judged only when they were measured."""
    res = {}
    for key, (target, kind) in TARGETS.items():
        if key not in figures and key in STUDY_FIGURES:
            continue
        v = figures[key]
        met = v >= target if kind == "min" else v <= target
        res[key] = TargetVerdict(v, target, bool(met))
    return res


# -- per architecture (used by the study's bench units) ---------------------------------------
@dataclass(frozen=True)
class BenchResult:
    architecture: str
    single_sim_s: float
    single_wall_s: float
    batch_size: int
    batch_sim_s: float
    batch_wall_s: float

    @property
    def realtime_factor(self) -> float:
        return self.single_sim_s / self.single_wall_s

    @property
    def vehicle_steps_per_s(self) -> float:
        return self.batch_size * (self.batch_sim_s / DEFAULT_SUBSTEP) / self.batch_wall_s

    def to_dict(self) -> dict:
        return {
            "architecture": self.architecture,
            "single": {
                "sim_s": self.single_sim_s,
                "wall_s": self.single_wall_s,
                "realtime_factor": self.realtime_factor,
            },
            "batch": {
                "vehicles": self.batch_size,
                "sim_s": self.batch_sim_s,
                "wall_s": self.batch_wall_s,
                "vehicle_steps_per_s": self.vehicle_steps_per_s,
            },
        }


def _run(arch: str, params, n: int, t_final: float) -> float:
    ref = step_reference([1.0, -1.0, 1.0, 0.5])
    ctrl = make_controller(arch, VehicleParams.ardrone2())
    plant = params if n == 1 else as_batch(params, n)
    t0 = time.perf_counter()
    simulate(ctrl, plant, ref, t_final)
    return time.perf_counter() - t0


def bench_architecture(
    arch: str, single_s: float = 20.0, batch: int = 1000, batch_s: float = 2.0
) -> BenchResult:
    """Time one vehicle for ``single_s`` simulated seconds and ``batch`` vehicles for
    ``batch_s``; each the best of three runs (the least disturbed by other work)."""
    if arch not in ARCHITECTURES:
        raise ValueError(f"unknown architecture {arch!r}; allowed: {list(ARCHITECTURES)}")
    p = VehicleParams.ardrone2()
    _run(arch, p, 2, 0.1)  # compile and warm caches
    single = min(_run(arch, p, 1, single_s) for _ in range(3))
    wall_b = min(_run(arch, p, batch, batch_s) for _ in range(3))
    return BenchResult(arch, single_s, single, batch, batch_s, wall_b)
