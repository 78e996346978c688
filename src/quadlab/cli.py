"""The ``quadlab`` command line: one command per study, thin over the library.

Every command that computes something accepts ``--json`` and then prints exactly one JSON object
on stdout; progress and logs go to stderr.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from quadlab import _cli_util as io
from quadlab.constants import ARCHITECTURES, DEFAULT_DT
from quadlab.control.designs import design_architecture, weights_from_config
from quadlab.control.lqr import DesignError
from quadlab.model.actuation import HoverInfeasible, hover
from quadlab.model.params import ParameterError

app = typer.Typer(
    name="quadlab",
    help="Model, design, simulate and compare quadrotor controllers (AR.Drone 2.0 thesis study).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

ConfigOpt = Annotated[
    Path | None,
    typer.Option("--config", help="TOML file with [vehicle] and/or [design.ARCH.SUB] tables."),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")]


def _fail(exc: Exception) -> None:
    io.stderr.print(f"[bold red]error:[/] {exc}")
    raise typer.Exit(code=2)


def _architectures(name: str | None) -> list[str]:
    if name is None:
        return list(ARCHITECTURES)
    if name not in ARCHITECTURES:
        raise ParameterError(f"--architecture must be one of {list(ARCHITECTURES)}, got {name!r}")
    return [name]


@app.command()
def vehicle(config: ConfigOpt = None, json: JsonOpt = False) -> None:
    """The vehicle's parameters, and the rotor thrusts (N) and PWM (%) that hold hover."""
    try:
        params, _ = io.load_config(config)
        thrust, pwm = hover(params)
    except (ParameterError, HoverInfeasible) as exc:
        _fail(exc)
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
    dt: Annotated[float, typer.Option(help="Controller period, s.")] = DEFAULT_DT,
    json: JsonOpt = False,
) -> None:
    """LQR designs (lqrd, integral action) per subsystem, beside the thesis's eigenvalues."""
    try:
        names = _architectures(architecture)
        params, doc = io.load_config(config)
        weights = weights_from_config(doc)
        designs = {a: design_architecture(a, params, dt, weights.get(a)) for a in names}
    except (ParameterError, DesignError) as exc:
        _fail(exc)
    if json:
        io.print_json({"dt": dt, "architectures": {a: d.to_dict() for a, d in designs.items()}})
        return
    for a, d in designs.items():
        t = Table(
            title=f"{a}  (dt = {dt:g} s, lqrd on the integral-augmented model)",
            header_style="bold",
            show_lines=True,
        )
        for col, just in (
            ("subsystem", "left"),
            ("Q (diag)", "left"),
            ("R", "left"),
            ("K", "left"),
            ("eigenvalues (ours)", "left"),
            ("thesis", "left"),
            ("max |Δ|", "right"),
            ("", "left"),
        ):
            t.add_column(col, justify=just)
        for s in d.subsystems.values():
            thesis = (
                "—"
                if s.thesis_matched is None
                else "\n".join(io.fmt_complex(z) for z in s.thesis_matched)
            )
            diff = s.max_abs_difference
            status = (
                "" if s.reproduced is None else ("✓" if s.reproduced else "[yellow]≠ errata[/]")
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
            if s.spec.errata and s.reproduced is False:
                io.stdout.print(f"[yellow]note[/] {a}/{s.name}: {s.spec.errata}")


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
