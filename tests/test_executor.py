"""Work units, seeds, the three executors, retries after a worker dies, and the results writer.

The work functions below are real (a noisy altitude-hold loop around the AR.Drone 2.0 hover point
from :mod:`quadlab.model`); they live at module level so that pool and Dask workers can import them.
"""

from __future__ import annotations

import io
import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from quadlab.executor import (
    PARTIAL_RESULTS_NAME,
    RESULTS_FORMAT,
    RESULTS_NAME,
    ExecutionConfig,
    RunResult,
    SweepIncomplete,
    WorkUnit,
    make_units,
    run_units,
    to_jsonable,
    unit_seed,
    write_atomic,
    write_results,
)
from quadlab.executor.backends import WORKER_ENV
from quadlab.model.actuation import hover
from quadlab.model.params import VehicleParams
from quadlab.progress import NullProgress, RichProgress

STUDY_SEED = 20240611
MASS_SCALES = (0.9, 0.95, 1.0, 1.05, 1.1, 1.15)


# ------------------------------------------------------------------ work functions (top level)


def altitude_hold(*, seed: int, mass_scale: float, crash_marker: str | None = None) -> dict:
    """Hover PWM of a scaled AR.Drone, and a PD altitude loop with noisy thrust integrated by RK4.

    If ``crash_marker`` is given and that file does not exist yet, create it and SIGKILL this
    process: the first attempt dies, the retry succeeds with the same value as an undisturbed run.
    """
    if crash_marker is not None:
        try:
            with open(crash_marker, "x"):
                pass
        except FileExistsError:
            pass
        else:
            os.kill(os.getpid(), signal.SIGKILL)
    params = VehicleParams.ardrone2().scaled(mass_scale=mass_scale)
    thrust_N, pwm = hover(params)
    rng = np.random.default_rng(seed)
    m, g, dt = params.m, params.g, 0.01
    kp, kd = 4.0, 2.5  # z'' = kp (z_ref - z) - kd z' + disturbance, z_ref = 1 m
    noise = rng.normal(0.0, 0.05, size=300)  # thrust disturbance per control period, N

    def f(x, d):
        return np.array([x[1], kp * (1.0 - x[0]) - kd * x[1] + d / m])

    x = np.zeros(2)
    zs = np.empty(noise.size)
    for k, d in enumerate(noise):  # held disturbance over each period (sampled-data)
        k1 = f(x, d)
        k2 = f(x + 0.5 * dt * k1, d)
        k3 = f(x + 0.5 * dt * k2, d)
        k4 = f(x + dt * k3, d)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        zs[k] = x[0]
    return {
        "hover_thrust_N": float(thrust_N.sum()),
        "weight_N": m * g,
        "hover_pwm": pwm.tolist(),
        "z_final_m": float(zs[-1]),
        "z_rms_last_s_m": float(np.sqrt(np.mean((zs[-100:] - 1.0) ** 2))),
        "first_noise_N": float(noise[0]),
    }


def diverges(*, seed: int, mass_scale: float) -> dict:
    """Always raises, as a study whose simulation blows up would."""
    raise FloatingPointError(f"altitude diverged for mass scale {mass_scale}")


def always_killed(*, seed: int, mass_scale: float) -> dict:
    """Kills its worker on every attempt."""
    os.kill(os.getpid(), signal.SIGKILL)
    raise AssertionError("unreachable")


def worker_threads(*, seed: int) -> dict:
    """What a worker runs with: the thread variables, OpenBLAS's thread count, and whether
    Numba's CPU target was made ready before this unit (by the fork server's preload)."""
    from numba.core.base import builtin_registry
    from numba.core.registry import cpu_target
    from threadpoolctl import threadpool_info

    from quadlab.executor.backends import WORKER_ENV

    blas = [i["num_threads"] for i in threadpool_info() if i["internal_api"] == "openblas"]
    return {
        "env": {k: os.environ.get(k) for k in WORKER_ENV},
        "openblas": blas,
        "numba_ready": builtin_registry in cpu_target.target_context._registries,
    }


