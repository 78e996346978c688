"""The ``quadlab`` command line: one command per study, thin over the library.

Every command that computes something accepts ``--json`` and then prints exactly one JSON object
on stdout; progress and logs go to stderr. Every option is checked before any work starts; bad
input gets one line on stderr naming the option, and exit code 2 (``docs/cli.md``).

The commands live in four modules: this one (the app, ``vehicle``, ``design``),
:mod:`quadlab.cli_sim` (``step``, ``robustness``, ``track``, ``analyze``), :mod:`quadlab.cli_study`
(``tune``, ``study``, ``bench``) and :mod:`quadlab.cli_flight` (``sitl``, ``onboard``, ``ground``,
``fly``); :mod:`quadlab.cli_common` holds what they share.

Only Typer, Rich and the light quadlab modules (:mod:`quadlab.constants`, :mod:`quadlab.io_edge`)
are imported at start-up; each command imports what it computes with (NumPy, SciPy,
python-control, Matplotlib) inside its function, so ``quadlab --help`` is fast (a test checks it).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Annotated, Any, Literal

import typer
from rich.table import Table
from typer.core import TyperGroup

from quadlab import __version__, cli_effects, cli_flight, cli_sim, cli_study
from quadlab import _cli_util as io
from quadlab.cli_common import ConfigOpt, JsonOpt, architectures, fail, load_config, note_unused
from quadlab.constants import ARCHITECTURES, DEFAULT_DT


class _OneLineErrors(TyperGroup):
    """Click's own usage errors (a value that does not parse, a missing option, an unknown
    command) as one line on stderr with exit code 2, like every input error the commands find;
    an operating-system error or a MemoryError that no check foresaw as one line, exit code 1.

    The exceptions are recognised by what they offer (``format_message``, ``exit_code``) and
    their names: Typer may use Click or its own copy of it.
    """

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        run = super().main
        if not standalone_mode:
            return run(args, prog_name, complete_var, False, windows_expand_args, **extra)
        try:
            rv = run(args, prog_name, complete_var, False, windows_expand_args, **extra)
        except Exception as error:
            exc: Any = error  # a Click exception, recognised by its names below
            names = {c.__name__ for c in type(exc).__mro__}
            if "NoArgsIsHelpError" in names:  # bare `quadlab`: the help
                exc.show()
                sys.exit(exc.exit_code)
            if "ClickException" in names:
                ctx = getattr(exc, "ctx", None)
                hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
                io.print_error(exc.format_message() + hint)
                sys.exit(exc.exit_code)
            if "Abort" in names:
                io.print_error("aborted")
                sys.exit(1)
            if isinstance(exc, MemoryError):
                io.print_error("out of memory (docs/cli.md: how each command estimates its memory)")
                sys.exit(1)
            if isinstance(exc, OSError):  # one no check foresaw, e.g. an unreadable file
                where = f"{exc.filename}: " if exc.filename else ""
                io.print_error(f"{where}{exc.strerror or exc}")
                sys.exit(1)
            raise
        sys.exit(rv if isinstance(rv, int) else 0)


# Plain (Click) help: Rich help would read "[vehicle]" in a help text as markup and show a
# "<bool>" metavar on every flag.
app = typer.Typer(
    cls=_OneLineErrors,
    name="quadlab",
    help="Model, design, simulate and compare quadrotor controllers (AR.Drone 2.0 thesis study).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        print(f"quadlab {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Model, design, simulate and compare quadrotor controllers (AR.Drone 2.0 thesis study)."""


@app.command()
def vehicle(config: ConfigOpt = None, json: JsonOpt = False) -> None:
    """The vehicle's parameters, and the rotor thrusts (N) and PWM (%) that hold hover."""
    # Imported here: the numerical stack loads when the command runs: quadlab --help stays light.
    from quadlab.model.actuation import hover

    try:
        cfg = load_config(config)
        params = cfg.vehicle
        thrust, pwm = hover(params)
    except ValueError as exc:  # ParameterError, HoverInfeasible
        fail(exc)
    note_unused(
        cfg,
        "vehicle",
        {
            "design": "it shows the vehicle only (see quadlab design)",
            "estimation": "it shows the vehicle only (see quadlab track)",
        },
    )
    out = {
        "params": params.to_dict(),
        "hover": {"thrust_N": thrust.tolist(), "pwm_percent": pwm.tolist()},
    }
    if json:
        io.print_json(out)
        return
    t = Table(title=f"{params.name}", show_header=True, header_style="bold")
    t.add_column("parameter")
    t.add_column("value", justify="right")
    t.add_column("unit")
    for key, unit in (
        ("m", "kg"),
        ("Ix", "kg·m²"),
        ("Iy", "kg·m²"),
        ("Iz", "kg·m²"),
        ("L", "m"),
        ("g", "m/s²"),
    ):
        t.add_row(key, f"{getattr(params, key):.6g}", unit)
    t.add_row("c (yaw/thrust)", ", ".join(f"{c:.5f}" for c in params.c), "m")
    t.add_row("PWM range", f"{params.pwm_min:g} – {params.pwm_max:g}", "%")
    io.stdout.print(t)
    h = Table(title="Hover (inverse of eq. 3.8, then eq. A.3)", header_style="bold")
    h.add_column("rotor", justify="right")
    h.add_column("thrust (N)", justify="right")
    h.add_column("PWM (%)", justify="right")
    for i in range(4):
        h.add_row(str(i + 1), f"{thrust[i]:.4f}", f"{pwm[i]:.4f}")
    io.stdout.print(h)


