"""``quadlab study``: every study of Chapter 7 for every architecture, one report (issue 5).

:func:`run_study` splits the work into independent :class:`~quadlab.executor.WorkUnit` s,
one batched simulation (or one cheap computation) each:

==========================  =====================================================================
unit id                     what it computes
==========================  =====================================================================
``design``                  :func:`~quadlab.control.design_all` — Q, R, K, eigenvalues vs thesis
``bode-lqr-cascade``        :func:`~quadlab.analysis.bode.run_bode` — Fig. 7.7
``track-<arch>``            :func:`~quadlab.studies.track.run_track` — tracking with sensors and
                            estimation in the loop (Sections 7.3–7.4); its ``estimation`` dict is
                            the estimation study
``step-<arch>``             :func:`~quadlab.studies.step.run_step_study` — Tables 7.3–7.26
``robustness-<arch>``       :func:`~quadlab.studies.robustness.run_robustness` — the mass × inertia
                            grid as one batched simulation (Section 7.2)
``bench-<arch>``            :func:`~quadlab.analysis.opcount.controller_operations` (the
                            computation criterion of Chapter 8, deterministic), and the wall
                            times of :func:`~quadlab.bench.bench_architecture` and of the
                            controller's own step (reported, never ranked)
==========================  =====================================================================

:func:`~quadlab.executor.run_units` runs them in this process, on a local process pool or
on a Dask cluster. Every unit's seed is :func:`~quadlab.executor.unit_seed` of the study
seed and its id, so every number except the wall-clock timings of the ``bench-*`` units is the
same whichever executor ran it, and the ranking and every conclusion of the report, which use no
timing, are the same on every run (:mod:`quadlab.studies.ranking`). The values come back to
this process, which writes

* ``DIR/data/`` — the data behind every figure and table (Parquet and CSV, units in the column
  names; see ``docs/study.md``),
* ``DIR/report.html`` — the self-contained report (:mod:`quadlab.report.sections`),
* ``DIR/results.json`` — every unit's summary, seed and provenance, and the ranking
  (:func:`~quadlab.executor.write_results`), written last.

If a unit fails nothing is presented as complete: ``results.partial.json`` is written, a stale
``report.html`` and stale data files are removed, and
:class:`~quadlab.executor.SweepIncomplete` is raised.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadlab import io_edge
from quadlab.constants import ARCHITECTURES, DEFAULT_DT
from quadlab.executor import (
    RESULTS_NAME,
    ExecutionConfig,
    SweepIncomplete,
    WorkUnit,
    default_workers,
    run_units,
    start_pool_server,
    write_results,
)
from quadlab.model.params import VehicleParams
from quadlab.report.files import DATA_DIR, REPORT_NAME
from quadlab.studies.preload import WORKER_PRELOAD, import_worker_modules  # noqa: F401
from quadlab.studies.study_files import BODE_UNIT, clear_stale, data_files, write_data
from quadlab.studies.study_types import (
    FULL,
    QUICK,
    BenchSizes,
    BenchValue,
    RunInfo,
    TunedDesign,
    TuneSizes,
)

__all__ = [
    "StudyPlan",
    "StudyValues",
    "StudyResult",
    "plan_study",
    "study_units",
    "run_study",
    "collect_values",
    "TRACK_ARCHITECTURES",
    "STUDY_NAME",
    "REPORT_NAME",
    "DATA_DIR",
]

STUDY_NAME = "study"
#: Architectures flown along the trajectory (Table 7.32 has five; fl-static-noint is the
#: variant of Table 7.26, also flown here so that every architecture is ranked on all criteria).
TRACK_ARCHITECTURES = ARCHITECTURES


#: Ids of the two single units.
DESIGN_UNIT = "design"


# --------------------------------------------------------------------------------------------
# Unit functions: module-level (workers import them by name), pure apart from the clock in
# the benchmark, each taking the unit's seed.
# --------------------------------------------------------------------------------------------

# The modules these functions import when they run: WORKER_PRELOAD (quadlab.studies.preload).


def design_unit(*, seed: int, params: VehicleParams, weights: Mapping | None) -> dict:
    """Every architecture's design (:meth:`ArchitectureDesign.to_dict`); ``seed`` unused."""
    from quadlab.control.designs import design_all

    return {a: d.to_dict() for a, d in design_all(params, DEFAULT_DT, weights).items()}