def _sweep(**extra_by_id) -> tuple[WorkUnit, ...]:
    kwargs = {f"mass-{s:.2f}": {"mass_scale": s} for s in MASS_SCALES}
    for uid, extra in extra_by_id.items():
        kwargs[uid.replace("_", ".")] |= extra
    return make_units(altitude_hold, kwargs, study_seed=STUDY_SEED)


@pytest.fixture(scope="module")
def reference() -> RunResult:
    """The in-process run every executor must reproduce exactly."""
    run = run_units(_sweep(), ExecutionConfig(workers=1))
    assert run.complete
    return run


@pytest.fixture(scope="module")
def cluster():
    """A real 2-process LocalCluster. allowed-failures=0 makes the scheduler raise KilledWorker on
    the first death instead of silently rescheduling, so quadlab's own retry path is exercised."""
    dask = pytest.importorskip("dask")
    distributed = pytest.importorskip("distributed")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0"
        ) as c:
            yield c


# ------------------------------------------------------------------ seeds and units


def test_unit_seed_is_stable_and_independent_of_position():
    # Golden value: changing the derivation would silently change every published result.
    assert unit_seed(7, "mass-1.00") == unit_seed(7, "mass-1.00") == 7487834194805730258
    seeds = {unit_seed(s, uid) for s in (0, 1, 7) for uid in ("a", "b", "mass-1.00")}
    assert len(seeds) == 9
    units = make_units(
        altitude_hold, {"b": {"mass_scale": 1}, "a": {"mass_scale": 1}}, study_seed=7
    )
    assert [u.seed for u in units] == [unit_seed(7, "b"), unit_seed(7, "a")]


def test_unit_seed_matches_an_independent_seedsequence():
    import hashlib

    key = hashlib.sha256(b"mass-1.00").digest()
    words = tuple(int.from_bytes(key[i : i + 4], "little") for i in range(0, 32, 4))
    expected = np.random.SeedSequence(7, spawn_key=words).generate_state(1, np.uint64)[0]
    assert unit_seed(7, "mass-1.00") == int(expected)


def test_work_unit_validation():
    with pytest.raises(ValueError, match="top-level function"):
        WorkUnit("u", lambda *, seed: 0, {}, 1)

    def local(*, seed):
        return seed

    with pytest.raises(ValueError, match="top-level function"):
        WorkUnit("u", local, {}, 1)
    with pytest.raises(ValueError, match="must not contain 'seed'"):
        WorkUnit("u", altitude_hold, {"seed": 3}, 1)
    with pytest.raises(ValueError, match="unit_id must be non-empty"):
        WorkUnit(" u", altitude_hold, {}, 1)
    with pytest.raises(ValueError, match="study_seed must be >= 0"):
        WorkUnit.for_study("u", altitude_hold, {}, study_seed=-1)
    unit = WorkUnit.for_study("u", altitude_hold, {"mass_scale": 1.0}, study_seed=3)
    assert unit.seed == unit_seed(3, "u")
    with pytest.raises(ValueError, match=r"repeated: \['u'\]"):
        run_units([unit, unit], ExecutionConfig(workers=1))


def test_execution_config_validation():
    assert ExecutionConfig(workers=1).mode == "in-process"
    assert ExecutionConfig(workers=2).mode == "process-pool"
    assert ExecutionConfig(scheduler="tcp://127.0.0.1:8786").mode == "dask"
    with pytest.raises(ValueError, match="workers applies to the local process pool only"):
        ExecutionConfig(workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ValueError, match="tcp://HOST:PORT"):
        ExecutionConfig(scheduler="127.0.0.1:8786")
    with pytest.raises(ValueError, match="workers must be >= 1"):
        ExecutionConfig(workers=0)
    with pytest.raises(ValueError, match="retries must be an int >= 0"):
        ExecutionConfig(retries=-1)


