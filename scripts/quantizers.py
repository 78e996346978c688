"""Pillow's quantizers on the quick report's figures: CPU per figure, bytes, error to the RGB.

Runs the quick study's units in this process, builds its report, renders the first eight figures
to Agg's RGBA as ``render_png`` does, and quantizes each to a 256-colour palette PNG with median
cut, maximum coverage and fast octree (no dithering): CPU s, PNG bytes, the largest and the
99.9th-percentile channel error, and the colour white comes out as. For docs/benchmarks.md and
``quadlab.report.figure._palette_png``, not a test::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/quantizers.py
"""

from __future__ import annotations

import io
import time

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from quadlab.executor import ExecutionConfig, run_units
from quadlab.report.document import Plot, iter_blocks
from quadlab.report.figure import _RawBuffer
from quadlab.report.sections import build_report
from quadlab.studies.ranking import compare_architectures
from quadlab.studies.study import RunInfo, collect_values, plan_study, study_units

METHODS = {
    "median cut": Image.Quantize.MEDIANCUT,
    "maximum coverage": Image.Quantize.MAXCOVERAGE,
    "fast octree": Image.Quantize.FASTOCTREE,
}


def _flat_images(n: int) -> list[Image.Image]:
    plan = plan_study(quick=True)
    units = study_units(plan)
    run = run_units(units, ExecutionConfig(workers=1))
    sv = collect_values(plan, run.values)
    info = RunInfo(run.executor, len(units), run.elapsed_s, dict(run.attempts), {}, ())
    report = build_report(sv, compare_architectures(sv), info)
    plots = [b for s in report.sections for b in iter_blocks(s.blocks) if isinstance(b, Plot)]
    images = []
    for p in plots[:n]:
        buf = _RawBuffer()
        engine = p.figure.get_layout_engine()
        if engine is not None:
            engine.execute(p.figure)
        FigureCanvasAgg(p.figure).print_figure(buf, format="rgba", dpi=p.dpi)
        rgba = Image.frombuffer("RGBA", buf.size, buf.data, "raw", "RGBA", 0, 1)
        flat = Image.new("RGB", rgba.size, (255, 255, 255))
        flat.paste(rgba, mask=rgba.getchannel("A"))
        images.append(flat)
    return images


def main() -> None:
    images = _flat_images(8)
    for name, method in METHODS.items():
        t0 = time.process_time()
        size, worst, p999, white = 0, 0, 0.0, None
        for flat in images:
            pal = flat.quantize(colors=256, method=method, dither=Image.Dither.NONE)
            out = io.BytesIO()
            pal.save(out, format="PNG")
            size += len(out.getvalue())
            err = np.abs(np.asarray(pal.convert("RGB"), int) - np.asarray(flat, int)).max(axis=2)
            worst = max(worst, int(err.max()))
            p999 = max(p999, float(np.percentile(err, 99.9)))
            white = white or pal.convert("RGB").getpixel((0, 0))
        cpu = time.process_time() - t0
        print(
            f"{name:17s} {cpu / len(images) * 1e3:5.0f} ms a figure  {size:8d} bytes  "
            f"error max {worst:3d}, 99.9 % {p999:4.1f}  corner pixel {white}"
        )


if __name__ == "__main__":
    main()
