"""A layout for the report's grid figures at half the cost of constrained layout, and a check
that nothing in a drawn figure is clipped or overlaps.

Matplotlib's constrained layout measures every axes' tick labels twice per pass and settles only
on its second pass, and ``print_figure`` runs it again with a whole draw before the real one:
about half of a report's CPU (``docs/benchmarks.md``). For a figure whose axes are cells of one
grid (``fig.subplots``, ``fig.add_subplot(r, c, i)``, 3-D axes included), :class:`GridLayout`

1. places every axes in a provisional grid with typical margins (:data:`GUESS_IN`),
2. measures each axes' tight box there (ticks, tick labels, axis labels, title, legend),
3. gives every grid column the widest left and right margin of its axes and every row the
   tallest top and bottom margin, leaves room for the suptitle, and sizes the cells to fill the
   rest of the figure in the grid's width and height ratios,
4. measures once more where that put the cells (a tick label may appear only at the new size),
   keeps the wider margins, and solves again (:data:`MEASURES`).

The result depends only on the figure's content, never on an earlier layout, so drawing a figure
twice gives the same bytes, and ``render_png`` draws it once with the engine detached. Anything
else — a colorbar, a figure legend, ``supxlabel``, nested grids, subfigures — is laid out by
constrained layout, which this engine extends. A tick label that appears only at the final size
could still reach past the margins; :func:`layout_problems` finds that, and the tests run it on
every figure of the quick study's report.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.transforms import Bbox

__all__ = ["EDGE_PAD_IN", "GAP_IN", "GUESS_IN", "MEASURES", "GridLayout", "layout_problems"]

#: Space between the figure's edge and what it shows, inches (constrained layout's ``w_pad``).
EDGE_PAD_IN = 3 / 72
#: Space between the boxes of neighbouring cells (labels included), inches.
GAP_IN = 0.10
#: Measuring passes: the second, where the first put the cells, catches the tick labels that
#: appear only at that size.
MEASURES = 2
#: Provisional margins (left, right, bottom, top) of every cell, inches: a y tick label of four
#: or five characters and its axis label, an x tick label and label below, a title above.
GUESS_IN = (0.75, 0.15, 0.55, 0.30)


@dataclass(frozen=True)
class _Cell:
    """The axes of one grid cell (twins share one) and the rows and columns it spans."""

    axes: tuple[Any, ...]
    rows: range
    cols: range


def _grid_cells(fig: Any) -> tuple[Any, list[_Cell]] | None:
    """The figure's grid and its cells, or ``None`` if the figure is not a plain grid."""
    if fig.legends or getattr(fig, "subfigs", None) or _has_sup_label(fig, "x", "y"):
        return None
    axes = [ax for ax in fig.get_axes() if ax.get_visible()]
    if not axes:
        return None
    grid = None
    by_span: dict[tuple[range, range], list[Any]] = {}
    for ax in axes:
        spec = ax.get_subplotspec()
        if spec is None or getattr(ax, "_colorbar_info", None) is not None:
            return None
        gs = spec.get_gridspec()
        if grid is None:
            grid = gs
        if gs is not grid or hasattr(gs, "_subplot_spec"):
            return None  # two grids, or a grid nested in a cell
        by_span.setdefault((spec.rowspan, spec.colspan), []).append(ax)
    cells = [_Cell(tuple(a), rows, cols) for (rows, cols), a in by_span.items()]
    return grid, cells


def _has_sup_label(fig: Any, *which: str) -> bool:
    return any(getattr(fig, f"_sup{w}label", None) is not None for w in which)


