"""CPU seconds of drawing a study report's figures, and what ``layout_problems`` finds in them.

Runs the study (``--quick`` or the full one) on a 2-process pool into a temporary directory, builds
its report again in this process and renders every figure with ``render_png``, one after the
other: the figures' CPU s in this process, of which PNG encoding, and for each figure whose
drawn layout has problems (``quadlab.report.layout.layout_problems``) the first few. With
``--pool`` the figures are rendered as ``quadlab study`` renders them, on two forked children
(``FigurePool``), and their CPU s is that of the children. CPU figures for docs/benchmarks.md,
not a test; run against older code with ``PYTHONPATH=<worktree>/src``::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/report_cpu.py [--quick] [--pool]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time

from matplotlib.backends.backend_agg import FigureCanvasAgg

import quadlab.report.figure as figure_module
from quadlab.executor import ExecutionConfig
from quadlab.report.document import Plot, iter_blocks
from quadlab.report.figure_pool import FigurePool
from quadlab.report.sections import build_report
from quadlab.studies.ranking import compare_architectures
from quadlab.studies.study import run_study
from quadlab.studies.study_types import RunInfo


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick study's report")
    ap.add_argument("--pool", action="store_true", help="render on two forked children")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="quadlab-report-cpu-") as out:
        result = run_study(out, quick=args.quick, config=ExecutionConfig(workers=2), progress=False)
    sv = result.values
    info = RunInfo(executor="in-process", n_units=0, sweep_s=0.0, attempts={}, seeds={})
    report = build_report(sv, compare_architectures(sv), info)
    plots = [b for s in report.sections for b in iter_blocks(s.blocks) if isinstance(b, Plot)]
    err = sys.stderr
    if args.pool:
        before = _children_cpu()
        with FigurePool(2) as pool:
            pool.results(plots)
        print(f"{len(plots)} figures on 2 children: {_children_cpu() - before:.2f} CPU s", file=err)
        return
    encode = [0.0]
    palette_png = figure_module._palette_png

    def timed_palette_png(*a, **kw):
        t = time.process_time()
        try:
            return palette_png(*a, **kw)
        finally:
            encode[0] += time.process_time() - t

    figure_module._palette_png = timed_palette_png
    t0 = time.process_time()
    for plot in plots:
        figure_module.render_png(plot)
    total = time.process_time() - t0
    print(f"{len(plots)} figures: {total:.2f} CPU s, PNG encoding {encode[0]:.2f}", file=err)
    for plot in plots:
        fig = plot.figure
        fig.dpi = plot.dpi
        FigureCanvasAgg(fig).draw()
        problems = _layout_problems(fig)
        if problems:
            print(f"  {plot.figure_id}: {'; '.join(problems[:3])}", file=err)


def _layout_problems(fig) -> list[str]:
    """``layout_problems`` where the code has it (older code has none: nothing to report)."""
    try:
        from quadlab.report.layout import layout_problems
    except ImportError:
        return []
    return layout_problems(fig)


if __name__ == "__main__":
    main()
