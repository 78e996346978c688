"""The report's one-pass grid layout: nothing clipped or overlapping on grids of any shape and
scale, the same layout however often it runs, constrained layout for what is not a grid, and a
check that finds clipped and overlapping text."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from quadlab.report import Plot, new_figure, render_png
from quadlab.report.layout import GridLayout, layout_problems


def _drawn(fig, dpi: float = 100.0):
    fig.dpi = dpi
    FigureCanvasAgg(fig).draw()
    return fig


def _grid_figure(nrows: int, ncols: int, scales, *, suptitle: bool, titles: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    fig = new_figure(3.0 * ncols, 2.2 * nrows + 0.4)
    axes = np.atleast_2d(fig.subplots(nrows, ncols, squeeze=False))
    t = np.linspace(0.0, 12.0, 200)
    for k, ax in enumerate(axes.flat):
        ax.plot(t, scales[k % len(scales)] * np.cumsum(rng.standard_normal(t.size)))
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"applied τ{k} (N·m)")
        if titles:
            ax.set_title(f"signal {k}: Mp 0.{k} %", fontsize=9)
    if suptitle:
        fig.suptitle("a figure-wide title over every axes", fontsize=11)
    return fig


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    nrows=st.integers(1, 4),
    ncols=st.integers(1, 3),
    scales=st.lists(st.sampled_from([1e-4, 3e-3, 0.07, 1.0, 45.0, 2e3, 6e5]), min_size=1),
    suptitle=st.booleans(),
    titles=st.booleans(),
)
def test_grid_figures_of_any_shape_and_scale_have_no_clipped_or_overlapping_text(
    nrows, ncols, scales, suptitle, titles
):
    fig = _grid_figure(nrows, ncols, scales, suptitle=suptitle, titles=titles)
    assert fig.get_layout_engine().settles_in_one_pass(fig)
    assert layout_problems(_drawn(fig, 150.0)) == []
    # every axes keeps a useful size: more than a third of its share of the figure
    w, h = fig.bbox.width / ncols, fig.bbox.height / nrows
    assert all(ax.bbox.width > w / 3 and ax.bbox.height > h / 3 for ax in fig.axes)


def test_the_layout_depends_only_on_the_figure_not_on_an_earlier_layout():
    fig = _grid_figure(3, 2, [0.07, 2e3], suptitle=True, titles=True)
    engine = fig.get_layout_engine()
    engine.execute(fig)
    first = [ax.get_position().bounds for ax in fig.axes]
    for ax in fig.axes:  # move everything; the next layout starts from the figure's content
        ax.set_position([0.4, 0.4, 0.1, 0.1])
    engine.execute(fig)
    engine.execute(fig)
    assert [ax.get_position().bounds for ax in fig.axes] == first
    # and a figure rendered twice gives the same bytes
    plot = Plot("p", fig, "c", dpi=90)
    assert render_png(plot) == render_png(plot)


def test_spanning_cells_and_width_ratios_are_laid_out_in_their_grid():
    fig = new_figure(8.0, 5.0)
    gs = fig.add_gridspec(2, 3, width_ratios=[1, 2, 1])
    wide = fig.add_subplot(gs[0, :])
    cells = [fig.add_subplot(gs[1, j]) for j in range(3)]
    for ax in (wide, *cells):
        ax.plot([0, 1], [0, 1000])
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    assert fig.get_layout_engine().settles_in_one_pass(fig)
    _drawn(fig)
    assert layout_problems(fig) == []
    b = [ax.get_position() for ax in cells]
    assert b[1].width / b[0].width == pytest.approx(2.0, rel=0.02)
    assert wide.get_position().x0 == pytest.approx(b[0].x0, abs=0.01)
    assert wide.get_position().x1 == pytest.approx(b[2].x1, abs=0.01)


def test_what_is_not_a_grid_is_left_to_constrained_layout():
    fig = new_figure(5.0, 3.0)
    ax = fig.subplots()
    im = ax.imshow(np.arange(12.0).reshape(3, 4))
    ax.set_xlabel("inertia scale (-)")
    ax.set_ylabel("mass scale (-)")
    fig.colorbar(im, ax=ax, label="settling time (s)")
    engine = fig.get_layout_engine()
    assert isinstance(engine, GridLayout) and not engine.settles_in_one_pass(fig)
    assert layout_problems(_drawn(fig)) == []


def test_the_check_finds_clipped_and_overlapping_text():
    fig = Figure(figsize=(4.0, 3.0))  # no layout engine: placed by hand, badly
    FigureCanvasAgg(fig)
    a = fig.add_axes((0.0, 0.15, 0.45, 0.8))
    b = fig.add_axes((0.47, 0.15, 0.45, 0.8))
    for ax in (a, b):
        ax.plot([0, 1], [0, 12345.0])
        ax.set_ylabel("position (m)")
    problems = layout_problems(_drawn(fig))
    assert any("'position (m)' of axes 0 reaches past the figure's edge" in p for p in problems)
    assert any("of axes 1 overlaps the plotting area of axes 0" in p for p in problems)
    fig.axes[1].set_position((0.75, 0.15, 0.2, 0.8))
    fig.axes[0].set_position((0.25, 0.15, 0.2, 0.8))
    assert layout_problems(_drawn(fig)) == []
