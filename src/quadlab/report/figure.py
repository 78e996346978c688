"""Matplotlib figures for the report, without pyplot's global state.

:func:`new_figure` makes a :class:`matplotlib.figure.Figure` on its own Agg canvas (never an
interactive backend, never registered with pyplot, so nothing needs closing);
:func:`check_figure_labels` insists that every visible axis carries a label with a unit;
:func:`render_png` draws a :class:`~quadlab.report.document.Plot` to repeatable PNG bytes.
"""

from __future__ import annotations

import io
import re
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.category import UnitData
from matplotlib.figure import Figure

from quadlab.report.layout import GridLayout

if TYPE_CHECKING:  # pragma: no cover
    from quadlab.report.document import Plot

__all__ = [
    "FigureLabelError",
    "check_figure_labels",
    "new_figure",
    "render_png",
    "smallest_tick_label_pt",
]

# A label names the quantity, then its unit in parentheses or brackets: "time (s)", "z [m]".
_UNIT_RE = re.compile(r"\S.*[(\[][^()\[\]]+[)\]]\s*$")


class FigureLabelError(ValueError):
    """A figure has an axis without a label, or a label without a unit."""


def new_figure(width_in: float = 6.4, height_in: float = 3.6) -> Figure:
    """A pyplot-free Matplotlib figure on an Agg canvas, laid out by
    :class:`~quadlab.report.layout.GridLayout` (constrained layout unless it is a grid).

    Parameters
    ----------
    width_in, height_in : float
        Size, inches (rendered at ``Plot.dpi`` pixels per inch).
    """
    fig = Figure(figsize=(width_in, height_in), layout=GridLayout())
    FigureCanvasAgg(fig)
    return fig


def _suplabel(fig: Figure, which: str) -> str:
    getter = getattr(fig, f"get_sup{which}label", None)  # Matplotlib >= 3.10
    if getter is not None:
        return getter()
    text = getattr(fig, f"_sup{which}label", None)  # older versions keep it private
    return text.get_text() if text is not None else ""


def _axis_label(fig: Figure, ax: Any, axis_name: str) -> str:
    """The label that describes one axis: its own, a shared sibling's, or the figure's sup-label."""
    own = getattr(ax, f"get_{axis_name}label")()
    if own or axis_name == "z":
        return own
    for sibling in getattr(ax, f"get_shared_{axis_name}_axes")().get_siblings(ax):
        if label := getattr(sibling, f"get_{axis_name}label")():
            return label
    return _suplabel(fig, axis_name)


def check_figure_labels(fig: Figure, *, name: str = "figure") -> None:
    """Raise :class:`FigureLabelError` unless every visible axis has a label with a unit.

    A label must name the quantity and end with its unit in parentheses or brackets:
    ``"time (s)"``, ``"z [m]"``, ``"gain (-)"``. A categorical axis (plotted against strings, e.g.
    architecture names) needs a label but has no unit. An axis without its own label passes if an
    axes it is shared with (``sharex``/``sharey``, ``twinx``) has one, or if the figure has a
    ``supxlabel``/``supylabel``. Axes switched off (``ax.axis("off")``) are skipped; a colorbar
    needs one label (its long axis); a 3-D axes needs x, y and z labels. The figure must have at
    least one visible axes.
    """
    # mplot3d keeps ``axison`` False and draws its own panes, so a 3-D axes counts as visible.
    axes = [
        ax
        for ax in fig.get_axes()
        if ax.get_visible() and (ax.axison or getattr(ax, "name", "") == "3d")
    ]
    if not axes:
        raise FigureLabelError(f"{name} has no visible axes")
    problems: list[str] = []
    for i, ax in enumerate(axes):
        where = f"axes {i}" + (f" ({ax.get_title()!r})" if ax.get_title() else "")
        names = ["x", "y"] + (["z"] if hasattr(ax, "get_zlabel") else [])
        labels = {n: _axis_label(fig, ax, n) for n in names}
        if ax.get_label() == "<colorbar>":
            labels = {n: v for n, v in labels.items() if v} or {"colorbar": ""}
        for axis_name, label in labels.items():
            axis = getattr(ax, f"{axis_name}axis", None)
            categorical = axis is not None and isinstance(axis.get_units(), UnitData)
            if not label:
                problems.append(f"{where}: the {axis_name} axis has no label")
            elif not categorical and not _UNIT_RE.match(label):
                problems.append(f"{where}: the {axis_name} label {label!r} has no unit")
    if problems:
        raise FigureLabelError(
            f"{name}: every axis needs a label with its unit in parentheses or brackets, "
            f"e.g. 'time (s)', 'z [m]', 'gain (-)': " + "; ".join(problems)
        )


