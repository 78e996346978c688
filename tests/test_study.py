"""``quadlab study``: the Bode plots of Fig. 7.7, the orchestration, and executor independence."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

from quadlab.analysis.bode import outer_loop, run_bode
from quadlab.analysis.sampled_loop import integral_loop_controller
from quadlab.constants import ARCHITECTURES as ARCHS
from quadlab.constants import DEFAULT_DT
from quadlab.control.base import StateEstimate
from quadlab.control.designs import design_all
from quadlab.control.factory import make_controller
from quadlab.executor import (
    PARTIAL_RESULTS_NAME,
    ExecutionConfig,
    SweepIncomplete,
    WorkUnit,
    run_units,
    to_jsonable,
    unit_seed,
)
from quadlab.io_edge import load_result
from quadlab.linear import height, x_inertial
from quadlab.model.params import VehicleParams
from quadlab.report import format_number, render_html
from quadlab.report.sections import build_report
from quadlab.studies.ranking import compare_architectures
from quadlab.studies.study import (
    REPORT_NAME,
    RunInfo,
    plan_study,
    run_study,
    study_units,
)

# ------------------------------------------------------------------ Bode plots (Fig. 7.7)


@pytest.fixture(scope="module")
def bode():
    return run_bode()


def test_reference_to_output_is_0_db_at_dc_with_about_1_rad_s_bandwidth(bode):
    # Section 7.1.1: "the static gain of the reference to the output transfer function is 0 dB
    # for all position subsystems" and they "track frequencies up to roughly 1 rad/s".
    for sub in ("height", "x", "y"):
        for plant in ("design", "cascade") if sub != "height" else ("design",):
            r = bode.get(sub, "ref-output", plant)
            assert abs(r.dc_gain_db) < 1e-9, (sub, plant)
            assert 0.6 < r.bandwidth_rad_s < 1.2, (sub, plant, r.bandwidth_rad_s)
            # the -3 dB point is where the computed response crosses -3 dB
            k = np.searchsorted(r.omega_rad_s, r.bandwidth_rad_s)
            assert r.magnitude_db[k - 1] > -3.0 > r.magnitude_db[k]
    # the x and y outer loops share their design (Table 7.8): identical on the design model
    x, y = bode.get("x", "ref-output"), bode.get("y", "ref-output")
    np.testing.assert_allclose(x.magnitude_db, y.magnitude_db, atol=1e-9)


def test_actuation_is_band_pass_and_attenuated_and_noise_is_attenuated_at_high_frequency(bode):
    for sub in ("height", "x", "y"):
        act = bode.get(sub, "ref-actuation")
        assert act.dc_gain_db == -math.inf  # double-integrator plant: no steady actuation
        assert act.peak_db < 0.0  # "the reference is always attenuated" (Section 7.1.1)
        assert act.omega_rad_s[0] < act.peak_rad_s < act.omega_rad_s[-1]  # band-pass
        noise = bode.get(sub, "noise-output")
        assert abs(noise.dc_gain_db) < 1e-9  # a constant offset passes, as integral action must
        at_30 = np.interp(30.0, noise.omega_rad_s, noise.magnitude_db)
        assert at_30 < -30.0, (sub, at_30)


def _zoh(sys, dt):
    """ZOH discretization by the block matrix exponential (independent of python-control)."""
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    n, m = B.shape
    M = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return M[:n, :n], M[:n, n:]


def _amplitude(t, y, w):
    """Complex amplitude of the sinusoid at w in y (least squares on sin/cos)."""
    X = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    c, s, _ = np.linalg.lstsq(X, y, rcond=None)[0]
    return complex(c, -s)


def _run_real_controller(subsystem, w, channel, seconds=60.0):
    """The lqr-cascade controller itself on the linear ZOH plant, a sinusoid at w (rad/s) on the
    reference or on the position measurement; returns (time, output, input-sinusoid)."""
    p = VehicleParams.ardrone2()
    ctrl = make_controller("lqr-cascade", p)
    dt = DEFAULT_DT
    if subsystem == "height":
        Ad, Bd = _zoh(height(p), dt)
        idx, ref_col, u_col = {0: 2, 1: 8}, 2, 0
    else:  # x with the inner pitch loop: [x, vx, θ, θ̇] driven by τθ (3.39)
        Ad, Bd = _zoh(x_inertial(p), dt)
        idx, ref_col, u_col = {0: 0, 1: 6, 2: 4, 3: 10}, 0, 2
    K = int(seconds / dt) + 1
    t = np.arange(K) * dt
    s = np.zeros(Ad.shape[0])
    X = np.zeros((1, 12))
    ctrl.reset(StateEstimate(X.copy()), np.zeros((1, 4)))
    y = np.empty(K)
    drive = np.sin(w * t)
    for k in range(K):
        X[:] = 0.0
        for i, j in idx.items():
            X[0, j] = s[i]
        ref = np.zeros((1, 4))
        if channel == "r":
            ref[0, ref_col] = drive[k]
        else:
            X[0, idx[0]] += drive[k]  # measurement noise on the position
        u = ctrl.step(t[k], StateEstimate(X), ref)[0, u_col]
        if subsystem == "height":
            u -= p.m * p.g  # u_z = T − m g (3.23)
        y[k] = s[0]
        s = Ad @ s + Bd[:, 0] * u
    return t, y, drive


@pytest.mark.parametrize(
    ("subsystem", "plant", "channel", "w"),
    [
        ("height", "design", "r", 0.5),
        ("height", "design", "n", 3.0),
        ("x", "cascade", "r", 1.0),
        ("x", "cascade", "n", 4.0),
    ],
)
def test_bode_matches_the_controller_running_on_the_linear_plant(subsystem, plant, channel, w):
    # Independent check of the whole construction (ZOH, gain layout, integrator rule, inner
    # loop): the real LQRCascade controller driven by a sinusoid, its steady-state output
    # amplitude and phase against the closed loop's frequency response at z = e^{jω dt}.
    loop = outer_loop(subsystem, plant=plant)
    G = complex(np.squeeze(loop["y", channel](np.exp(1j * w * DEFAULT_DT))))
    t, y, drive = _run_real_controller(subsystem, w, channel)
    tail = t > 40.0
    got = _amplitude(t[tail], y[tail], w) / _amplitude(t[tail], drive[tail], w)
    assert abs(got - G) < 1e-6 * max(1.0, abs(G)), (got, G)


def test_integrator_rules_and_validation():
    K = np.array([2.0, 3.0, -1.0])
    back = integral_loop_controller(K, 0.01, "backward", "c")
    fwd = integral_loop_controller(K, 0.01, "forward", "c")
    # backward: ζ_k = q_k − dt y_k feeds y straight through (K_ζ dt more on the y gain)
    assert back.D[0, 1] == pytest.approx(-(2.0 + 1.0 * 0.01))
    assert fwd.D[0, 1] == pytest.approx(-2.0)
    assert back.input_labels == ["r", "s0", "s1", "n"]
    with pytest.raises(ValueError, match="integrator rule must be one of"):
        integral_loop_controller(K, 0.01, "trapezoid")
    with pytest.raises(ValueError, match="subsystem must be one of"):
        outer_loop("yaw")
    with pytest.raises(ValueError, match="plant must be 'design' or 'cascade'"):
        outer_loop("x", plant="ideal")


def test_bode_frame_has_units_in_names(bode):
    frame = bode.to_frame()
    assert {"omega_rad_s", "magnitude_db", "phase_deg", "gain_unit"} <= set(frame.columns)
    assert len(frame) == 15 * 400  # 3 height + 2×3 x + 2×3 y responses × 400 frequencies
    doc = json.loads(json.dumps(bode.to_dict()))
    act = [r for r in doc["responses"] if r["channel"] == "ref-actuation"]
    assert all(r["dc_gain_db"] is None for r in act)  # −∞ dB is written as null


# ------------------------------------------------------------------ the study (quick run)


_QUICK_RUNS: dict = {}  # output directory -> StudyResult, shared by the modules of a session


def quick_study_dir(tmp_path_factory) -> tuple:
    """Run ``run_study(quick=True)`` on a 2-process pool once per test session; return
    ``(out_dir, StudyResult)``. The browser test module reuses the same run."""
    out = tmp_path_factory.getbasetemp() / "quick-study"
    if out not in _QUICK_RUNS:
        _QUICK_RUNS[out] = run_study(
            out, quick=True, config=ExecutionConfig(workers=2), progress=False
        )
    return out, _QUICK_RUNS[out]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out, result = quick_study_dir(tmp_path_factory)
    doc = json.loads((out / "results.json").read_text())
    return out, result, doc


def _values(doc: dict) -> dict:
    return {u["unit_id"]: u["value"] for u in doc["units"]}


def test_quick_study_writes_report_results_and_data(quick):
    out, result, doc = quick
    assert (out / REPORT_NAME).stat().st_size > 100_000
    assert not (out / PARTIAL_RESULTS_NAME).exists()
    assert doc["format"] == "quadlab.results/1" and doc["complete"] is True
    assert doc["study"]["quick"] is True and doc["study"]["track_duration_s"] == 15.0
    ids = [u["unit_id"] for u in doc["units"]]
    assert ids == [u.unit_id for u in study_units(plan_study(quick=True))]
    assert len(ids) == 30 and all(u["status"] == "ok" for u in doc["units"])
    assert all(u["seed"] == unit_seed(0, u["unit_id"]) for u in doc["units"])
    # the run said so in the report, and --json gets a compact summary
    html = (out / REPORT_NAME).read_text(encoding="utf-8")
    assert "(quick run)" in html and "QUICK RUN" in html
    d = json.loads(json.dumps(result.to_dict()))
    assert d["complete"] is True and d["quick"] is True and d["n_units"] == 30
    assert [r["architecture"] for r in d["ranking"]] == [
        r["architecture"] for r in doc["study"]["ranking"]
    ]
    assert d["report"] == str(out / REPORT_NAME) and d["n_data_files"] == len(result.data_files)
    assert len(json.dumps(d)) < 5_000  # a summary, not the data

    data = out / "data"
    for a in ARCHS:
        assert (data / f"robustness-{a}.parquet").exists()
        assert (data / f"track-{a}.parquet").exists()
        assert (data / f"track-{a}-estimates.parquet").exists()
    for name in ("design-eigenvalues", "step-metrics", "track-rmse", "ranking", "bode-summary"):
        assert (data / f"{name}.csv").exists(), name
    # every file written is one of the registry's, and every kind of the registry is written
    from quadlab.report.files import DATA_FILES, output_file

    kinds = {output_file(p.name) for p in data.iterdir()}
    assert None not in kinds and kinds == set(DATA_FILES)
    step = load_result(data / "step-lqr-cascade-x.parquet")
    assert step.controller_name == "lqr-cascade" and step.time[-1] == pytest.approx(12.0)
    # every step file is there, one per (architecture, subsystem)
    n_steps = sum(len(v["subsystems"]) for k, v in _values(doc).items() if k.startswith("step-"))
    assert len(list(data.glob("step-*.parquet"))) == n_steps == 32  # 4 + 6 + 6 + 6 + 4 + 6


def test_quick_study_tunes_and_reports_beside_the_thesis(quick):
    from quadlab.control.designs import design_architecture, weights_from_config
    from quadlab.io_edge import read_toml

    out, _result, doc = quick
    values = _values(doc)
    html = (out / REPORT_NAME).read_text(encoding="utf-8")
    for a, sub in (
        ("lqr-cascade", "height"),
        ("lqr-cascade", "x"),
        ("fl-static", "height"),
        ("fl-static", "x"),
    ):
        t = values[f"tune-{a}-{sub}"]
        assert t["thesis"]["cost"] == pytest.approx(1.0)
        assert f'data-table="tune-{a}-{sub}"' in html
        assert format_number(t["tuned"]["cost"], 3) in html
        weights = weights_from_config(read_toml(out / "data" / f"tuned-{a}-{sub}.toml"))
        d = design_architecture(a, weights=weights[a])
        np.testing.assert_allclose(d[sub].K, t["tuned"]["K"], rtol=1e-12)


def test_quick_study_numbers_are_this_runs_and_consistent_across_files(quick):
    import pandas as pd

    out, _, doc = quick
    values = _values(doc)
    # the designs in results.json are an independent design_all() here, to the last bit
    ours = to_jsonable({a: d.to_dict() for a, d in design_all().items()})
    assert values["design"] == ours
    # the RMSE table on disk is the tracking units' numbers; the flown time is the quick 15 s
    rmse = pd.read_csv(out / "data" / "track-rmse.csv").set_index("architecture")
    for a in ARCHS:
        v = values[f"track-{a}"]
        assert rmse.loc[a, "rmse_x_m"] == v["rmse"]["x_m"]
        assert rmse.loc[a, "rmse_yaw_deg"] == v["rmse"]["yaw_deg"]
        assert rmse.loc[a, "duration_s"] == pytest.approx(15.0)
        res = load_result(out / "data" / f"track-{a}.parquet")
        err = res.states[0, :, 2] - res.references[0, :, 2]
        assert math.sqrt(np.mean(err**2)) == pytest.approx(v["rmse"]["z_m"], rel=1e-12)
    # the ranking's robustness fraction is the grid's own count
    for r in doc["study"]["ranking"]:
        cells = values[f"robustness-{r['architecture']}"]["cells"]
        assert len(cells) == 6
        assert r["robust_fraction"] == sum(c["meets_criteria"] for c in cells) / 6
    ranks = [r["rank"] for r in doc["study"]["ranking"]]
    scores = [r["score"] for r in doc["study"]["ranking"]]
    assert scores == sorted(scores)
    # places: 1-based, equal scores share the first one's place, and say so
    for i, r in enumerate(doc["study"]["ranking"]):
        tied = [j for j, s in enumerate(scores) if s == scores[i]]
        assert ranks[i] == tied[0] + 1
        assert r["tied"] == (len(tied) > 1) and r["place"] == f"{ranks[i]}{'=' * r['tied']}"
    # computation is ranked on the operation count, which is the bench unit's, and counting
    # again in this process (not the pool worker that ran the unit) gives the same number
    from quadlab.analysis.opcount import controller_operations

    for r in doc["study"]["ranking"]:
        ops = values[f"bench-{r['architecture']}"]["controller_operations"]
        assert r["controller_operations"] == ops and ops > 1000
        assert controller_operations(r["architecture"]) == ops
        assert "controller_step_s" not in r  # timings are reported, never ranked


#: Units of the quick study rerun in this process: one linear and one nonlinear architecture
#: through every kind of unit except the wall-clock benchmarks (the whole study would double the
#: test time; every unit kind and both seeded and deterministic units are covered).
IDENTITY_UNITS = (
    "track-lqr-cascade",
    "track-fl-cascade",
    "design",
    "bode-lqr-cascade",
    "robustness-lqr-cascade",
    "step-lqr-cascade",
    "robustness-fl-cascade",
    "step-fl-cascade",
)


def test_a_full_run_report_says_full_and_flags_differences_from_table_7_32(quick):
    # The report's full-run wording on this run's values (the full study takes minutes): no quick
    # markers, and RMSE more than 10 % from Table 7.32 flagged with the measured cause.
    _, result, _ = quick
    sv = result.values
    plan = dataclasses.replace(sv.plan, quick=False, track_duration_s=None, figure_architectures=())
    sv = dataclasses.replace(sv, plan=plan)
    comparison = compare_architectures(sv)
    info = RunInfo(executor="in-process", n_units=30, sweep_s=1.0, attempts={}, seeds={})
    report = build_report(sv, comparison, info)
    html = render_html(report)
    assert "quick run" not in html.lower() and report.meta["run"] == "full"
    assert "differs from Table 7.32 by more than 10%" in html
    assert [s.section_id for s in report.sections][0] == "comparison"


def test_no_figure_of_the_report_has_clipped_or_overlapping_text(quick):
    # Every figure of the quick report, laid out as the report lays it out and drawn at its dpi:
    # no text past the figure's edge, none on another axes' text or plotting area.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from quadlab.report.document import Plot, iter_blocks
    from quadlab.report.layout import layout_problems

    _, result, _ = quick
    sv = result.values
    info = RunInfo(executor="in-process", n_units=30, sweep_s=1.0, attempts={}, seeds={})
    report = build_report(sv, compare_architectures(sv), info)
    plots = [b for s in report.sections for b in iter_blocks(s.blocks) if isinstance(b, Plot)]
    assert len(plots) >= 20
    found = {}
    for plot in plots:
        fig = plot.figure
        fig.dpi = plot.dpi
        FigureCanvasAgg(fig).draw()
        if problems := layout_problems(fig):
            found[plot.figure_id] = problems
    assert found == {}


def test_results_are_identical_in_process_and_on_a_2_process_pool(quick):
    # Units of the quick study rerun in this process, against the pool run's results.json and
    # its time series on disk, exactly.
    out, _, doc = quick
    units = [u for u in study_units(plan_study(quick=True)) if u.unit_id in IDENTITY_UNITS]
    assert len(units) == len(IDENTITY_UNITS)
    run = run_units(units, ExecutionConfig(workers=1))
    assert run.complete and run.executor == "in-process"
    pool = _values(doc)
    for uid, value in run.values.items():
        summary = value.to_dict() if hasattr(value, "to_dict") else value
        assert to_jsonable(summary) == pool[uid], uid
    for a in ("lqr-cascade", "fl-cascade"):
        disk = load_result(out / "data" / f"track-{a}.parquet")
        here = run.values[f"track-{a}"].result
        np.testing.assert_array_equal(disk.states, here.states)
        np.testing.assert_array_equal(disk.u_commanded, here.u_commanded)
    assert doc["run"]["executor"] == "local process pool, 2 workers"


@pytest.mark.cluster
def test_robustness_sweep_on_a_dask_cluster_matches_the_local_run():
    distributed = pytest.importorskip("distributed")
    wanted = ("robustness-lqr-single", "robustness-fl-static", "robustness-fl-dynamic")
    units = [u for u in study_units(plan_study(quick=True)) if u.unit_id in wanted]
    assert len(units) == 3
    local = run_units(units, ExecutionConfig(workers=1))
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0"
    ) as cluster:
        remote = run_units(units, ExecutionConfig(scheduler=cluster.scheduler_address))
    assert remote.complete and remote.executor.startswith("dask cluster at tcp://")
    assert list(remote.values) == list(local.values) == [u.unit_id for u in units]
    for uid in local.values:
        assert to_jsonable(remote.values[uid].to_dict()) == to_jsonable(local.values[uid].to_dict())
        np.testing.assert_array_equal(
            remote.values[uid].result.states, local.values[uid].result.states
        )


def failing_unit(*, seed: int) -> dict:
    """A unit whose function raises (module level, so it is importable as a work unit)."""
    raise FloatingPointError("vehicle left the bounds at t = 3.2 s")


def ok_unit(*, seed: int) -> dict:
    return {"seed": seed}


def test_an_incomplete_study_writes_partial_results_and_no_report(tmp_path, monkeypatch):
    import quadlab.studies.study as study

    def units(plan):
        return (
            WorkUnit.for_study("design", ok_unit, {}, study_seed=plan.seed),
            WorkUnit.for_study("track-fl-cascade", failing_unit, {}, study_seed=plan.seed),
        )

    monkeypatch.setattr(study, "study_units", units)
    # what an earlier complete run left behind
    (tmp_path / "data").mkdir()
    for stale in (
        "results.json",
        REPORT_NAME,
        "data/step-lqr-single-x.parquet",
        "data/ranking.csv",
    ):
        (tmp_path / stale).write_text("old")
    with pytest.raises(SweepIncomplete, match=r"track-fl-cascade.*FloatingPointError.*3\.2 s"):
        run_study(tmp_path, quick=True, config=ExecutionConfig(workers=1), progress=False)
    partial = json.loads((tmp_path / PARTIAL_RESULTS_NAME).read_text())
    assert partial["complete"] is False and partial["error"].startswith("INCOMPLETE: 1 of 2")
    assert [u["status"] for u in partial["units"]] == ["ok", "failed"]
    for gone in ("results.json", REPORT_NAME, "data/step-lqr-single-x.parquet", "data/ranking.csv"):
        assert not (tmp_path / gone).exists(), gone


def test_weights_reach_the_tracking_units():
    from quadlab.studies.study import track_unit

    p = VehicleParams.ardrone2()
    base = track_unit(seed=0, architecture="lqr-cascade", params=p, duration_s=3.0)
    tuned = track_unit(
        seed=0,
        architecture="lqr-cascade",
        params=p,
        duration_s=3.0,
        weights={"lqr-cascade": {"height": {"Q": [50, 1, 30]}}},
    )
    other = track_unit(
        seed=0,
        architecture="lqr-cascade",
        params=p,
        duration_s=3.0,
        weights={"fl-static": {"height": {"Q": [50, 1, 30]}}},
    )
    assert tuned.rmse["z_m"] != base.rmse["z_m"]
    assert other.rmse == base.rmse
    with pytest.raises(ValueError, match=r"unknown architecture\(s\) \['pid'\]"):
        plan_study(quick=True, weights={"pid": {}})
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        plan_study(seed=-1)


def _fake_values(rmse_x, meets, var_scale, ops, diverged=(), step_us=None):
    """A StudyValues-like object with just what compare_architectures reads; ``step_us`` the
    wall times (default: all 100 µs)."""
    from types import SimpleNamespace

    archs = tuple(f"a{i}" for i in range(len(rmse_x)))
    step_us = [100.0] * len(archs) if step_us is None else step_us
    tracks = {
        a: SimpleNamespace(
            rmse={"x_m": rmse_x[i], "y_m": 0.0, "z_m": 0.0, "yaw_deg": 0.1},
            actuation_variance={
                "T_N2": 1e-4 * var_scale[i],
                "tau_phi_N2m2": 1e-6 * var_scale[i],
                "tau_theta_N2m2": 2e-6 * var_scale[i],
                "tau_psi_N2m2": 3e-6 * var_scale[i],
            },
            result=SimpleNamespace(diverged=np.array([a in diverged])),
        )
        for i, a in enumerate(archs)
    }
    robustness = {
        a: SimpleNamespace(
            cells=[SimpleNamespace(meets_criteria=k < meets[i], stable=True) for k in range(4)]
        )
        for i, a in enumerate(archs)
    }
    bench = {
        a: SimpleNamespace(
            controller_operations=ops[i],
            controller_step_s=step_us[i] * 1e-6,
            closed_loop_step_s=10 * step_us[i] * 1e-6,
        )
        for i, a in enumerate(archs)
    }
    plan = SimpleNamespace(architectures=archs)
    return SimpleNamespace(plan=plan, tracks=tracks, robustness=robustness, bench=bench)


def test_ranking_is_the_mean_of_four_ranks_with_ties_shared_and_divergence_last():
    sv = _fake_values(
        rmse_x=[0.05, 0.02, 0.03, 0.01],
        meets=[4, 2, 2, 0],
        var_scale=[1.0, 4.0, 2.0, 8.0],
        ops=[1000, 3000, 2000, 500],
        diverged=("a3",),
    )
    c = compare_architectures(sv)
    rows = c.rows
    assert [rows[a].ranks["tracking"] for a in ("a0", "a1", "a2", "a3")] == [3.0, 1.0, 2.0, 4.0]
    assert [rows[a].ranks["robustness"] for a in ("a0", "a1", "a2", "a3")] == [1.0, 2.5, 2.5, 4.0]
    assert [rows[a].ranks["actuation"] for a in ("a0", "a1", "a2", "a3")] == [1.0, 3.0, 2.0, 4.0]
    assert [rows[a].ranks["computation"] for a in ("a0", "a1", "a2", "a3")] == [2.0, 4.0, 3.0, 1.0]
    assert math.isnan(rows["a3"].position_rmse_m)  # diverged: no error to rank, ranks last
    # the actuation index is the variance relative to the median architecture, unit-free:
    # var_scale / median(1, 2, 4, 8) = var_scale / 3 for every one of the four quantities
    assert rows["a2"].actuation_index == pytest.approx(2.0 / 3.0)
    assert [r.architecture for r in c.ranking] == ["a0", "a2", "a1", "a3"]
    assert [r.score for r in c.ranking] == [1.75, 2.375, 2.625, 3.25]
    assert [r.place for r in c.ranking] == ["1", "2", "3", "4"]


def test_equal_scores_share_a_place_and_no_best_is_picked_out_of_a_tie():
    from quadlab.report.sentences import names_text, summary_sentences

    # a1 and a2 mirror each other (tracking 1/3 against 3/1): the same mean rank
    sv = _fake_values(
        rmse_x=[0.02, 0.01, 0.03, 0.04],
        meets=[4, 2, 2, 0],
        var_scale=[1.0, 4.0, 2.0, 8.0],
        ops=[1000, 3000, 2000, 500],
    )
    c = compare_architectures(sv)
    scores = {r.architecture: r.score for r in c.ranking}
    assert scores["a1"] == scores["a2"]
    by = {r.architecture: r for r in c.ranking}
    assert by["a1"].place == by["a2"].place == "2=" and by["a1"].tied
    assert by["a1"].rank == by["a2"].rank == 2 and by["a3"].rank == 4
    assert names_text(["a1", "a2"]) == "a1 and a2 (tied)"
    sv.plan.architectures = ("lqr-x", "fl-a", "fl-b", "lqr-y")
    for old, new in zip(("a0", "a1", "a2", "a3"), sv.plan.architectures, strict=True):
        for d in (sv.tracks, sv.robustness, sv.bench):
            d[new] = d.pop(old)
    text = " ".join(summary_sentences(compare_architectures(sv)))
    assert "best nonlinear: fl-a, fl-b (tied)" in text
    assert "Best overall: lqr-x (mean rank" in text


def test_timings_never_change_the_ranking_or_the_words():
    # The same simulated numbers and operation counts with the wall times of an idle and of a
    # loaded machine (reversed order, 4x slower): identical ranking and sentences.
    from quadlab.report.sentences import summary_sentences, thesis_choice_sentences

    archs = (
        "lqr-single",
        "lqr-cascade",
        "fl-static",
        "fl-static-noint",
        "fl-dynamic",
        "fl-cascade",
    )
    common = {
        "rmse_x": [0.17, 0.17, 0.13, 0.10, 0.16, 0.14],
        "meets": [1, 1, 2, 0, 2, 2],
        "var_scale": [5.0, 1.4, 0.6, 2.5, 0.04, 0.2],
        "ops": [2410, 2665, 4971, 3519, 5484, 6969],
    }
    idle = _fake_values(**common, step_us=[67, 70, 120, 110, 200, 265])
    loaded = _fake_values(**common, step_us=[1075, 900, 600, 700, 400, 287])
    out = []
    for sv in (idle, loaded):
        sv.plan.architectures = archs
        for old, new in zip([f"a{i}" for i in range(6)], archs, strict=True):
            for d in (sv.tracks, sv.robustness, sv.bench):
                d[new] = d.pop(old)
        c = compare_architectures(sv)
        out.append((c.ranking, summary_sentences(c), thesis_choice_sentences(c)))
    assert out[0] == out[1]
    assert (
        idle.bench["fl-cascade"].controller_step_s != loaded.bench["fl-cascade"].controller_step_s
    )
    assert not any("µs" in s for s in out[0][1] + out[0][2])  # no time in a conclusion


def test_a_flipped_comparison_changes_the_sentence():
    from quadlab.report.sentences import thesis_choice_sentences

    archs = ("lqr-single", "lqr-cascade", "fl-static", "fl-cascade")

    def sentences(meets):
        sv = _fake_values(
            rmse_x=[0.17, 0.17, 0.13, 0.14],
            meets=meets,
            var_scale=[5.0, 1.4, 0.6, 0.2],
            ops=[2410, 2665, 4971, 6969],
        )
        sv.plan.architectures = archs
        for old, new in zip([f"a{i}" for i in range(4)], archs, strict=True):
            for d in (sv.tracks, sv.robustness, sv.bench):
                d[new] = d.pop(old)
        return " ".join(thesis_choice_sentences(compare_architectures(sv)))

    more = sentences([1, 1, 3, 2])
    less = sentences([1, 1, 2, 3])
    same = sentences([1, 1, 2, 2])
    assert "Inner static FL is more robust (0.75 against 0.50" in more
    assert "Inner static FL is less robust (0.50 against 0.75" in less
    assert "Inner static FL is equally robust" in same
    assert "needs less computation (4971 against 6969 operations per step)" in more


def _conclusions(sv) -> dict:
    """Everything the report concludes: ranking, summary, Chapter 8 sentences, Section 7.2
    verdicts and the differences from the thesis."""
    from quadlab.analysis.robustness_claims import compare_with_thesis
    from quadlab.report.sections.differences import differences_section
    from quadlab.report.sections.summary import summary_paragraphs
    from quadlab.report.sentences import thesis_choice_sentences

    c = compare_architectures(sv)
    return {
        "ranking": c.ranking,
        "summary": summary_paragraphs(sv, c),
        "choice": thesis_choice_sentences(c),
        "robustness": compare_with_thesis(sv.robustness),
        "differences": [
            b if isinstance(b, str) else [b.table_id, [list(r) for r in b.rows]]
            for b in differences_section(sv).blocks
        ],
    }


def test_the_quick_studys_conclusions_are_the_same_whatever_the_timings(quick):
    # The quick run's values with the wall-clock times of a loaded machine, slowed differently
    # per architecture so that their order is reversed: the same ranking and the same words.
    _, result, _ = quick
    sv = result.values
    slowest = max(b.controller_step_s for b in sv.bench.values())
    loaded = {}
    for a, b in sv.bench.items():
        f = 1.5 * (slowest / b.controller_step_s) ** 2  # new time 1.5·slowest²/t: reversed
        run = dataclasses.replace(
            b.run, single_wall_s=b.run.single_wall_s * f, batch_wall_s=b.run.batch_wall_s * f
        )
        loaded[a] = dataclasses.replace(
            b,
            run=run,
            controller_step_s=b.controller_step_s * f,
            closed_loop_step_s=b.closed_loop_step_s * f,
        )
    other = dataclasses.replace(sv, bench=loaded)
    order = sorted(sv.bench, key=lambda a: sv.bench[a].controller_step_s)
    assert sorted(loaded, key=lambda a: loaded[a].controller_step_s) == order[::-1]
    here, there = _conclusions(sv), _conclusions(other)
    assert here == there
    assert json.dumps(to_jsonable(here)) == json.dumps(to_jsonable(there))
    text = [d for d in here["differences"] if isinstance(d, str)]
    assert not any("µs" in s for s in here["summary"] + here["choice"] + text)
    # the Section 7.2 conclusions that do not hold are Section 10's table, from the same verdicts
    table = next(d[1] for d in here["differences"] if d[0] == "robustness-differences")
    assert table == [
        [v.architecture, v.thesis, v.ours, v.cause] for v in here["robustness"] if v.holds is False
    ]
    assert table, "the quick grid reproduces the known differences (fl-static x overshoot, ...)"
    assert any(r[0] == "fl-static" and "yaw ramp" in r[3] for r in table)


def test_the_report_gives_each_unit_a_command_that_reproduces_it(quick):
    import shlex

    from typer.testing import CliRunner

    from quadlab.cli import app
    from quadlab.studies.unit_commands import unit_command

    out, result, doc = quick
    html = (out / REPORT_NAME).read_text(encoding="utf-8")
    assert 'data-table="units"' in html
    values = _values(doc)
    seeds = {u["unit_id"]: u["seed"] for u in doc["units"]}
    for uid in ("track-fl-static", "robustness-lqr-cascade", "step-fl-cascade"):
        cmd = unit_command(result.values.plan, uid, seeds[uid])
        assert str(seeds[uid]) in html
        args = shlex.split(cmd)
        assert args[0] == "quadlab" and args[-1] == "--json"
        got = CliRunner().invoke(app, args[1:])
        assert got.exit_code == 0, got.output
        value = json.loads(got.stdout)
        want = values[uid]
        if uid.startswith("track-"):
            assert value["rmse"] == want["rmse"] and value["seed"] == seeds[uid]
        elif uid.startswith("robustness-"):
            assert value["cells"] == want["cells"]
        else:
            assert value["subsystems"] == want["subsystems"]