# ------------------------------------------------------------------ executors agree


def test_in_process_values_are_real_and_keyed_in_given_order(reference):
    assert list(reference.values) == [f"mass-{s:.2f}" for s in MASS_SCALES]
    assert reference.executor == "in-process"
    v = reference.values["mass-1.00"]
    # Hover: the four rotor thrusts carry the weight (docs/errata.md item 3: 1.1675 + 1.0881 N
    # per pair).
    assert v["hover_thrust_N"] == pytest.approx(v["weight_N"], rel=1e-12)
    assert v["hover_thrust_N"] == pytest.approx(2 * (1.1675 + 1.0881), abs=5e-4)
    assert v["z_final_m"] == pytest.approx(1.0, abs=0.05)  # the PD loop settles at z_ref
    rng = np.random.default_rng(unit_seed(STUDY_SEED, "mass-1.00"))
    assert v["first_noise_N"] == rng.normal(0.0, 0.05)
    assert len({r["first_noise_N"] for r in reference.values.values()}) == len(MASS_SCALES)
    assert all(n == 1 for n in reference.attempts.values())


def test_process_pool_matches_in_process(reference):
    run = run_units(_sweep(), ExecutionConfig(workers=2))
    assert run.complete and run.failed == ()
    assert run.executor == "local process pool, 2 workers"
    assert list(run.values) == list(reference.values)
    assert run.values == reference.values


@pytest.mark.cluster
def test_dask_cluster_matches_in_process_and_pool(reference, cluster):
    run = run_units(_sweep(), ExecutionConfig(scheduler=cluster.scheduler_address))
    assert run.complete
    assert run.executor == f"dask cluster at {cluster.scheduler_address}"
    assert list(run.values) == list(reference.values)
    assert run.values == reference.values
    pool = run_units(_sweep(), ExecutionConfig(workers=2))
    assert pool.values == run.values


# ------------------------------------------------------------------ a worker dies mid-sweep


def test_process_pool_retries_a_killed_worker(reference, tmp_path):
    marker = tmp_path / "killed-once"
    units = _sweep(**{"mass-1_05": {"crash_marker": str(marker)}})
    run = run_units(units, ExecutionConfig(workers=2, retries=2))
    assert marker.exists()  # the first attempt really died
    assert run.complete, run.failure_report()
    assert run.attempts["mass-1.05"] == 2
    assert run.values == reference.values


@pytest.mark.cluster
def test_dask_cluster_retries_a_killed_worker(reference, cluster, tmp_path):
    marker = tmp_path / "killed-once"
    units = _sweep(**{"mass-0_95": {"crash_marker": str(marker)}})
    run = run_units(units, ExecutionConfig(scheduler=cluster.scheduler_address, retries=2))
    assert marker.exists()
    assert run.complete, run.failure_report()
    assert run.attempts["mass-0.95"] == 2
    assert run.values == reference.values


def test_process_pool_reports_a_unit_that_always_kills_its_worker(reference):
    doomed = WorkUnit.for_study("doomed", always_killed, {"mass_scale": 1.0}, study_seed=1)
    units = (*_sweep()[:2], doomed, *_sweep()[2:4])
    log = io.StringIO()
    progress = RichProgress("doomed", console=Console(file=log, width=200))
    run = run_units(units, ExecutionConfig(workers=2, retries=1), progress=progress)
    assert not run.complete
    assert len(run.failed) == 1, log.getvalue()
    (failure,) = run.failed  # the units that ran beside it are not blamed
    assert failure.unit_id == "doomed"
    assert failure.kind == "worker-lost"
    assert failure.error_type == "BrokenProcessPool"
    assert failure.message.startswith("its worker died on 2 runs (1 + retries=1)")
    # Two runs alone; plus one beside another unit if the pool broke with both in flight.
    assert failure.attempts in (2, 3), log.getvalue()
    innocent = [u.unit_id for u in units if u.unit_id != "doomed"]
    assert list(run.values) == innocent
    assert run.values == {k: reference.values[k] for k in innocent}
    assert "1 of 5 units failed" in run.failure_report()