class GridLayout(ConstrainedLayoutEngine):
    """Lay out a grid figure from its measured margins (module docstring); other figures by
    constrained layout.

    Parameters
    ----------
    edge_pad_in, gap_in : float
        Space at the figure's edges and between neighbouring cells, inches.
    """

    def __init__(self, *, edge_pad_in: float = EDGE_PAD_IN, gap_in: float = GAP_IN) -> None:
        super().__init__()
        self._edge_in = float(edge_pad_in)
        self._gap_in = float(gap_in)

    def settles_in_one_pass(self, fig: Any) -> bool:
        """True if :meth:`execute` gives its final layout the first time (a grid figure);
        constrained layout, used otherwise, settles on its second pass."""
        return _grid_cells(fig) is not None

    def execute(self, fig: Any) -> None:
        found = _grid_cells(fig)
        if found is None:
            super().execute(fig)
            return
        grid, cells = found
        renderer = fig._get_renderer()
        dpi = fig.dpi
        W, H = fig.bbox.width, fig.bbox.height
        nrows, ncols = grid.get_geometry()
        wr = np.asarray(grid.get_width_ratios() or [1.0] * ncols, dtype=float)
        hr = np.asarray(grid.get_height_ratios() or [1.0] * nrows, dtype=float)
        sup = fig._suptitle if fig._suptitle is not None and fig._suptitle.get_text() else None
        edge, gap = self._edge_in * dpi, self._gap_in * dpi
        top_extra = 0.0
        if sup is not None:
            top_extra = sup.get_window_extent(renderer).height + gap

        # 1. the provisional grid; 2. each cell's margins measured there, then once more where
        # they put the cells (a tick label may appear only at the new size): the widest of both
        gl, gr, gb, gt = (m * dpi for m in GUESS_IN)
        grid_px = _solve(
            W, H, wr, hr, np.full(ncols, gl), np.full(ncols, gr), np.full(nrows, gb),
            np.full(nrows, gt), edge, gap, top_extra,
        )  # fmt: skip
        margins = (np.zeros(ncols), np.zeros(ncols), np.zeros(nrows), np.zeros(nrows))
        for _ in range(MEASURES):
            _measure(cells, grid_px, W, H, renderer, margins)
            grid_px = _solve(W, H, wr, hr, *margins, edge, gap, top_extra)
        # 3. the final grid
        for cell in cells:
            _place(cell, grid_px, W, H)
        if sup is not None and getattr(sup, "_autopos", True):
            sup.set_y(1.0 - edge / H)
            sup.set_va("top")