def bode_unit(*, seed: int, params: VehicleParams, weights: Mapping | None):
    """Fig. 7.7's frequency responses (:class:`~quadlab.analysis.bode.BodeStudy`)."""
    from quadlab.analysis.bode import run_bode

    return run_bode(params, DEFAULT_DT, weights=(weights or {}).get("lqr-cascade"))


def step_unit(*, seed: int, architecture: str, params: VehicleParams, weights: Mapping | None):
    """One architecture's step study (:class:`~quadlab.studies.step.StepStudy`)."""
    from quadlab.studies.step import run_step_study

    return run_step_study(architecture, params, DEFAULT_DT, (weights or {}).get(architecture))


def robustness_unit(
    *,
    seed: int,
    architecture: str,
    params: VehicleParams,
    weights: Mapping | None,
    mass_scales: tuple[float, ...],
    inertia_scales: tuple[float, ...],
):
    """One architecture's robustness grid, one batched simulation."""
    from quadlab.studies.robustness import run_robustness

    return run_robustness(
        architecture,
        params,
        mass_scales,
        inertia_scales,
        DEFAULT_DT,
        (weights or {}).get(architecture),
    )


def track_unit(
    *,
    seed: int,
    architecture: str,
    params: VehicleParams,
    duration_s: float | None,
    weights: Mapping | None = None,
    attitude_filter: str = "madgwick",
    beta: float | None = None,
):
    """Trajectory tracking with sensor noise and the estimators in the loop; the unit's seed
    seeds the sensor noise."""
    from quadlab.studies.track import run_track

    return run_track(
        architecture,
        params,
        seed=seed,
        duration_s=duration_s,
        weights=(weights or {}).get(architecture),
        attitude_filter=attitude_filter,
        beta=beta,
    )


def track_estimation(estimation: Mapping | None, architecture: str) -> dict:
    """``{"attitude_filter", "beta"}`` of one architecture's tracking unit: a config's
    ``[estimation]`` (``quadlab.config``) applies to its ``architecture`` (to every one if it
    names none); the others keep Madgwick, β = 0.05."""
    est = estimation or {}
    if est.get("architecture") not in (None, architecture):
        return {"attitude_filter": "madgwick", "beta": None}
    return {
        "attitude_filter": est.get("attitude_filter") or "madgwick",
        "beta": est.get("beta"),
    }


#: The subsystems the study tunes (issue 5): height and x of lqr-cascade and fl-static.
TUNE_SUBSYSTEMS = (
    ("lqr-cascade", "height"),
    ("lqr-cascade", "x"),
    ("fl-static", "height"),
    ("fl-static", "x"),
)


def tune_unit(
    *,
    seed: int,
    architecture: str,
    subsystem: str,
    params: VehicleParams,
    tune_seed: int,
    generations: int,
    population: int,
) -> TunedDesign:
    """Automatic tuning of one subsystem (:func:`quadlab.studies.tune.run_tune`, in this
    process). It is seeded with the *study* seed, not the unit's, so ``quadlab tune -a A -s S
    --seed SEED`` reproduces it exactly."""
    from quadlab.studies.tune import run_tune

    r = run_tune(
        architecture,
        subsystem,
        params,
        seed=tune_seed,
        generations=generations,
        population=population,
    )
    return TunedDesign(r)


def controller_step_time_s(architecture: str, n_steps: int, repeats: int = 5) -> float:
    """Wall time of one ``controller.step`` for one vehicle, s (the fastest of ``repeats``
    blocks of ``n_steps``, after a warm-up): the control law's own cost, without the plant.
    Reported, never ranked: it moves with the machine's load
    (:func:`~quadlab.analysis.opcount.controller_operations` is what the ranking uses)."""
    from quadlab.analysis.opcount import probe_inputs
    from quadlab.control.factory import make_controller

    ctrl = make_controller(architecture)
    est, ref = probe_inputs()
    ctrl.reset(est, ref)
    for k in range(50):
        ctrl.step(k * DEFAULT_DT, est, ref)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(n_steps):
            ctrl.step(k * DEFAULT_DT, est, ref)
        best = min(best, (time.perf_counter() - t0) / n_steps)
    return float(best)