# ------------------------------------------------------------------ ordinary exceptions


def _with_diverging_unit() -> tuple[WorkUnit, ...]:
    bad = WorkUnit.for_study("mass-9.99", diverges, {"mass_scale": 9.99}, study_seed=STUDY_SEED)
    return _sweep()[:2] + (bad,) + _sweep()[2:]


def _check_diverging_report(run: RunResult, reference: RunResult) -> None:
    assert not run.complete
    (failure,) = run.failed
    assert failure.unit_id == "mass-9.99"
    assert failure.kind == "exception"
    assert failure.error_type == "FloatingPointError"
    assert failure.message == "altitude diverged for mass scale 9.99"
    assert failure.attempts == 1 and run.attempts["mass-9.99"] == 1  # not retried
    assert "in diverges" in failure.traceback and "FloatingPointError" in failure.traceback
    assert run.values == reference.values
    with pytest.raises(SweepIncomplete, match="1 of 7 units failed"):
        run.require_complete()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_raising_unit_is_reported_not_retried(reference, workers):
    run = run_units(_with_diverging_unit(), ExecutionConfig(workers=workers, retries=3))
    _check_diverging_report(run, reference)


@pytest.mark.cluster
def test_a_raising_unit_is_reported_on_dask(reference, cluster):
    config = ExecutionConfig(scheduler=cluster.scheduler_address, retries=3)
    _check_diverging_report(run_units(_with_diverging_unit(), config), reference)


# ------------------------------------------------------------------ writing results


