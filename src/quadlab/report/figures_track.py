"""Figures of the tracking study (Section 7.4, Chapter 8): pure functions returning Figures.

Each takes a :class:`~quadlab.studies.track.TrackStudy` and returns a Matplotlib Figure (Agg
backend). Every axis is labelled with its unit; angles are shown in degrees (labelled), while the
study computes in radians. :func:`all_figures` returns all of them by name.

=====================  ============================================================
function               thesis figures
=====================  ============================================================
trajectory_3d          7.27(a), 7.30(a), 8.3, 8.9 — reference and flown path in 3-D
positions              7.27(b–d), 7.30(b–d), 8.4, 8.10 — x, y, z, ψ against time
euler_angles           7.28, 7.31, 8.5, 8.11 — roll, pitch, yaw: true and estimated
forces_moments         7.29, 7.32, 8.6, 8.12 — commanded T, τφ, τθ, τψ
pwm                    8.7, 8.13 — per-rotor PWM
velocity_estimation    7.23, 7.24 — true and estimated velocities, estimation error
jerk_estimation        7.25, 7.26 — true and estimated jerk, error (jerk-filter runs)
attitude_estimation    (Section 7 intro) — attitude estimation error
error_histograms       8.8, 8.14 — |tracking error| histograms from 20 s
=====================  ============================================================
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from quadlab.analysis.tracking import tracking_errors, wrap_angle
from quadlab.report.figure import new_figure

__all__ = [
    "trajectory_3d",
    "positions",
    "euler_angles",
    "forces_moments",
    "pwm",
    "velocity_estimation",
    "jerk_estimation",
    "attitude_estimation",
    "error_histograms",
    "all_figures",
    "TRACKING_START_S",
]

#: Start of the racetrack (Section 8.2: "initiates at 20 seconds"): the histograms' window.
TRACKING_START_S = 20.0

_AXES = ("x", "y", "z")
_INPUTS = (("T", "N"), ("τφ", "N·m"), ("τθ", "N·m"), ("τψ", "N·m"))


#: Width of every figure, in (fits the report's 1400 px layout unscaled: see figures.py).
_WIDTH_IN = 10.0
#: Zoom window of the estimation figures, s, and the window of their RMS envelope, s.
ZOOM_S = 2.0
RMS_WINDOW_S = 1.0


def _title(study, what: str) -> str:
    """The figure's title: architecture, filter, noise (the seed is in the report's table of
    units and in the run's data, not in a title)."""
    noise = "sensor noise" if study.noise else "no noise"
    return f"{study.architecture}, {study.attitude_filter} filter, {noise}: {what}"