def bench_unit(
    *,
    seed: int,
    architecture: str,
    single_s: float,
    batch: int,
    batch_s: float,
    controller_steps: int,
) -> BenchValue:
    """Computation: the controller's operation count per step (deterministic, ranked), and the
    wall times of the closed loop per control step and of the controller's step alone (with
    the load average when they were measured; reported, not ranked)."""
    from quadlab.analysis.opcount import controller_operations
    from quadlab.bench import bench_architecture

    b = bench_architecture(architecture, single_s, batch, batch_s)
    return BenchValue(
        run=b,
        closed_loop_step_s=b.single_wall_s / (b.single_sim_s / DEFAULT_DT),
        controller_step_s=controller_step_time_s(architecture, controller_steps),
        controller_operations=controller_operations(architecture),
        load_average_1min=os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    )


# --------------------------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyPlan:
    """What one run computes: architectures, grids, durations (see ``docs/study.md``)."""

    quick: bool
    seed: int
    params: VehicleParams
    weights: Mapping[str, Mapping] | None
    mass_scales: tuple[float, ...]
    inertia_scales: tuple[float, ...]
    track_duration_s: float | None
    bench: BenchSizes
    controller_steps: int
    figure_architectures: tuple[str, ...] = ARCHITECTURES
    tune: TuneSizes = FULL.tune
    tune_subsystems: tuple[tuple[str, str], ...] = TUNE_SUBSYSTEMS
    architectures: tuple[str, ...] = ARCHITECTURES
    track_architectures: tuple[str, ...] = TRACK_ARCHITECTURES
    estimation: Mapping | None = None

    def describe(self) -> dict:
        """JSON-ready summary for ``results.json`` and the report."""
        return {
            "quick": self.quick,
            "seed": self.seed,
            "architectures": list(self.architectures),
            "track_architectures": list(self.track_architectures),
            "mass_scales": list(self.mass_scales),
            "inertia_scales": list(self.inertia_scales),
            "track_duration_s": self.track_duration_s,
            "bench": dataclasses.asdict(self.bench),
            "controller_steps": self.controller_steps,
            "tune": {
                **dataclasses.asdict(self.tune),
                "subsystems": [f"{a}/{b}" for a, b in self.tune_subsystems],
            },
            "figure_architectures": list(self.figure_architectures),
            "weights_overridden": bool(self.weights),
            "weights": None if not self.weights else {a: dict(w) for a, w in self.weights.items()},
            "estimation": None if not self.estimation else dict(self.estimation),
            "dt_s": DEFAULT_DT,
        }


