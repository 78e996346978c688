"""The summary card's paragraphs."""

from __future__ import annotations

from quadlab.constants import EIGENVALUE_TOLERANCE
from quadlab.report.sentences import label as _label
from quadlab.report.sentences import (
    summary_sentences,
)


def summary_paragraphs(sv, comparison) -> list[str]:
    plan = sv.plan
    out = []
    if plan.quick:
        out.append(
            "QUICK RUN — a reduced study for smoke tests: "
            f"{plan.track_duration_s:g} s of the trajectory, a "
            f"{len(plan.mass_scales)} × {len(plan.inertia_scales)} robustness grid and a short "
            "benchmark; the per-architecture detail figures are drawn only for "
            f"{' and '.join(_label(a) for a in plan.figure_architectures)} (the architectures "
            "Chapter 8 flew), while every table covers all six. Every number is from this run, "
            "but tracking RMSE is not comparable with Table 7.32; run without --quick for the "
            "full study."
        )
    out += summary_sentences(comparison)
    n_printed = sum(
        s["reproduced"] is not None for d in sv.designs.values() for s in d["subsystems"].values()
    )
    n_ok = sum(bool(s["reproduced"]) for d in sv.designs.values() for s in d["subsystems"].values())
    out.append(
        f"Designs: {n_ok} of {n_printed} printed eigenvalue sets reproduce within "
        f"{EIGENVALUE_TOLERANCE:g}; the others are errata entries, highlighted in amber with "
        "their cause. Amber cells differ from the thesis (the note says why), red cells fail a "
        "Chapter 7 criterion, green cells are the best of the six."
    )
    return out