def test_write_results_complete(reference, tmp_path):
    (tmp_path / PARTIAL_RESULTS_NAME).write_text("{}")  # stale partial from an earlier run
    path = write_results(reference, tmp_path, study={"name": "demo", "seed": STUDY_SEED})
    assert path == tmp_path / RESULTS_NAME
    assert not (tmp_path / PARTIAL_RESULTS_NAME).exists()
    doc = json.loads(path.read_text())
    assert doc["format"] == RESULTS_FORMAT and doc["complete"] is True and doc["failed"] == []
    assert doc["study"] == {"name": "demo", "seed": STUDY_SEED}
    assert [u["unit_id"] for u in doc["units"]] == list(reference.values)
    first = doc["units"][0]
    assert first["seed"] == unit_seed(STUDY_SEED, "mass-0.90")
    assert first["function"] == "test_executor:altitude_hold"
    assert first["kwargs"] == {"mass_scale": 0.9}
    assert first["value"] == reference.values["mass-0.90"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [RESULTS_NAME]  # no temp files left


def test_write_results_refuses_to_mark_a_failed_sweep_complete(reference, tmp_path):
    (tmp_path / RESULTS_NAME).write_text('{"complete": true}')  # stale complete result
    run = run_units(_with_diverging_unit(), ExecutionConfig(workers=1))
    with pytest.raises(SweepIncomplete, match=r"partial results written to .*results\.partial"):
        write_results(run, tmp_path, study={"name": "demo"})
    assert not (tmp_path / RESULTS_NAME).exists()
    doc = json.loads((tmp_path / PARTIAL_RESULTS_NAME).read_text())
    assert doc["complete"] is False
    assert doc["error"].startswith("INCOMPLETE: 1 of 7 units failed")
    (failure,) = doc["failed"]
    assert failure["unit_id"] == "mass-9.99" and failure["kind"] == "exception"
    assert "FloatingPointError" in failure["traceback"]
    statuses = {u["unit_id"]: u["status"] for u in doc["units"]}
    assert statuses.pop("mass-9.99") == "failed" and set(statuses.values()) == {"ok"}


def test_write_atomic_leaves_the_old_file_on_error(tmp_path, monkeypatch):
    target = tmp_path / "out" / "report.html"
    write_atomic(target, "old")
    assert target.read_text() == "old"

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_atomic(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in target.parent.iterdir()] == ["report.html"]


def test_to_jsonable():
    assert to_jsonable({"a": np.arange(3), "b": (np.float64(0.5), np.nan), 3: np.bool_(True)}) == {
        "a": [0, 1, 2],
        "b": [0.5, None],
        "3": True,
    }
    assert to_jsonable(VehicleParams.ardrone2())["m"] == VehicleParams.ardrone2().m
    # one rule with the CLI's JSON (quadlab.io_edge): a complex number is [real, imag]
    assert to_jsonable(np.complex128(1 - 2j)) == [1.0, -2.0]
    with pytest.raises(TypeError, match="cannot write a builtins.object to JSON"):
        to_jsonable(object())


def test_a_serialization_error_writes_nothing(tmp_path):
    unit = WorkUnit.for_study("u", altitude_hold, {"mass_scale": 1.0}, study_seed=1)
    run = RunResult((unit,), {"u": object()}, {"u": 1}, (), "in-process", 0.0)
    with pytest.raises(TypeError, match="value of unit 'u'"):
        write_results(run, tmp_path)
    assert list(Path(tmp_path).iterdir()) == []


# ------------------------------------------------------------------ progress


def test_rich_progress_counts_units_and_reports_failures():
    buf = io.StringIO()
    progress = RichProgress("demo", console=Console(file=buf, width=120, force_terminal=False))
    run = run_units(_with_diverging_unit(), ExecutionConfig(workers=1), progress=progress)
    out = buf.getvalue()
    assert not run.complete
    assert "unit mass-9.99 failed" in out
    assert "7/7" in out and "1 failed" in out and "elapsed" in out and "left" in out


def test_progress_goes_to_stderr_and_null_progress_is_silent(capsys):
    run_units(_sweep()[:2], ExecutionConfig(workers=1), progress=RichProgress("demo"))
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "2/2" in captured.err
    run_units(_sweep()[:2], ExecutionConfig(workers=1), progress=NullProgress())
    run_units(_sweep()[:2], ExecutionConfig(workers=1))
    assert capsys.readouterr() == ("", "")


# ------------------------------------------------------------------ the workers' environment

_POOL_SCRIPT = """
import json, os, sys
sys.path.insert(0, sys.argv[1])
from quadlab.executor import ExecutionConfig, run_units, start_pool_server_for
from quadlab.executor.units import make_units
from test_executor import worker_threads
before = dict(os.environ)
start_pool_server_for(["test_executor", "quadlab._numba_target"], ExecutionConfig(workers=2))
units = make_units(worker_threads, {"a": {}, "b": {}}, study_seed=0)
run = run_units(units, ExecutionConfig(workers=2))
print(json.dumps({"values": run.values, "parent_env_unchanged": dict(os.environ) == before}))
"""


@pytest.mark.parametrize("caller_sets", [None, "2"])
def test_pool_workers_get_one_blas_thread_unless_the_caller_chose(caller_sets):
    """N workers on N cores: each worker's BLAS runs one thread (WORKER_ENV, set in the fork
    server's environment only), unless the caller's environment says otherwise; the preloaded
    quadlab._numba_target has filled Numba's tables before the first unit."""
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in WORKER_ENV}
    if caller_sets is not None:
        env["OPENBLAS_NUM_THREADS"] = caller_sets
    proc = subprocess.run(
        [sys.executable, "-c", _POOL_SCRIPT, str(Path(__file__).parent)],
        env=env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["parent_env_unchanged"]
    want = caller_sets or "1"
    for value in out["values"].values():
        assert value["env"] == {**WORKER_ENV, "OPENBLAS_NUM_THREADS": want}
        # (OpenBLAS runs at most a thread per core)
        assert value["openblas"] and set(value["openblas"]) == {min(int(want), os.cpu_count())}
        assert value["numba_ready"]