def render_png(plot: Plot) -> bytes:
    """Check the labels of ``plot.figure`` and render it to PNG bytes with the Agg canvas.

    The figure's own canvas is restored afterwards. PNG metadata carries no software version, and
    the layout is settled before drawing, so rendering is repeatable: the same figure gives the same
    bytes every time, on any machine with the same Matplotlib and fonts. The image is written as an
    8-bit palette PNG on white (:func:`_palette_png`), which keeps the report small.

    The figure is drawn once, to Agg's raw RGBA, quantized directly. A grid figure of
    :class:`~quadlab.report.layout.GridLayout` is laid out once at the final dpi and drawn with
    the engine detached (the layout depends only on the figure's content). Any other figure
    gets one pass of its layout engine first (constrained layout settles on its second pass,
    and without this the first render of a figure would differ from every later one), then the
    draw. Matplotlib's own path (a whole draw without rendering, then its PNG, decoded again)
    gives the same bytes (``tests/test_report_parallel.py``) at more CPU.
    """
    fig = plot.figure
    check_figure_labels(fig, name=f"figure {plot.figure_id!r}")
    previous = fig.canvas
    buf = _RawBuffer()
    with _ticks_updated_once(fig):
        try:
            canvas = FigureCanvasAgg(fig)
            engine = fig.get_layout_engine()
            if isinstance(engine, GridLayout) and engine.settles_in_one_pass(fig):
                # laid out once at the final dpi, then drawn once without the engine (with one,
                # print_figure lays out and walks every artist again before it draws)
                with _at_dpi(fig, plot.dpi):
                    engine.execute(fig)
                with _without_layout_engine(fig):
                    canvas.print_figure(buf, format="rgba", dpi=plot.dpi)  # type: ignore[arg-type]
            else:
                if engine is not None:
                    engine.execute(fig)
                canvas.print_figure(buf, format="rgba", dpi=plot.dpi)  # type: ignore[arg-type]
        finally:
            fig.set_canvas(previous)
    return _palette_png(buf.data, size=buf.size)


@contextmanager
def _ticks_updated_once(fig: Figure) -> Iterator[None]:
    """While the figure is laid out and drawn, each axis of its 2-D axes places and labels its
    ticks once per state, not once per question asked of it.

    Matplotlib's ``Axis._update_ticks`` runs the locator and the formatter and moves every tick;
    a tight box asks for it from the axis, from each of the four spines and from the sibling
    axes' label placement, and the draw asks again: 2,873 times for the quick report's 190 axes,
    40 % of its drawing CPU with the ticks' creation; 567 times with this. Between two
    questions nothing it reads changes unless the
    view limits, the axes' place in pixels, the dpi, the scale or the locators and formatters
    do, so the answer is kept for that state (the latest only: the ticks are moved objects, and
    an older state's answer no longer describes them). The figure's pixels are unchanged
    (``tests/test_report_parallel.py`` compares them with Matplotlib's own drawing).
    """
    patched: list[Any] = []
    for ax in fig.get_axes():
        if getattr(ax, "name", "") != "rectilinear":  # 3-D and polar axes place ticks their way
            continue
        axis: Any
        for axis in (ax.xaxis, ax.yaxis):
            axis._update_ticks = _once_per_state(axis)  # this axis only, until the end
            patched.append(axis)
    try:
        yield
    finally:
        for axis in patched:
            vars(axis).pop("_update_ticks", None)