def plan_study(
    *,
    quick: bool = False,
    params: VehicleParams | None = None,
    weights: Mapping[str, Mapping] | None = None,
    seed: int = 0,
    estimation: Mapping | None = None,
) -> StudyPlan:
    """The plan of a full or ``quick`` run."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if weights:
        unknown = sorted(set(weights) - set(ARCHITECTURES))
        if unknown:
            raise ValueError(
                f"weights: unknown architecture(s) {unknown}; allowed: {list(ARCHITECTURES)}"
            )
    cfg = QUICK if quick else FULL
    return StudyPlan(
        quick=bool(quick),
        seed=int(seed),
        params=VehicleParams.ardrone2() if params is None else params,
        weights=dict(weights) if weights else None,
        mass_scales=cfg.mass_scales,
        inertia_scales=cfg.inertia_scales,
        track_duration_s=cfg.track_duration_s,
        bench=cfg.bench,
        controller_steps=cfg.controller_steps,
        figure_architectures=cfg.figure_architectures,
        tune=cfg.tune,
        estimation=dict(estimation) if estimation else None,
    )


def study_units(plan: StudyPlan):
    """The work units of ``plan``: the slow ones (tracking) first, so a pool stays busy, and the
    benchmarks last, when the fewest other units compete with them for the machine.

    The true-state loop's units (steps first) come right after the first tracking unit: on a
    first run (empty kernel cache) two workers then compile the two loops side by side, not
    both the estimated loop, and the second one has work until the first has cached it."""
    s, p, w = plan.seed, plan.params, plan.weights
    tracks = [
        WorkUnit.for_study(
            f"track-{a}",
            track_unit,
            {
                "architecture": a,
                "params": p,
                "duration_s": plan.track_duration_s,
                "weights": w,
                **track_estimation(plan.estimation, a),
            },
            study_seed=s,
        )
        for a in plan.track_architectures
    ]
    units = tracks[:1]
    for a in plan.architectures:
        units.append(
            WorkUnit.for_study(
                f"step-{a}", step_unit, {"architecture": a, "params": p, "weights": w}, study_seed=s
            )
        )
        units.append(
            WorkUnit.for_study(
                f"robustness-{a}",
                robustness_unit,
                {
                    "architecture": a,
                    "params": p,
                    "weights": w,
                    "mass_scales": plan.mass_scales,
                    "inertia_scales": plan.inertia_scales,
                },
                study_seed=s,
            )
        )
    units += [
        WorkUnit.for_study(DESIGN_UNIT, design_unit, {"params": p, "weights": w}, study_seed=s),
        WorkUnit.for_study(BODE_UNIT, bode_unit, {"params": p, "weights": w}, study_seed=s),
        *tracks[1:],
    ]
    units += [
        WorkUnit.for_study(
            f"tune-{a}-{sub}",
            tune_unit,
            {
                "architecture": a,
                "subsystem": sub,
                "params": p,
                "tune_seed": s,
                **dataclasses.asdict(plan.tune),
            },
            study_seed=s,
        )
        for a, sub in plan.tune_subsystems
    ]
    units += [
        WorkUnit.for_study(
            f"bench-{a}",
            bench_unit,
            {
                "architecture": a,
                **dataclasses.asdict(plan.bench),
                "controller_steps": plan.controller_steps,
            },
            study_seed=s,
        )
        for a in plan.architectures
    ]
    return tuple(units)


def progress_weights(plan: StudyPlan) -> dict[str, float]:
    """Relative wall time of each unit of ``plan``, for the time left that the progress display
    shows (:mod:`quadlab.progress`) and for nothing else.

    Rough seconds per unit seen on the project's 2-core machine (a quick and a full study with
    stderr to a file, issue 13; docs/cli.md): a tracking run 1.3 s per simulated second (sensors
    and estimators at 1 kHz in the loop), a robustness grid 3 s, a step study 8 s, a tuning run
    3 s plus 0.13 s per candidate, a benchmark 0.72 s per second of its single-vehicle run plus
    6.3 ms per vehicle-second of its batch, the designs and the Bode plots 0.5 s. Only their
    ratios matter.
    """
    from quadlab.sim.trajectory import thesis_trajectory

    track_s = plan.track_duration_s
    if track_s is None:
        track_s = float(thesis_trajectory().duration)
    w = {f"track-{a}": 1.3 * track_s for a in plan.track_architectures}
    w |= {"design": 0.5, "bode-lqr-cascade": 0.5}
    for a in plan.architectures:
        w[f"robustness-{a}"] = 3.0
        w[f"step-{a}"] = 8.0
        b = plan.bench
        w[f"bench-{a}"] = 0.72 * b.single_s + 0.0063 * b.batch * b.batch_s
    n_candidates = plan.tune.generations * plan.tune.population
    for a, sub in plan.tune_subsystems:
        w[f"tune-{a}-{sub}"] = 3.0 + 0.13 * n_candidates
    return w


# --------------------------------------------------------------------------------------------
# Values → summaries and files
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyValues:
    """Every unit's value, by study, as the objects the studies return."""

    plan: StudyPlan
    designs: dict[str, dict]
    bode: Any
    steps: dict[str, Any]
    robustness: dict[str, Any]
    tracks: dict[str, Any]
    bench: dict[str, BenchValue]
    tunes: dict[str, TunedDesign] = field(default_factory=dict)