def _measure(
    cells: Sequence[_Cell],
    grid: _Grid,
    W: float,
    H: float,
    renderer: Any,
    margins: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """Widen ``margins`` (left, right per column; bottom, top per row; px) to what the cells
    need with their axes placed as ``grid`` says."""
    left, right, bottom, top = margins
    for cell in cells:
        box = _place(cell, grid, W, H)
        tight = Bbox.union([_tight(ax, renderer) for ax in cell.axes])
        c0, c1 = cell.cols[0], cell.cols[-1]
        r0, r1 = cell.rows[0], cell.rows[-1]
        left[c0] = max(left[c0], box.x0 - tight.x0)
        right[c1] = max(right[c1], tight.x1 - box.x1)
        top[r0] = max(top[r0], tight.y1 - box.y1)
        bottom[r1] = max(bottom[r1], box.y0 - tight.y0)


def _tight(ax: Any, renderer: Any) -> Bbox:
    box = ax.get_tightbbox(renderer, for_layout_only=True)
    return box if box is not None else ax.get_window_extent(renderer)


@dataclass(frozen=True)
class _Grid:
    """Axes edges in figure pixels: column ``j`` spans ``x0[j]..x1[j]``, row ``i`` (from the
    top) ``y0[i]..y1[i]``."""

    x0: np.ndarray
    x1: np.ndarray
    y0: np.ndarray
    y1: np.ndarray


def _solve(
    W: float,
    H: float,
    wr: np.ndarray,
    hr: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    bottom: np.ndarray,
    top: np.ndarray,
    edge: float,
    gap: float,
    top_extra: float,
) -> _Grid:
    """Axes edges for these margins (px): cells in the ratios ``wr``, ``hr``, every column's
    margins and the gaps between neighbours taken out of the figure's width, likewise rows."""
    ncols, nrows = len(wr), len(hr)
    free_w = max(W - 2 * edge - (ncols - 1) * gap - left.sum() - right.sum(), 0.05 * W)
    free_h = max(H - 2 * edge - top_extra - (nrows - 1) * gap - top.sum() - bottom.sum(), 0.05 * H)
    w = free_w * wr / wr.sum()
    h = free_h * hr / hr.sum()
    x0, x1 = np.empty(ncols), np.empty(ncols)
    x = edge
    for j in range(ncols):
        x0[j] = x + left[j]
        x1[j] = x0[j] + w[j]
        x = x1[j] + right[j] + gap
    y0, y1 = np.empty(nrows), np.empty(nrows)
    y = H - edge - top_extra
    for i in range(nrows):
        y1[i] = y - top[i]
        y0[i] = y1[i] - h[i]
        y = y0[i] - bottom[i] - gap
    return _Grid(x0, x1, y0, y1)


def _place(cell: _Cell, grid: _Grid, W: float, H: float) -> Bbox:
    """Put the cell's axes where ``grid`` says; their box in figure pixels."""
    x0, x1 = grid.x0[cell.cols[0]], grid.x1[cell.cols[-1]]
    y0, y1 = grid.y0[cell.rows[-1]], grid.y1[cell.rows[0]]
    box = Bbox.from_extents(x0, y0, x1, y1)
    for ax in cell.axes:
        ax._set_position(Bbox.from_extents(x0 / W, y0 / H, x1 / W, y1 / H), which="both")
    return box


# -- the check -------------------------------------------------------------------------------


def _texts_of(ax: Any) -> Iterable[tuple[str, Any]]:
    """``(kind, text)`` of what an axes writes outside its data: titles, axis labels, tick
    labels, the offset text ("1e-3") and its legend's entries."""
    for t in (ax.title, getattr(ax, "_left_title", None), getattr(ax, "_right_title", None)):
        if t is not None:
            yield "title", t
    for name in ("xaxis", "yaxis", "zaxis"):
        axis = getattr(ax, name, None)
        if axis is None:
            continue
        yield "label", axis.label
        yield "offset", axis.get_offset_text()
        if getattr(ax, "name", "") == "3d":
            continue  # 3-D tick labels are placed by the projection, in the draw only
        # the ticks a draw shows (get_ticklabels also has those outside the view, not drawn)
        for tick in axis._update_ticks():
            for t in (tick.label1, tick.label2):
                yield "tick", t
    legend = ax.get_legend()
    if legend is not None:
        for t in legend.get_texts():
            yield "legend", t


def _shown(t: Any) -> bool:
    return bool(t.get_visible() and t.get_text() and t.get_text().strip())


def layout_problems(fig: Any, *, gap_px: float = 1.0) -> list[str]:
    """What is wrong with the layout of a figure that was just drawn, in words (empty if
    nothing): text reaching past the figure's edge; an axes' text closer than ``gap_px`` to the
    text or the plotting area of another axes, or to the suptitle; two axis labels of one axes
    that close (3-D axes put them near each other). Tick labels of 3-D axes are not checked."""
    renderer = fig._get_renderer()
    frame = fig.bbox
    axes = [ax for ax in fig.get_axes() if ax.get_visible()]
    owned: list[tuple[int, str, Any, Bbox]] = []
    for k, ax in enumerate(axes):
        for kind, t in _texts_of(ax):
            if _shown(t):
                owned.append((k, kind, t, t.get_window_extent(renderer)))
    sup = fig._suptitle
    if sup is not None and _shown(sup):
        owned.append((-1, "suptitle", sup, sup.get_window_extent(renderer)))
    problems: list[str] = []

    def name(k: int, kind: str, t: Any) -> str:
        where = "the figure" if k < 0 else f"axes {k}"
        return f"{kind} {t.get_text()!r} of {where}"

    for k, kind, t, box in owned:
        if not _inside(box, frame):
            problems.append(f"{name(k, kind, t)} reaches past the figure's edge")
    for a in range(len(owned)):
        ka, kinda, ta, ba = owned[a]
        for b in range(a + 1, len(owned)):
            kb, kindb, tb, bb = owned[b]
            same_axes = ka == kb
            if same_axes and not (kinda == kindb == "label"):
                continue
            if _overlap(ba, bb, gap_px):
                problems.append(f"{name(ka, kinda, ta)} overlaps {name(kb, kindb, tb)}")
    for k, kind, t, box in owned:
        for j, ax in enumerate(axes):
            if j != k and getattr(ax, "name", "") != "3d" and _overlap(box, ax.bbox, gap_px):
                problems.append(f"{name(k, kind, t)} overlaps the plotting area of axes {j}")
    return problems


def _inside(box: Bbox, frame: Bbox) -> bool:
    return box.x0 >= frame.x0 and box.y0 >= frame.y0 and box.x1 <= frame.x1 and box.y1 <= frame.y1


def _overlap(a: Bbox, b: Bbox, gap: float) -> bool:
    """The boxes overlap, or are closer than ``gap`` px on both axes."""
    return min(a.x1, b.x1) - max(a.x0, b.x0) > -gap and min(a.y1, b.y1) - max(a.y0, b.y0) > -gap
