"""The study report built from parts: one module per section, each a function from the study's
typed results to the report's document model (:mod:`quadlab.report.document`).

:data:`SECTIONS` lists the sections in the report's order; adding a section is one function and
one entry there. :func:`build_report` assembles the :class:`~quadlab.report.document.Report`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

from quadlab.analysis.ranking import Comparison
from quadlab.constants import DEFAULT_DT
from quadlab.report.document import Report, Section
from quadlab.report.sections.bode import bode_section
from quadlab.report.sections.comparison import comparison_section, ranking_card
from quadlab.report.sections.computation import computation_section
from quadlab.report.sections.design import design_section
from quadlab.report.sections.differences import differences_section
from quadlab.report.sections.robustness import robustness_section
from quadlab.report.sections.run import run_section
from quadlab.report.sections.step import step_section
from quadlab.report.sections.summary import summary_paragraphs
from quadlab.report.sections.tracking import estimation_section, track_figures, tracking_section
from quadlab.report.sections.tuning import tuning_section

__all__ = ["SECTIONS", "ReportInputs", "build_report"]

if TYPE_CHECKING:  # pragma: no cover - the study imports the report, not the reverse
    from quadlab.studies.study_types import RunInfo


@dataclass(frozen=True)
class ReportInputs:
    """What every section may read: the study's values, the comparison, the run's provenance,
    and the tracking figures (drawn once, shared by the estimation and tracking sections)."""

    sv: Any
    comparison: Comparison
    run_info: RunInfo

    @cached_property
    def track_figures(self) -> Mapping[str, dict]:
        """:func:`track_figures` of ``sv``, drawn when the first section asks for them: by then
        ``quadlab study``'s figure pool renders the earlier sections' figures meanwhile (drawn
        up front they took about 2 s of the full report, one core busy, the other idle)."""
        return track_figures(self.sv)


#: The sections in the report's order: each maps the inputs to one Section.
SECTIONS: tuple[Callable[[ReportInputs], Section], ...] = (
    lambda i: comparison_section(i.sv, i.comparison),
    lambda i: design_section(i.sv),
    lambda i: step_section(i.sv),
    lambda i: bode_section(i.sv),
    lambda i: robustness_section(i.sv),
    lambda i: tuning_section(i.sv),
    lambda i: estimation_section(i.sv, i.track_figures),
    lambda i: tracking_section(i.sv, i.track_figures),
    lambda i: _sim_vs_flight(),
    lambda i: computation_section(i.sv, i.run_info),
    lambda i: differences_section(i.sv),
    lambda i: run_section(i.sv, i.run_info),
)


def _sim_vs_flight() -> Section:
    """The stored run of ``quadlab sim-vs-flight`` (:mod:`quadlab.studies.sim_vs_flight`)."""
    # Imported here: the study module imports the simulator; the report only needs it here.
    from quadlab.studies.sim_vs_flight import sim_vs_flight_section

    return sim_vs_flight_section()


def build_report(
    sv,
    comparison: Comparison,
    run_info: RunInfo,
    *,
    on_section: Callable[[Section], None] | None = None,
) -> Report:
    """The report of one run: the summary, the ranking card, then :data:`SECTIONS`.

    ``on_section`` is called with each section as soon as it is built (``quadlab study`` hands
    its figures to a :class:`~quadlab.report.figure_pool.FigurePool` there, which starts
    rendering them while the next sections are built).
    """
    plan = sv.plan
    inputs = ReportInputs(sv, comparison, run_info)
    title = "Linear and nonlinear control of the AR.Drone 2.0 — study report"
    if plan.quick:
        title += " (quick run)"
    summary = summary_paragraphs(sv, comparison)
    ranking = ranking_card(comparison)
    sections = []
    for build in SECTIONS:
        sections.append(build(inputs))
        if on_section is not None:
            on_section(sections[-1])
    return Report(
        title=title,
        summary=summary,
        ranking=ranking,
        sections=sections,
        meta={
            "run": "quick" if plan.quick else "full",
            "seed": str(plan.seed),
            "executor": str(run_info.executor),
            "units": str(run_info.n_units),
            "sweep": f"{run_info.sweep_s:.1f} s",
            "dt": f"{DEFAULT_DT} s",
        },
    )