def collect_values(plan: StudyPlan, values: Mapping[str, Any]) -> StudyValues:
    """Sort a complete run's values (keyed by unit id) into a :class:`StudyValues`."""
    return StudyValues(
        plan=plan,
        designs=values[DESIGN_UNIT],
        bode=values[BODE_UNIT],
        steps={a: values[f"step-{a}"] for a in plan.architectures},
        robustness={a: values[f"robustness-{a}"] for a in plan.architectures},
        tracks={a: values[f"track-{a}"] for a in plan.track_architectures},
        bench={a: values[f"bench-{a}"] for a in plan.architectures},
        tunes={f"{a}/{sub}": values[f"tune-{a}-{sub}"] for a, sub in plan.tune_subsystems},
    )


def _summary(value: Any) -> Any:
    """What ``results.json`` records of a unit's value: its summary, without time series."""
    to_dict = getattr(value, "to_dict", None)
    return to_dict() if callable(to_dict) else value


# --------------------------------------------------------------------------------------------
# The result and the entry point
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyResult:
    """What :func:`run_study` wrote and found.

    Attributes
    ----------
    out_dir, report_path, results_path : Path
    data_files : tuple of Path
        Every file under ``out_dir/data``.
    quick : bool
    seed : int
    executor : str
        Which executor ran the units.
    n_units : int
    elapsed_s : float
        Wall time of the whole call (units, files and report), s.
    sweep_s : float
        Wall time of the units alone, s.
    report_s : float
        Wall time of drawing and rendering the report and of writing the data meanwhile, s.
    ranking : list of dict
        Best first: ``{"rank", "place", "tied", "architecture", "score", ...criteria}``; ``rank``
        is the place, shared by equal scores (``place`` ``"2="``); no wall-clock time (see
        :func:`quadlab.studies.ranking.compare_architectures`).
    values : StudyValues
        The full values (time series included), for scripts; not part of :meth:`to_dict`.
    """

    out_dir: Path
    report_path: Path
    results_path: Path
    data_files: tuple[Path, ...]
    quick: bool
    seed: int
    executor: str
    n_units: int
    elapsed_s: float
    sweep_s: float
    report_s: float
    ranking: list[dict]
    values: StudyValues = field(repr=False)

    @property
    def complete(self) -> bool:
        """Always true: an incomplete run raises instead of returning."""
        return True

    def to_dict(self) -> dict:
        """A compact summary for ``quadlab study --json``: paths, times, ranking."""
        return {
            "study": STUDY_NAME,
            "complete": self.complete,
            "quick": self.quick,
            "seed": self.seed,
            "executor": self.executor,
            "n_units": self.n_units,
            "elapsed_s": round(self.elapsed_s, 3),
            "sweep_s": round(self.sweep_s, 3),
            "report_s": round(self.report_s, 3),
            "out_dir": str(self.out_dir),
            "report": str(self.report_path),
            "results": str(self.results_path),
            "data_dir": str(self.out_dir / DATA_DIR),
            "n_data_files": len(self.data_files),
            "ranking": self.ranking,
        }