@app.command()
def design(
    architecture: Annotated[
        str | None, typer.Option("--architecture", "-a", help=f"One of {', '.join(ARCHITECTURES)}.")
    ] = None,
    config: ConfigOpt = None,
    dt: Annotated[
        float,
        typer.Option(
            help=f"Controller period, s: {io.DT_RANGE_S[0]:g} to {io.DT_RANGE_S[1]:g} in whole "
            "1 ms steps."
        ),
    ] = DEFAULT_DT,
    json: JsonOpt = False,
) -> None:
    """LQR designs (lqrd, integral action) per subsystem, beside the thesis's eigenvalues."""
    try:
        names = architectures(architecture)
        io.check_dt(dt)
        # Imported here: the numerical stack loads when the command runs: quadlab --help stays
        # light.
        import numpy as np

        from quadlab.control.designs import design_architecture

        cfg = load_config(config)
        if architecture is not None:
            cfg.for_architecture(architecture, command="design")  # refuses other archs' tables
        params = cfg.vehicle
        designs = {a: design_architecture(a, params, dt, cfg.weights_for(a)) for a in names}
    except ValueError as exc:  # OptionError, ParameterError, DesignError
        fail(exc)
    note_unused(cfg, "design", {"estimation": "designs have no estimator (see quadlab track)"})
    if json:
        io.print_json({"dt": dt, "architectures": {a: d.to_dict() for a, d in designs.items()}})
        return
    for a, d in designs.items():
        t = Table(
            title=f"{a}  (dt = {dt:g} s, lqrd on the integral-augmented model)",
            header_style="bold",
            show_lines=True,
        )
        columns: tuple[tuple[str, Literal["left", "right"]], ...] = (
            ("subsystem", "left"),
            ("Q (diag)", "left"),
            ("R", "left"),
            ("K", "left"),
            ("eigenvalues (ours)", "left"),
            ("thesis", "left"),
            ("max |Δ|", "right"),
            ("", "left"),
        )
        for col, just in columns:
            t.add_column(col, justify=just)
        for s in d.subsystems.values():
            thesis = (
                "—"
                if s.thesis_matched is None
                else "\n".join(io.fmt_complex(z) for z in s.thesis_matched)
            )
            diff = s.max_abs_difference
            status = (
                "own weights"  # the thesis's eigenvalues belong to its weights, not these
                if s.weights_overridden
                else ""
                if s.reproduced is None
                else ("✓" if s.reproduced else "[yellow]≠ errata[/]")
            )
            t.add_row(
                s.name,
                ", ".join(f"{v:g}" for v in np.diag(s.Q)),
                ", ".join(f"{v:g}" for v in np.diag(s.R)),
                ", ".join(f"{v:.4g}" for v in s.K.ravel()),
                "\n".join(io.fmt_complex(z) for z in s.eigenvalues),
                thesis,
                "—" if diff is None else f"{diff:.1e}",
                status,
            )
        io.stdout.print(t)
        for s in d.subsystems.values():
            if s.spec.errata and s.reproduced is False and not s.weights_overridden:
                io.stdout.print(f"[yellow]note[/] {a}/{s.name}: {s.spec.errata}")


# The other commands, in the order of the help.
for _command in (
    cli_sim.step,
    cli_sim.robustness,
    cli_sim.track,
    cli_study.tune,
    cli_study.study,
    cli_study.bench,
    cli_sim.analyze,
):
    app.command()(_command)
cli_flight.register(app)
cli_effects.register(app)  # the simulation-versus-flight study: sim-vs-flight


def main() -> None:  # pragma: no cover - console entry point
    """The ``quadlab`` command: the app, then :func:`quadlab._exit.exit_now` (no teardown of
    the interpreter's heap, about 1 s after a study)."""
    from quadlab._exit import exit_now

    try:
        app()
    except SystemExit as exc:
        exit_now(exc.code)
    exit_now(0)


if __name__ == "__main__":  # pragma: no cover
    main()
