"""Sections 6 and 7: estimation (Section 7.3) and tracking (Section 7.4)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from quadlab.report import (
    Cell,
    Column,
    Details,
    Plot,
    Section,
    Table,
    new_figure,
)
from quadlab.report.sections._common import _DPI, _RMSE_KEYS, _RMSE_REL_TOL, THESIS_ROW, _f
from quadlab.report.sentences import (
    THESIS_CHOICE,
)
from quadlab.report.sentences import label as _label

_ESTIMATION_FIGURES = ("velocity_estimation", "jerk_estimation", "attitude_estimation")


def track_figures(sv) -> dict[str, dict]:
    """figures_track's figures of the tracking runs of ``plan.figure_architectures``, by
    architecture and name.

    Its ``trajectory_3d`` is replaced by :func:`_trajectories_figure`, which overlays every
    architecture (as Figs. 7.27(a) and 7.30(a) do) beside a top view; the histograms need the
    run to reach the start of the racetrack.
    """
    from quadlab.report import figures_track as ft

    out = {}
    for a in sv.plan.figure_architectures:
        tr = sv.tracks.get(a)
        if tr is None:
            continue
        figs = {
            "positions": ft.positions(tr),
            "euler_angles": ft.euler_angles(tr),
            "forces_moments": ft.forces_moments(tr),
            "pwm": ft.pwm(tr),
        }
        if tr.result.time[-1] >= ft.TRACKING_START_S:
            figs["error_histograms"] = ft.error_histograms(tr)
        figs["velocity_estimation"] = ft.velocity_estimation(tr)
        figs["attitude_estimation"] = ft.attitude_estimation(tr)
        if tr.estimates.jerk_hat is not None:
            figs["jerk_estimation"] = ft.jerk_estimation(tr)
        out[a] = figs
    return out


def _trajectories_figure(tracks: Mapping):
    fig = new_figure(10.0, 4.8)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    ref = next(iter(tracks.values())).result.references[0]
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.0, label="reference")
    ax2.plot(ref[:, 0], ref[:, 1], "k--", lw=1.0, label="reference")
    for a, tr in tracks.items():
        x = tr.result.states[0]
        ax3.plot(x[:, 0], x[:, 1], x[:, 2], lw=0.9, label=_label(a))
        ax2.plot(x[:, 0], x[:, 1], lw=0.9, label=_label(a))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_box_aspect(None, zoom=0.95)  # keeps the z label clear of the next axes
    ax3.set_title("3-D path, take-off included", fontsize=9)
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_title("top view", fontsize=9)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8.5, frameon=False, loc="best")
    return fig


def estimation_section(sv, figs: Mapping[str, dict]) -> Section:
    vel_rows, att_rows = [], []
    for a, tr in sv.tracks.items():
        est = tr.estimation
        vel, att, jerk = est["velocity"], est["attitude"], est.get("jerk")
        vel_rows.append([a, *map(_f, vel["rms_m_s"]), *map(_f, vel["max_m_s"])])
        att_rows.append(
            [
                a,
                _f(att["roll_rms_deg"]),
                _f(att["pitch_rms_deg"]),
                _f(att["yaw_rms_deg"]),
                *(map(_f, jerk["rms_m_s3"]) if jerk else (None, None, None)),
            ]
        )
    vel_cols = [Column("architecture", "Id")]
    vel_cols += [Column(f"rms-{ax}", f"RMS v{ax}", "m/s", 4) for ax in "xyz"]
    vel_cols += [Column(f"max-{ax}", f"max |e v{ax}|", "m/s", 4) for ax in "xyz"]
    att_cols = [
        Column("architecture", "Id"),
        Column("roll", "RMS φ", "deg", 3),
        Column("pitch", "RMS θ", "deg", 3),
        Column("yaw", "RMS ψ", "deg", 3),
    ]
    att_cols += [Column(f"jerk-{ax}", f"RMS {ax}⁽³⁾", "m/s³", 3) for ax in "xyz"]
    blocks: list[Any] = [
        "The estimators of Chapter 6 run inside every tracking flight of Section 7.4, with "
        "zero-mean Gaussian sensor noise of Tables 7.27–7.29: the velocity filters (Table 7.30), "
        "the jerk filters (Table 7.31; only fl-dynamic and fl-cascade need the jerk) and the "
        f"attitude filter ({_attitude_filter(sv)}). The thesis shows the errors as figures only "
        "(Figs. 7.23–7.26) and judges them by their maximum; the tables give RMS and maximum "
        "errors against the true state of the same run, whole run.",
        Table("estimation", "Velocity estimation errors (Section 7.3.1)", vel_cols, vel_rows),
        Table(
            "estimation-attitude",
            "Attitude and jerk estimation errors (Section 7.3.2; — where no jerk filter runs)",
            att_cols,
            att_rows,
        ),
    ]
    for a, by_name in figs.items():
        for name in _ESTIMATION_FIGURES:
            if name in by_name:
                plot = Plot(
                    f"est-{a}-{_slug(name)}", by_name[name], f"{a}: {_CAPTIONS[name]}.", dpi=_DPI
                )
                # the velocity figure shows the estimators at work; the others fold away
                shown = name == "velocity_estimation" and a in THESIS_CHOICE
                blocks.append(plot if shown else Details(f"{a}: {_CAPTIONS[name]}", [plot]))
    return Section("estimation", "Estimation (Section 7.3)", blocks)


def _attitude_filter(sv) -> str:
    names = sorted({getattr(t, "attitude_filter", "?") for t in sv.tracks.values()})
    return ", ".join(names)


def _slug(name: str) -> str:
    return name.replace("_", "-")


_CAPTIONS = {
    "positions": "x, y, z and ψ against their references (Figs. 7.27(b–d), 7.30(b–d))",
    "euler_angles": "roll, pitch and yaw, true and estimated (Figs. 7.28, 7.31)",
    "forces_moments": "commanded thrust and moments (Figs. 7.29, 7.32)",
    "pwm": "PWM command per rotor, saturation limits dashed (Figs. 8.7, 8.13)",
    "error_histograms": "absolute tracking error from 20 s, when the racetrack starts "
    "(Figs. 8.8, 8.14)",
    "velocity_estimation": "true and estimated velocities in a 2 s window (top) and the "
    "estimation error over the run as its 1 s moving RMS, moving maximum shaded (bottom; "
    "Figs. 7.23, 7.24)",
    "jerk_estimation": "true and estimated jerk in a 2 s window (top) and the error's 1 s "
    "moving RMS and maximum (bottom; Figs. 7.25, 7.26)",
    "attitude_estimation": "attitude estimation error and its 1 s moving RMS",
}

#: Actuation variances are shown scaled: (key, label, scale, unit).
_VAR_SHOWN = (
    ("T_N2", "var T", 1e4, "10⁻⁴ N²"),
    ("tau_phi_N2m2", "var τφ", 1e6, "10⁻⁶ N²·m²"),
    ("tau_theta_N2m2", "var τθ", 1e6, "10⁻⁶ N²·m²"),
    ("tau_psi_N2m2", "var τψ", 1e6, "10⁻⁶ N²·m²"),
)


def tracking_section(sv, figs: Mapping[str, dict]) -> Section:
    plan = sv.plan
    quick_note = (
        f"quick run: {plan.track_duration_s:g} s of the trajectory, not comparable with Table 7.32"
        if plan.quick
        else ""
    )
    rows = []
    for a, tr in sv.tracks.items():
        th = tr.thesis_rmse
        row: list[Any] = [a]
        for k, _, _ in _RMSE_KEYS:
            v = _f(tr.rmse.get(k))
            t = None if th is None else _f(th.get(k))
            if not math.isfinite(v):
                row.append(Cell(None, "diverged", "bad"))
            elif plan.quick and t is not None:
                row.append(Cell(v, quick_note))
            elif t is not None and abs(v - t) > _RMSE_REL_TOL * t:
                row.append(Cell(v, _RMSE_YAW_NOTE if k == "yaw_deg" else _RMSE_NOTE))
            else:
                row.append(v)
            row.append(t)
        rows.append(row)
    cols = [Column("architecture", "Id")]
    for k, lab, u in _RMSE_KEYS:
        axis = k.split("_")[0]
        cols += [Column(f"rmse-{axis}", lab, u, 4), Column(f"thesis-{axis}", f"{lab}, 7.32", u, 4)]
    var_rows = [
        [a, *[_f(tr.actuation_variance.get(k)) * sc for k, _, sc, _ in _VAR_SHOWN]]
        for a, tr in sv.tracks.items()
    ]
    var_cols = [Column("architecture", "Id")] + [
        Column(f"var-{k.split('_N')[0].replace('_', '-').lower()}", lab, u, 3)
        for k, lab, _, u in _VAR_SHOWN
    ]
    duration = (
        "the whole trajectory"
        if plan.track_duration_s is None
        else f"the first {plan.track_duration_s:g} s of the trajectory (quick run)"
    )
    rows_732 = ", ".join(f"{a} = {name}" for a, name in THESIS_ROW.items())
    blocks: list[Any] = [
        "Each architecture flies the trajectory of Section 7.4 (yaw zero; take-off, then "
        "straights at 0.05 m/s and semicircles at 0.05π rad/s; reconstructed from the text, "
        f"which gives no coordinates) over {duration}, with sensor noise and the estimators in "
        "the loop. RMSE of the true position and yaw against the reference over the whole run, "
        f"take-off included. Rows of Table 7.32: {rows_732}; it has no fl-static-noint row.",
        Table("rmse", "Tracking RMSE, ours beside Table 7.32", cols, rows),
        *_rmse_findings(sv),
        Table(
            "actuation-variance",
            "Variance of the commanded force and moments about a 400-sample moving average "
            "(the measure of Table 8.4)",
            var_cols,
            var_rows,
        ),
        Plot(
            "trajectories",
            _trajectories_figure(sv.tracks),
            "Every architecture's flown path and the reference (Figs. 7.27(a), 7.30(a)).",
            dpi=_DPI,
        ),
    ]
    for a, by_name in figs.items():
        plots = [
            Plot(f"track-{a}-{_slug(name)}", fig, f"{a}: {_CAPTIONS[name]}.", dpi=_DPI)
            for name, fig in by_name.items()
            if name not in _ESTIMATION_FIGURES
        ]
        if plots:
            blocks.append(
                Details(
                    f"{a}: positions, Euler angles, forces and moments, PWM"
                    + (", error histograms" if "error_histograms" in by_name else "")
                    + f" ({len(plots)} figures)",
                    plots,
                )
            )
    return Section("tracking", "Trajectory tracking (Section 7.4)", blocks)


_RMSE_YAW_NOTE = (
    f"differs from Table 7.32 by more than {_RMSE_REL_TOL:.0%}: the yaw tracking error is of the "
    "size of the attitude filter's yaw estimation error (the controller holds its estimate of "
    "ψ); see the comparison under this table"
)


def _rmse_findings(sv) -> list[str]:
    """What the RMSE table says beside Table 7.32, in numbers of this run."""
    tracks = sv.tracks
    out = []
    in_table = [a for a in THESIS_ROW if a in tracks and tracks[a].thesis_rmse]
    if len(in_table) >= 2:

        def pos(r):
            return math.sqrt(sum(r[k] ** 2 for k in ("x_m", "y_m", "z_m")))

        ours = sorted(in_table, key=lambda a: pos(tracks[a].rmse))
        thesis = sorted(in_table, key=lambda a: pos(tracks[a].thesis_rmse))
        lin = [a for a in in_table if a.startswith("lqr")]
        nonlin = [a for a in in_table if a.startswith("fl")]
        nl_better = max(pos(tracks[a].rmse) for a in nonlin) < min(pos(tracks[a].rmse) for a in lin)
        out.append(
            "Position RMSE, best first — here: "
            + ", ".join(ours)
            + "; Table 7.32: "
            + ", ".join(thesis)
            + ". The thesis notes that the nonlinear approaches achieve smaller RMSE; here "
            + (
                "every nonlinear architecture's position RMSE is below every linear one's."
                if nl_better
                else "that does not hold for every pair."
            )
        )
    pairs = [
        f"{a} {tr.rmse['yaw_deg']:.3f} / {tr.estimation['attitude']['yaw_rms_deg']:.3f}"
        for a, tr in tracks.items()
    ]
    out.append(
        "Yaw: tracking RMSE / yaw estimation error RMS (deg) — " + "; ".join(pairs) + ". The "
        "yaw loop drives its estimate of ψ to the reference, so the true ψ is off by the "
        "estimation error; Table 7.32's 0.02–0.03° is below the yaw estimation error of the "
        "filter simulated here."
    )
    return out


_RMSE_NOTE = (
    f"differs from Table 7.32 by more than {_RMSE_REL_TOL:.0%}: the trajectory is reconstructed "
    "from the text of Section 7.4 (no coordinates printed), and the noise realisation differs"
)