def run_study(
    out_dir: str | Path,
    *,
    quick: bool = False,
    config: ExecutionConfig | None = None,
    params: VehicleParams | None = None,
    weights: Mapping[str, Mapping] | None = None,
    seed: int = 0,
    progress: bool = True,
    estimation: Mapping | None = None,
) -> StudyResult:
    """Run every study for every architecture and write the report, results and data.

    Parameters
    ----------
    out_dir : path
        Output directory (created): ``report.html``, ``results.json``, ``data/``.
    quick : bool
        A reduced run for smoke tests (shorter trajectory, coarser grid and benchmark; every
        section still present, the report says it is a quick run).
    config : ExecutionConfig, optional
        Executor: ``workers=1`` in this process, ``workers=N`` a local pool, ``scheduler=…`` a Dask
        cluster. Default: a local pool on every core.
    params : VehicleParams, optional
        Nominal vehicle (default AR.Drone 2.0, Table 7.1).
    weights : mapping, optional
        ``{architecture: {subsystem: {"Q": …, "R": …}}}`` overriding the thesis's weights in the
        designs, steps, Bode plots, robustness grids and tracking (what ``quadlab tune``
        writes, read by ``quadlab study --config``).
    seed : int
        Study seed; each unit's seed is ``unit_seed(seed, unit_id)``.
    progress : bool
        Progress on stderr (:func:`quadlab.progress.make_progress`): a bar on a
        terminal, a line at least every 10 s elsewhere, then the report's steps.
    estimation : mapping, optional
        A config's ``[estimation]`` (``{"architecture", "attitude_filter", "beta"}``): the
        tracking unit of that architecture (of every one if None) flies with this filter and β
        (:func:`track_estimation`); default Madgwick, β = 0.05, for all.

    Returns
    -------
    StudyResult

    Raises
    ------
    SweepIncomplete
        A unit failed: ``results.partial.json`` is written, no report, no data.
    ConnectionError
        Dask: the scheduler cannot be reached or has no workers.
    """
    from quadlab.progress import make_progress, phase

    t0 = time.perf_counter()
    plan = plan_study(quick=quick, params=params, weights=weights, seed=seed, estimation=estimation)
    config = config if config is not None else ExecutionConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    units = study_units(plan)
    start_pool_server(units, config)  # its imports run beside those of the report, below
    from quadlab.report import render_html
    from quadlab.report.figure_pool import FigurePool
    from quadlab.report.sections import build_report
    from quadlab.report.sections.tables import data_tables
    from quadlab.studies.ranking import compare_architectures

    import_worker_modules(units)  # not in the pool's result thread during the sweep
    sink = make_progress(progress, "quadlab study", weights=progress_weights(plan))
    run = run_units(units, config, progress=sink)
    summaries = {uid: _summary(v) for uid, v in run.values.items()}
    stripped = dataclasses.replace(run, values=summaries)
    meta = {"name": STUDY_NAME, **plan.describe()}
    if not run.complete:
        clear_stale(out)
        write_results(stripped, out, study=meta)  # raises SweepIncomplete
        raise SweepIncomplete(run)  # pragma: no cover - write_results always raises here

    # After the sweep the bar reads N/N; the report's steps are shown too (issue 13, item 7).
    with phase(progress, "quadlab study: report") as ph:
        ph.step("ranking the architectures and tabulating the data")
        sv = collect_values(plan, run.values)
        comparison = compare_architectures(sv)
        tables = data_tables(sv, comparison)
        files = data_files(sv, tables)
        run_info = RunInfo(
            executor=run.executor,
            n_units=len(units),
            sweep_s=run.elapsed_s,
            attempts=dict(run.attempts),
            seeds={u.unit_id: u.seed for u in units},
            data_files=tuple(f"{DATA_DIR}/{n}" for n in sorted(files)),
        )
        ph.step("drawing the figures, writing data/ and rendering report.html")
        t_report = time.perf_counter()
        # Figures drawn on every local core as each section is built, the data written here
        # meanwhile. The old results.json goes first: until the new one is written (last), the
        # directory must not show a complete result beside data and a report not its own.
        cores = 1 if config.mode == "in-process" else default_workers()
        with FigurePool(cores) as pool:
            report = build_report(sv, comparison, run_info, on_section=pool.add_section)
            (out / RESULTS_NAME).unlink(missing_ok=True)
            written = write_data(files, out / DATA_DIR, between=pool.poll)
            html = render_html(report, pool=pool)
        report_s = time.perf_counter() - t_report
        ph.step("writing report.html and results.json")
        report_path = io_edge.write_atomic(out / REPORT_NAME, html)
        summary = {**meta, "ranking": comparison.ranking_dicts()}
        results_path = write_results(stripped, out, study=summary)
    return StudyResult(
        out_dir=out,
        report_path=report_path,
        results_path=results_path,
        data_files=tuple(sorted(written)),
        quick=plan.quick,
        seed=plan.seed,
        executor=run.executor,
        n_units=len(units),
        elapsed_s=time.perf_counter() - t0,
        sweep_s=run.elapsed_s,
        report_s=report_s,
        ranking=comparison.ranking_dicts(),
        values=sv,
    )
