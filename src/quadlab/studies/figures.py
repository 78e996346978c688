"""Figures of the studies (Matplotlib, Agg backend): pure functions returning Figures.

Every axis is labelled with its unit; angles are shown in degrees (labelled), as the report's
readers expect, while everything computed stays in radians.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

__all__ = ["step_figure", "robustness_map", "robustness_responses", "save"]

_INPUT_LABELS = ("T (N)", "τφ (N·m)", "τθ (N·m)", "τψ (N·m)")
_DEG = {"roll", "pitch", "yaw", "roll-rate", "pitch-rate"}


def _scale(sub: str) -> tuple[float, str]:
    if sub in ("roll-rate", "pitch-rate"):
        return np.rad2deg(1.0), "deg/s"
    if sub in _DEG:
        return np.rad2deg(1.0), "deg"
    return 1.0, "m"


def step_figure(study) -> plt.Figure:
    """Step responses (top row) and the applied inputs (bottom row), one column per subsystem
    — the layout of Figs. 7.2–7.12."""
    subs = list(study.metrics)
    fig, axes = plt.subplots(
        2, len(subs), figsize=(3.2 * len(subs), 5.6), squeeze=False, constrained_layout=True
    )
    from quadlab.studies.step import STEP_SPECS, step_outputs

    for j, sub in enumerate(subs):
        res, m = study.runs[sub], study.metrics[sub]
        s, unit = _scale(sub)
        y = step_outputs(res, STEP_SPECS[sub])[0]
        ax = axes[0, j]
        ax.plot(res.time, s * y, lw=1.6, label="response")
        ax.axhline(s * m.amplitude, color="k", lw=0.8, ls="--", label="reference")
        ax.axhspan(s * m.amplitude * 0.98, s * m.amplitude * 1.02, color="0.85", zorder=0)
        if m.settling_time_s is not None:
            ax.axvline(m.settling_time_s, color="tab:green", lw=0.8, ls=":")
        ts = "—" if m.settling_time_s is None else f"{m.settling_time_s:.2f} s"
        ax.set_title(f"{sub}: Mp {m.overshoot_percent:.2f} %, ts {ts}", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{sub} ({unit})")
        ax.grid(alpha=0.3)
        ax2 = axes[1, j]
        ua = res.u_applied[0]
        key = {
            "height": 0,
            "x": 2,
            "y": 1,
            "yaw": 3,
            "roll": 1,
            "pitch": 2,
            "roll-rate": 1,
            "pitch-rate": 2,
        }[sub]
        ax2.plot(res.time, ua[:, key], lw=1.2, color="tab:red")
        ax2.set_xlabel("time (s)")
        ax2.set_ylabel(f"applied {_INPUT_LABELS[key]}")
        ax2.grid(alpha=0.3)
    fig.suptitle(f"{study.architecture}: step responses (nonlinear closed loop)", fontsize=11)
    return fig


_BEHAVIOUR = {"settled": 0, "oscillatory": 1, "unstable": 2}


def robustness_map(study) -> plt.Figure:
    """Grid of mass × inertia scales: colour = behaviour, ✓ = meets every criterion, text =
    worst position settling time."""
    fig, ax = plt.subplots(
        figsize=(1.1 * len(study.inertia_scales) + 2.2, 3.2), constrained_layout=True
    )
    beh = np.vectorize(_BEHAVIOUR.get)(study.grid("behaviour")).astype(float)
    cmap = ListedColormap(["#4c9f70", "#e3b23c", "#c2443d"])
    ax.imshow(beh, cmap=cmap, vmin=-0.5, vmax=2.5, aspect="auto", origin="lower")
    cells = np.array(study.cells, dtype=object).reshape(beh.shape)
    for i in range(beh.shape[0]):
        for j in range(beh.shape[1]):
            c = cells[i, j]
            ts = [a["settling_time_s"] for k, a in c["axes"].items() if k != "yaw"]
            worst = None if any(t is None for t in ts) else max(ts)
            txt = ("✓ " if c["meets_criteria"] else "✗ ") + (
                "—" if worst is None else f"{worst:.1f} s"
            )
            ax.text(j, i, txt, ha="center", va="center", fontsize=8, color="white")
    ax.set_xticks(range(len(study.inertia_scales)), [f"×{s:g}" for s in study.inertia_scales])
    ax.set_yticks(range(len(study.mass_scales)), [f"×{s:g}" for s in study.mass_scales])
    ax.set_xlabel("inertia scale (–)")
    ax.set_ylabel("mass scale (–)")
    ax.set_title(
        f"{study.architecture}: green settled, amber oscillatory, red unstable", fontsize=9
    )
    return fig


def robustness_responses(study) -> plt.Figure:
    """x, y, height and yaw error of every cell overlaid (Figs. 7.13–7.22)."""
    res = study.result
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.6), constrained_layout=True)
    labels = [("x", 0, "x (m)"), ("y", 1, "y (m)"), ("height", 2, "z (m)")]
    for (_name, j, lab), ax in zip(labels, axes.ravel()[:3], strict=True):
        for k in range(res.n_vehicles):
            ax.plot(res.time, res.states[k, :, j], lw=0.8)
        ax.plot(res.time, res.references[0, :, j], "k--", lw=0.8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    ax = axes[1, 1]
    for k in range(res.n_vehicles):
        ax.plot(res.time, np.rad2deg(res.references[k, :, 3] - res.states[k, :, 5]), lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("yaw ramp error (deg)")
    ax.grid(alpha=0.3)
    fig.suptitle(f"{study.architecture}: {res.n_vehicles} plants, mass × inertia grid", fontsize=10)
    return fig


def save(fig: plt.Figure, path, dpi: int = 110) -> None:
    """Write a PNG and release the figure's memory."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