def _rolling(t: np.ndarray, e: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving RMS and moving maximum of |e| over ``window_s`` seconds."""
    from numpy.lib.stride_tricks import sliding_window_view

    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    w = max(1, min(e.size, int(round(window_s / dt))))
    a = np.abs(e)
    rms = np.sqrt(np.convolve(a**2, np.ones(w) / w, mode="same"))
    pad = np.pad(a, (w // 2, w - 1 - w // 2), mode="edge")
    return rms, sliding_window_view(pad, w).max(axis=1)


def _zoom_window(t: np.ndarray, true: np.ndarray, width_s: float) -> tuple[float, float]:
    """The ``width_s`` seconds around the largest |true| value (inside the run)."""
    if t.size == 0:
        return 0.0, width_s
    c = float(t[int(np.nanargmax(np.abs(true)))])
    lo = min(max(float(t[0]), c - width_s / 2), max(float(t[0]), float(t[-1]) - width_s))
    return lo, lo + width_s


def trajectory_3d(study) -> Figure:
    """Reference and flown path in 3-D, take-off included, with the top view (x–y) beside it."""
    res = study.result
    x, r = res.states[0], res.references[0]
    fig = new_figure(_WIDTH_IN, 4.8)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(r[:, 0], r[:, 1], r[:, 2], "k--", lw=1.0, label="reference")
    ax.plot(x[:, 0], x[:, 1], x[:, 2], lw=1.2, color="tab:blue", label="flown")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect(None, zoom=0.95)  # keeps the z label clear of the next axes
    ax.legend(loc="upper left", fontsize=9)
    top = fig.add_subplot(1, 2, 2)
    top.plot(r[:, 0], r[:, 1], "k--", lw=1.0, label="reference")
    top.plot(x[:, 0], x[:, 1], lw=1.2, color="tab:blue", label="flown")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view", fontsize=9)
    top.grid(alpha=0.3)
    fig.suptitle(_title(study, "trajectory"), fontsize=10)
    return fig


def positions(study) -> Figure:
    """x, y, z and ψ against time with their references."""
    res = study.result
    x, r, t = res.states[0], res.references[0], res.time
    fig = new_figure(9.0, 5.6)
    axes = fig.subplots(2, 2, sharex=True)
    for j, ax in enumerate(axes.ravel()[:3]):
        ax.plot(t, r[:, j], "k--", lw=0.9, label="reference")
        ax.plot(t, x[:, j], lw=1.1, label="flown")
        ax.set_ylabel(f"{_AXES[j]} (m)")
    ax = axes[1, 1]
    ax.plot(t, np.rad2deg(r[:, 3]), "k--", lw=0.9, label="reference")
    ax.plot(t, np.rad2deg(x[:, 5]), lw=1.1, label="flown")
    ax.set_ylabel("ψ (deg)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=9)
    fig.suptitle(_title(study, "positions and yaw"), fontsize=10)
    return fig


def euler_angles(study) -> Figure:
    """Roll, pitch and yaw (deg): true and estimated."""
    res = study.result
    t, x, xh = res.time, res.states[0], study.estimates.x_hat
    fig = new_figure(_WIDTH_IN, 3.4)
    axes = fig.subplots(1, 3, sharex=True)
    for j, (ax, name) in enumerate(zip(axes, ("φ", "θ", "ψ"), strict=True)):
        ax.plot(t, np.rad2deg(x[:, 3 + j]), lw=1.0, label="true")
        ax.plot(t, np.rad2deg(xh[:, 3 + j]), lw=0.8, alpha=0.8, label="estimated")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=9)
    fig.suptitle(_title(study, "Euler angles"), fontsize=10)
    return fig


def forces_moments(study) -> Figure:
    """The commanded thrust and moments."""
    res = study.result
    t, u = res.time, res.u_commanded[0]
    fig = new_figure(9.0, 5.6)
    axes = fig.subplots(2, 2, sharex=True)
    for j, ax in enumerate(axes.ravel()):
        name, unit = _INPUTS[j]
        ax.plot(t, u[:, j], lw=0.8)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(_title(study, "commanded force and moments"), fontsize=10)
    return fig


def pwm(study) -> Figure:
    """Per-rotor PWM commands (saturation limits dashed)."""
    res = study.result
    t, p = res.time, res.pwm_percent[0]
    fig = new_figure(8.0, 3.8)
    ax = fig.subplots()
    for i in range(4):
        ax.plot(t, p[:, i], lw=0.8, label=f"rotor {i + 1}")
    par = res.params[0]
    for key in ("pwm_min", "pwm_max"):
        if key in par:
            ax.axhline(float(par[key]), color="k", lw=0.7, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("PWM (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, ncol=4)
    ax.set_title(_title(study, "PWM commands"), fontsize=9)
    return fig


def _estimate_figure(study, t, true, est, names, unit, what) -> Figure:
    """Top: true and estimated signal in a :data:`ZOOM_S` window (the whole run hides the
    truth under the estimate's noise); bottom: the estimation error over the whole run as its
    :data:`RMS_WINDOW_S` moving RMS, with the moving maximum of |e| shaded, and the zoom window
    marked."""
    fig = new_figure(_WIDTH_IN, 5.8)
    axes = fig.subplots(2, 3)
    for j in range(3):
        lo, hi = _zoom_window(t, true[:, j], ZOOM_S)
        keep = (t >= lo) & (t <= hi)
        ax = axes[0, j]
        ax.plot(t[keep], est[keep, j], lw=0.9, alpha=0.8, color="tab:orange", label="estimated")
        ax.plot(t[keep], true[keep, j], lw=1.6, color="tab:blue", label="true", zorder=3)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{names[j]} ({unit})")
        ax.set_title(f"zoom {lo:.1f}–{hi:.1f} s", fontsize=10)
        ax.grid(alpha=0.3)
        ax = axes[1, j]
        rms, peak = _rolling(t, est[:, j] - true[:, j], RMS_WINDOW_S)
        ax.fill_between(t, 0.0, peak, color="tab:red", alpha=0.18, lw=0, label="moving max")
        ax.plot(t, rms, lw=1.1, color="tab:red", label=f"{RMS_WINDOW_S:g} s moving RMS")
        ax.axvspan(lo, hi, color="0.5", alpha=0.15, lw=0)
        ax.set_ylim(bottom=0.0)
        ax.set_ylabel(f"|e {names[j]}| ({unit})")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=9)
    axes[1, 0].legend(fontsize=9)
    fig.suptitle(_title(study, what), fontsize=11)
    return fig


def velocity_estimation(study) -> Figure:
    """True and estimated inertial velocities and the absolute estimation error."""
    res = study.result
    return _estimate_figure(
        study,
        res.time,
        res.states[0][:, 6:9],
        study.estimates.x_hat[:, 6:9],
        ("ẋ", "ẏ", "ż"),
        "m/s",
        "velocity estimation",
    )


def jerk_estimation(study) -> Figure:
    """True and estimated jerk and the absolute error (only for runs with the jerk filter)."""
    if study.estimates.jerk_hat is None:
        raise ValueError(
            f"{study.architecture} runs no jerk filter (only fl-dynamic and fl-cascade do)"
        )
    from quadlab.analysis.tracking import true_jerk

    res = study.result
    return _estimate_figure(
        study,
        res.time,
        true_jerk(res, study.estimates),
        study.estimates.jerk_hat,
        ("x⁽³⁾", "y⁽³⁾", "z⁽³⁾"),
        "m/s³",
        "jerk estimation",
    )


def attitude_estimation(study) -> Figure:
    """Roll, pitch and yaw estimation error (deg)."""
    res = study.result
    t = res.time
    e = np.rad2deg(wrap_angle(study.estimates.x_hat[:, 3:6] - res.states[0][:, 3:6]))
    fig = new_figure(_WIDTH_IN, 3.4)
    axes = fig.subplots(1, 3, sharex=True)
    for j, (ax, name) in enumerate(zip(axes, ("φ", "θ", "ψ"), strict=True)):
        rms, _ = _rolling(t, e[:, j], RMS_WINDOW_S)
        ax.plot(t, e[:, j], lw=0.5, color="tab:red", alpha=0.35, label="error")
        ax.plot(t, rms, lw=1.1, color="k", label=f"{RMS_WINDOW_S:g} s moving RMS")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{name} estimate − true (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=9)
    fig.suptitle(_title(study, "attitude estimation error"), fontsize=10)
    return fig


def error_histograms(study, t_start: float = TRACKING_START_S, bins: int = 40) -> Figure:
    """Histograms of the absolute tracking error of x, y, z (m) and ψ (deg) for ``t >= t_start``
    (Figs. 8.8 and 8.14: "during the tracking trajectory (initiates at 20 seconds)")."""
    errs = tracking_errors(study.result, t_start).T
    labels = ("|e x| (m)", "|e y| (m)", "|e z| (m)", "|e ψ| (deg)")
    fig = new_figure(9.0, 5.6)
    axes = fig.subplots(2, 2)
    for ax, e, lab in zip(axes.ravel(), errs, labels, strict=True):
        ax.hist(e, bins=bins, color="tab:blue", alpha=0.85)
        ax.set_xlabel(lab)
        ax.set_ylabel("samples (-)")
        ax.grid(alpha=0.3)
    fig.suptitle(_title(study, f"absolute tracking error from {t_start:g} s"), fontsize=10)
    return fig


def all_figures(study) -> dict[str, Figure]:
    """Every figure of one study, by name (``jerk_estimation`` only when the jerk filter ran)."""
    figs = {
        "trajectory_3d": trajectory_3d(study),
        "positions": positions(study),
        "euler_angles": euler_angles(study),
        "forces_moments": forces_moments(study),
        "pwm": pwm(study),
        "velocity_estimation": velocity_estimation(study),
        "attitude_estimation": attitude_estimation(study),
        "error_histograms": error_histograms(study),
    }
    if study.estimates.jerk_hat is not None:
        figs["jerk_estimation"] = jerk_estimation(study)
    return figs
