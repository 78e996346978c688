"""The sweep commands: ``tune``, ``study`` and ``bench``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from quadlab import _cli_util as io
from quadlab import io_edge
from quadlab.cli_common import (
    ArchOpt,
    ConfigOpt,
    JsonOpt,
    SchedulerOpt,
    WorkersOpt,
    arch_inputs,
    architectures,
    execution_config,
    fail,
    fail_out,
    load_config,
    one_architecture,
)
from quadlab.constants import TUNABLE_SUBSYSTEMS, TUNE_GENERATIONS, TUNE_POPULATION

_SUBSYSTEM_HELP = "Subsystem to tune: " + "; ".join(
    f"{a}: {', '.join(subs)}" for a, subs in TUNABLE_SUBSYSTEMS.items()
)
#: Limits of the search (docs/cli.md): generations, candidates per generation, and their product.
MAX_GENERATIONS = 10_000
MAX_POPULATION = 10_000
MAX_EVALUATIONS = 1_000_000
#: Wall time of one candidate (a step simulation on the nonlinear loop, in batches of 32, in SIMD
#: lanes), s, on the project's 2-core machine, one worker: `quadlab tune -a lqr-cascade -s height
#: --workers 1` took 4.8–5.1 s for its 20 × 32 candidates, start-up included (fl-static x
#: 4.6–4.9 s). Used only for the estimate printed.
TUNE_CANDIDATE_S = 0.008


def _fmt_duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.0f} h"
    return f"{seconds / 86400:,.0f} days"


def tune(
    subsystem: Annotated[str, typer.Option("--subsystem", "-s", help=_SUBSYSTEM_HELP)],
    architecture: ArchOpt = None,
    seed: Annotated[int, typer.Option(help="Seed of the search, >= 0.")] = 0,
    generations: Annotated[
        int, typer.Option(help=f"Generations of the search, 1 to {MAX_GENERATIONS:,}.")
    ] = TUNE_GENERATIONS,
    population: Annotated[
        int, typer.Option(help=f"Candidates per generation, 2 to {MAX_POPULATION:,}.")
    ] = TUNE_POPULATION,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    config: ConfigOpt = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the weights found as TOML here.")
    ] = None,
    json: JsonOpt = False,
) -> None:
    """Search Q and R (from Bryson's rule) for the cheapest design meeting Chapter 7."""
    # Imported here: the numerical stack loads when the command runs: quadlab --help stays light.
    from quadlab.progress import make_progress
    from quadlab.studies.tune import run_tune, tunable_subsystems

    try:
        if architecture is not None:
            one_architecture(architecture)
        cfg = load_config(config)
        if cfg.weights:
            a0 = next(iter(cfg.weights))
            raise io.OptionError(
                f"{cfg.label}: [design.{a0}] cannot be used by quadlab tune: it searches from "
                "Bryson's rule with the thesis's weights for the other subsystems; remove the "
                "[design] tables"
            )
        arch, params, _weights = arch_inputs(architecture, config, "tune")
        subs = tunable_subsystems(arch)
        if subsystem not in subs:
            raise io.OptionError(
                f"--subsystem must be one of {', '.join(subs)} for {arch}; got {subsystem!r}"
            )
        io.check_seed(seed)
        io.check_int(generations, "--generations", 1, MAX_GENERATIONS)
        io.check_int(population, "--population", 2, MAX_POPULATION)
        n_eval = generations * population
        est = (
            f"about {_fmt_duration(n_eval * TUNE_CANDIDATE_S)} on one core at "
            f"~{TUNE_CANDIDATE_S * 1e3:.0f} ms each"
        )
        if n_eval > MAX_EVALUATIONS:
            raise io.OptionError(
                f"--generations {generations:,} × --population {population:,} = {n_eval:,} "
                f"candidate simulations ({est}), more than the limit of {MAX_EVALUATIONS:,}"
            )
        execution = execution_config(workers, scheduler)
        if out is not None:
            io.check_out_file(out)
        io.stderr.print(
            f"[dim]tune {arch}/{subsystem}: {generations} generations × {population} candidates "
            f"= {n_eval:,} step simulations on the nonlinear loop ({est})[/]",
            soft_wrap=True,
        )
        result = run_tune(
            arch,
            subsystem,
            params,
            seed=seed,
            generations=generations,
            population=population,
            config=execution,
            progress=make_progress(True, f"tune {arch}/{subsystem}"),
        )
    except (ValueError, ConnectionError) as exc:
        fail(exc)
    if out is not None:
        try:
            io_edge.write_atomic(out, result.to_toml())
        except OSError as exc:
            fail_out(exc, out)
        io.stderr.print(f"[dim]wrote {out} (use it with quadlab design --config)[/]")
    if json:
        io.print_json(result.to_dict())
        return
    d = result.to_dict()
    t = Table(
        title=f"{arch}/{subsystem}: tuned design beside the thesis's and Bryson's rule",
        header_style="bold",
    )
    for col in (
        "design",
        "Q (diag)",
        "R",
        "Mp (%)",
        "ts (s)",
        "effort",
        "noise",
        "cost",
        "criteria",
    ):
        t.add_column(col, justify="left" if col in ("design", "Q (diag)", "R") else "right")
    for name in ("tuned", "thesis", "bryson"):
        r = d[name]
        ts = r["settling_time_s"]
        t.add_row(
            name,
            ", ".join(f"{v:.4g}" for v in r["Q"]),
            ", ".join(f"{v:.4g}" for v in r["R"]),
            f"{r['overshoot_percent']:.2f}",
            "—" if ts is None else f"{ts:.2f}",
            f"{r['effort']:.3g}",
            f"{r['noise_sensitivity']:.3g}",
            f"{r['cost']:.3f}",
            "[green]met[/]" if r["meets_criteria"] else "[red]not met[/]",
        )
    io.stdout.print(t)
    io.stdout.print(
        f"{d['evaluations']} candidates on the nonlinear loop, seed {seed}; cost 1 = "
        "the thesis design (docs/tuning.md)"
    )


def study(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output directory (created if missing): report.html, results.json and data/ "
            "(Parquet, CSV and TOML).",
        ),
    ] = Path("study-out"),
    quick: Annotated[bool, typer.Option("--quick", help="A reduced run for smoke tests.")] = False,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    seed: Annotated[int, typer.Option(help="Study seed (sensor noise, per work unit), >= 0.")] = 0,
    config: ConfigOpt = None,
    json: JsonOpt = False,
) -> None:
    """The whole thesis study: designs, steps, robustness, estimation, tracking → a report."""
    # Imported here: the numerical stack loads when the command runs: quadlab --help stays light.
    from quadlab.executor import SweepIncomplete, start_pool_server_for
    from quadlab.studies.preload import STUDY_POOL_MODULES

    try:
        io.check_seed(seed)
        io.check_out_dir(out)
        execution = execution_config(workers, scheduler)
        if execution.mode == "process-pool":
            # This process, the fork server and the workers each hold the numerical stack.
            n_proc = execution.local_workers + 2
            io.check_memory(
                n_proc * io.PROCESS_BYTES,
                f"the study on {execution.local_workers} local workers ({n_proc} processes)",
            )
        # The pool's fork server imports the numerical stack beside this process's imports;
        # with no config to check (it may be refused), before this process reads its defaults.
        if config is None:
            start_pool_server_for(STUDY_POOL_MODULES, execution)
        cfg = load_config(config)
        start_pool_server_for(STUDY_POOL_MODULES, execution)  # a no-op once it runs
        from quadlab.studies.study import run_study

        weights: dict[str, Any] = {a: cfg.weights_for(a) for a in cfg.weights}
        result = run_study(
            out,
            quick=quick,
            config=execution,
            params=cfg.vehicle,
            weights=weights or None,
            estimation=None if cfg.estimation.is_empty() else cfg.estimation.to_dict(),
            seed=seed,
            progress=True,
        )
    except SweepIncomplete as exc:
        io.print_error(f"the study is incomplete: {exc}")
        raise typer.Exit(code=1) from None
    except (ValueError, ConnectionError) as exc:
        fail(exc)
    except OSError as exc:
        fail_out(exc, out)
    if json:
        io.print_json(result.to_dict())
        return
    io.stdout.print(f"report: {result.report_path}")
    io.stdout.print(f"results: {result.results_path}  ({result.elapsed_s:.0f} s)")


