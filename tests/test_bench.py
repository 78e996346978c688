"""``quadlab bench``: its baseline is the same model, its verdicts follow the targets, bad input
is one line on stderr with exit code 2. (Speed itself is never asserted: wall-clock figures
are measured by the command, not by a test.)"""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from quadlab.bench import (
    STUDY_FIGURES,
    TARGETS,
    _numpy_dynamics,
    judge_targets,
    machine_info,
)
from quadlab.cli import app
from quadlab.model.dynamics import dynamics
from quadlab.model.params import VehicleParams


def test_numpy_baseline_integrates_the_same_model():
    p = VehicleParams.ardrone2()
    rng = np.random.default_rng(0)
    x = rng.normal(0, 0.4, (20, 12))
    u = np.column_stack([rng.uniform(2, 6, 20), rng.normal(0, 1e-2, (20, 3))])
    got = _numpy_dynamics(x, u, p.m, p.Ix, p.Iy, p.Iz, p.g)
    np.testing.assert_allclose(got, dynamics(x, u, p), rtol=1e-13, atol=1e-13)


def test_targets_are_judged_in_the_right_direction():
    figures = {
        "single_true_state_rt": 900.0,
        "single_estimated_rt": 400.0,
        "batch_plant_steps_per_s": 25e6,
        "madgwick_single_per_s": 3e5,
        "madgwick_batch_per_s": 4e6,
        "control_step_us.p50": 19.0,
        "control_step_us.p99": 60.0,
    }
    verdicts = judge_targets(figures)
    assert {k: v.value for k, v in verdicts.items()} == figures
    met = {k: v.met for k, v in verdicts.items()}
    assert set(met) == set(TARGETS) - set(STUDY_FIGURES)  # the study timings were not measured
    assert met == {
        "single_true_state_rt": True,
        "single_estimated_rt": False,
        "batch_plant_steps_per_s": True,
        "madgwick_single_per_s": True,  # at the target counts as met
        "madgwick_batch_per_s": False,
        "control_step_us.p50": True,
        "control_step_us.p99": False,
    }


def test_machine_record():
    m = machine_info()
    assert m.cores >= 1 and m.python and m.numpy and m.numba


@pytest.mark.parametrize(
    "args, needle",
    [(["--batch", "0"], "--batch"), (["-a", "pid"], "--architecture")],
)
def test_bench_bad_input(args, needle):
    r = CliRunner().invoke(app, ["bench", "--json", *args])
    assert r.exit_code == 2
    assert needle in r.output and "Traceback" not in r.output