def _once_per_state(axis: Any) -> Any:
    update = type(axis)._update_ticks.__get__(axis)
    last: list[Any] = [None, None]  # the state, the ticks to draw

    def update_ticks() -> list[Any]:
        ax = axis.axes
        state = (
            tuple(axis.get_view_interval()),
            ax.bbox.bounds,
            ax.figure.dpi,
            axis.get_scale(),
            *(id(f) for f in (axis.get_major_locator(), axis.get_major_formatter())),
            *(id(f) for f in (axis.get_minor_locator(), axis.get_minor_formatter())),
        )
        if last[0] != state:
            last[:] = [state, update()]
        return list(last[1])

    return update_ticks


@contextmanager
def _at_dpi(fig: Figure, dpi: float) -> Iterator[None]:
    old = fig.dpi
    fig.dpi = dpi
    try:
        yield
    finally:
        fig.dpi = old


@contextmanager
def _without_layout_engine(fig: Figure) -> Iterator[None]:
    engine = fig.get_layout_engine()
    with rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)  # with these rcParams, None means no engine at all
    try:
        yield
    finally:
        fig.set_layout_engine(engine)


class _RawBuffer:
    """A file for Agg's ``print_raw``: keeps the RGBA bytes and the image size (w, h) px."""

    def __init__(self) -> None:
        self.data = b""
        self.size = (0, 0)

    def write(self, b: Any) -> int:
        view = memoryview(b)
        shape = view.shape or ()
        if len(shape) != 3 or shape[2] != 4:
            raise ValueError(f"expected Agg's (height, width, 4) RGBA buffer, got {shape}")
        self.size = (shape[1], shape[0])
        self.data = view.tobytes()
        return len(self.data)

    def seek(self, offset: int, whence: int = 0) -> int:  # Matplotlib takes a file by its seek
        return 0


def _palette_png(image: bytes, colors: int = 256, *, size: tuple[int, int] | None = None) -> bytes:
    """The figure as an 8-bit palette PNG (white background, no dithering): a quarter to a
    third of the RGBA bytes, indistinguishable for line plots, and still repeatable (the
    quantization is deterministic). ``image`` is a PNG, or with ``size`` (width, height) px
    raw 8-bit RGBA bytes, rows top to bottom.

    Pillow's maximum-coverage quantizer, not its median cut: on eight of the quick study's
    figures it took 33–44 ms a figure instead of 72 ms (with the encoding), and it is closer to
    the RGB image (largest channel error 9 instead of 87, 99.9th percentile at most 8 instead
    of 17; white stays exact). Fast octree is faster still, but turns the white background to
    254 (``scripts/quantizers.py``)."""
    from PIL import Image

    if size is None:
        with Image.open(io.BytesIO(image)) as im:
            rgba = im.convert("RGBA")
    else:
        rgba = Image.frombuffer("RGBA", size, image, "raw", "RGBA", 0, 1)
    flat = Image.new("RGB", rgba.size, (255, 255, 255))
    flat.paste(rgba, mask=rgba.getchannel("A"))
    pal = flat.quantize(colors=colors, method=Image.Quantize.MAXCOVERAGE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    # zlib's default level, not PIL's optimize (level 9): 8 % more bytes, half the CPU
    pal.save(out, format="PNG")
    return out.getvalue()


def smallest_tick_label_pt(fig: Figure) -> float | None:
    """The smallest font size (pt) of the tick labels that a drawn figure shows, over every
    visible axes (x, y and, in 3-D, z); ``None`` if it shows none. The report writes it on the
    image (``data-tick-pt``) so that a browser can check the size the labels are shown at:
    ``pt × dpi / 72 × shown width / natural width`` CSS px."""
    sizes = []
    for ax in fig.get_axes():
        if not ax.get_visible():
            continue
        for axis in (getattr(ax, n, None) for n in ("xaxis", "yaxis", "zaxis")):
            if axis is None:
                continue
            for t in axis.get_ticklabels(which="both"):
                if t.get_visible() and t.get_text():
                    sizes.append(float(t.get_fontsize()))
    return min(sizes) if sizes else None


def _png_size(png: bytes) -> tuple[int, int]:
    """Width and height in pixels from the IHDR chunk."""
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    return struct.unpack(">II", png[16:24])