def bench(
    architecture: Annotated[
        str | None, typer.Option("--architecture", "-a", help="One architecture (default all).")
    ] = None,
    batch: Annotated[int, typer.Option(help="Vehicles in the batched run.")] = 10_000,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick", help="Shorter runs (noisier figures), for a smoke test; no study timings."
        ),
    ] = False,
    no_study: Annotated[
        bool,
        typer.Option(
            "--no-study",
            help="Skip the timings of whole `quadlab study` runs (first run with an empty "
            "kernel cache, --quick, full: a few minutes).",
        ),
    ] = False,
    json: JsonOpt = False,
) -> None:
    """Speed beside a plain NumPy RK4 (and rotorpy if installed): × real time with true state and
    with the estimators, batch plant-steps/s, Madgwick samples/s, control-step latency, and the
    wall time of whole study runs (the first one after install too)."""
    # Imported here: the numerical stack loads when the command runs: quadlab --help stays light.
    from threadpoolctl import threadpool_limits

    from quadlab.bench import run_bench

    try:
        names = architectures(architecture)
        if batch < 1:
            raise io.OptionError(f"--batch must be >= 1, got {batch}")
        # the batched run records 0.2 s (quadlab.bench.run_bench batch_s); 2 s bounds it with room
        io.check_memory(io.simulation_bytes(batch, 2.0), f"--batch {batch:,} vehicles")
    except ValueError as exc:
        fail(exc)
    kw: dict[str, Any] = (
        dict(single_s=5.0, estimated_s=2.0, batch_s=0.05, periods=500, repeat=1) if quick else {}
    )
    try:
        # One BLAS thread (BLAS threads stall on a 2-core machine), set in this process by
        # threadpoolctl and restored after the run; no restart of the process.
        with threadpool_limits(limits=1):
            out = run_bench(
                architectures=names,
                batch=batch,
                progress=lambda msg: io.stderr.print(f"[dim]{msg} …[/]"),
                study=not (quick or no_study),
                **kw,
            ).to_dict()
    except ValueError as exc:
        fail(exc)
    except RuntimeError as exc:  # a timed study run failed: one line, exit code 1
        io.print_error(exc)
        raise typer.Exit(code=1) from None
    out["command"] = (
        "quadlab bench"
        + (" --quick" if quick else "")
        + (" --no-study" if no_study else "")
        + f" --batch {batch}"
    )
    if json:
        io.print_json(out)
        return
    t = Table(title="quadlab speed (1 ms RK4, 10 ms control)", header_style="bold")
    for col in ("figure", "value", "target", "met"):
        t.add_column(col, justify="left" if col == "figure" else "right")
    for key, r in out["targets"].items():
        t.add_row(key, f"{r['value']:,.3g}", f"{r['target']:,.3g}", "yes" if r["met"] else "no")
    io.stdout.print(t)
    b = out["baseline"]
    io.stdout.print(
        f"plain NumPy RK4: {b['numpy_rk4_single_rt']:,.1f}× real time (1 vehicle), "
        f"{b['numpy_rk4_batch_plant_steps_per_s']:,.3g} steps/s ({batch}); ratios "
        + ", ".join(f"{k} {v:,.1f}" for k, v in b["ratios"].items() if v is not None)
    )