def test_report_takes_the_slowest_architecture_and_the_worst_latency():
    """The summary figures of ``quadlab bench --json`` from the per-architecture ones (made-up
    figures; no timing): slowest rate, worst latency, ratios to the baselines, the verdicts."""
    from quadlab.bench import (
        ArchitectureSpeed,
        Baseline,
        BenchReport,
        BenchSettings,
        Latency,
        MadgwickSpeed,
        RotorpyBaseline,
    )

    per = {
        "a": ArchitectureSpeed(1000.0, 3e7, {"madgwick": 600.0, "nonlinear": 450.0},
                               {"madgwick": Latency(10.0, 40.0), "nonlinear": Latency(12.0, 30.0)}),
        "b": ArchitectureSpeed(900.0, 4e7, {"madgwick": 700.0, "nonlinear": 800.0},
                               {"madgwick": Latency(21.0, 35.0), "nonlinear": Latency(5.0, 9.0)}),
    }  # fmt: skip
    mad = MadgwickSpeed(4e5, 2e5, 1e6, 6e6)
    settings = BenchSettings(20.0, 10.0, 100, 0.2, 3000, 3, 0.01, 0.001)
    r = BenchReport(per, mad, Baseline(10.0, 1e6, 2e4, None), settings, machine_info())
    assert r.single_true_state_rt == 900.0
    assert r.batch_plant_steps_per_s == 3e7
    assert r.single_estimated_rt == 450.0
    assert r.control_step_us == Latency(21.0, 40.0)
    assert r.ratios.single_true_state_vs_numpy_rk4 == pytest.approx(90.0)
    assert r.ratios.madgwick_single_vs_ahrs == pytest.approx(20.0)
    assert r.ratios.single_true_state_vs_rotorpy is None
    d = r.to_dict()
    assert list(d) == [
        "architectures", "single_true_state_rt", "batch_plant_steps_per_s", "single_estimated_rt",
        "control_step_us", "madgwick_single_per_s", "madgwick_single_api_per_s",
        "madgwick_single_in_loop_per_s", "madgwick_batch_per_s", "baseline", "targets",
        "settings", "machine",
    ]  # fmt: skip
    assert d["control_step_us"] == {"p50": 21.0, "p99": 40.0}
    assert d["architectures"]["a"]["control_step_us"]["nonlinear"] == {"p50": 12.0, "p99": 30.0}
    assert d["baseline"]["rotorpy"] is None and d["baseline"]["ratios"]["batch_vs_numpy_rk4"] == 30
    assert {k: v["met"] for k, v in d["targets"].items()} == {
        "single_true_state_rt": True,
        "single_estimated_rt": False,
        "batch_plant_steps_per_s": True,
        "madgwick_single_per_s": True,
        "madgwick_batch_per_s": True,
        "control_step_us.p50": False,
        "control_step_us.p99": True,
    }
    with_rotorpy = BenchReport(
        per, mad, Baseline(10.0, 1e6, None, RotorpyBaseline(300.0, note="n")), settings,
        machine_info(),
    )  # fmt: skip
    assert with_rotorpy.ratios.single_true_state_vs_rotorpy == pytest.approx(3.0)
    assert with_rotorpy.to_dict()["baseline"]["rotorpy"] == {"single_rt": 300.0, "note": "n"}


def test_study_timings_order_and_first_run_figure(tmp_path):
    """``measure_study`` runs the first quick study on an empty kernel cache, then the cached one
    twice, then the full study three times (the first compiles), all on one new cache; the
    figures are the best runs (a recorded fake runner; no timing)."""
    from quadlab.bench_study import measure_study

    calls = []
    walls = iter([41.0, 17.0, 15.0, 60.0, 33.0, 35.0])

    def run(args, env):
        calls.append((list(args), env["NUMBA_CACHE_DIR"], env["OPENBLAS_NUM_THREADS"]))
        return next(walls)

    t = measure_study(run=run)
    assert [c[0][:2] for c in calls] == [["study", "--quick"]] * 3 + [["study", "--out"]] * 3
    assert all(c[0][-1] == "--json" for c in calls)
    assert len({c[0][-2] for c in calls}) == len(calls)  # each run its own --out
    assert len({c[1] for c in calls}) == 1 and all(c[2] == "1" for c in calls)
    assert (t.quick_first_run_s, t.quick_s, t.full_s) == (41.0, 15.0, 33.0)
    assert t.first_run_compile_s == 26.0
    d = t.to_dict()
    assert d["quick_runs_s"] == (17.0, 15.0) and d["full_runs_s"] == (33.0, 35.0)
    assert (d["quick_s"], d["full_s"], d["first_run_compile_s"]) == (15.0, 33.0, 26.0)
    with pytest.raises(ValueError, match="repeat"):
        measure_study(run=run, repeat=0)
    verdicts = judge_targets(dict.fromkeys(TARGETS, 1.0) | t.figures())
    assert {k: verdicts[k].met for k in t.figures()} == {
        "study_full_s": False,
        "study_quick_s": False,
        "first_run_compile_s": False,
    }


def test_study_timings_are_judged_only_when_measured():
    figures = {k: 1.0 for k in TARGETS if k not in STUDY_FIGURES}
    assert set(judge_targets(figures)) == set(figures)


def test_a_failing_study_run_is_reported(monkeypatch):
    import subprocess

    from quadlab import bench_study

    def fake_run(cmd, **kw):
        return subprocess.CompletedProcess(cmd, 3, "", "one\ntwo\nboom: the reason\n")

    monkeypatch.setattr(bench_study.subprocess, "run", fake_run)
    with pytest.raises(RuntimeError, match="failed \\(3\\).*boom: the reason"):
        bench_study.run_command(["study", "--quick"], {})
