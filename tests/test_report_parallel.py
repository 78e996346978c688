"""The report's figures rendered on forked processes are the bytes of the in-process rendering,
every child is reaped (after an error or an interrupt too), and the fast path of ``render_png``
(layout pass only, raw RGBA) gives the bytes of Matplotlib's own PNG path."""

from __future__ import annotations

import io
import math
import os

import numpy as np
import pytest
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg

from processes import pid_gone
from quadlab.report import (
    Details,
    FigureLabelError,
    Plot,
    Report,
    Section,
    figure_pool,
    new_figure,
    render_html,
    render_png,
    smallest_tick_label_pt,
)
from quadlab.report.figure import _palette_png
from quadlab.report.figure_pool import render_plots

pytestmark = pytest.mark.skipif(
    "fork" not in __import__("multiprocessing").get_all_start_methods(), reason="needs fork"
)


def _figure(seed: int, n_axes: int = 2, log: bool = False):
    rng = np.random.default_rng(seed)
    fig = new_figure(4.0, 1.5 + n_axes)
    axes = np.atleast_1d(fig.subplots(n_axes, 1, sharex=True))
    t = np.linspace(0.0, 10.0, 401)
    for i, ax in enumerate(axes):
        for k in range(3):
            y = np.cumsum(rng.standard_normal(t.size)) * 10.0 ** (i - k)
            ax.plot(t, np.abs(y) + 1e-3 if log else y, label=f"run {k}")
        ax.set_ylabel(f"signal {i} (m)")
        if log:
            ax.set_yscale("log")
        ax.legend(loc="upper left")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"figure {seed}")
    return fig


def _heatmap_figure(seed: int):
    """An image with a colorbar and a categorical axis, as the robustness figures have."""
    rng = np.random.default_rng(seed)
    fig = new_figure(5.0, 3.0)
    ax, ax2 = fig.subplots(1, 2)
    im = ax.imshow(rng.random((3, 6)), aspect="auto", cmap="viridis")
    ax.set_xlabel("inertia scale (-)")
    ax.set_ylabel("mass scale (-)")
    fig.colorbar(im, ax=ax, label="rise time (s)")
    ax2.bar(["lqr-single", "fl-static", "fl-cascade"], rng.random(3))
    ax2.set_xlabel("architecture")
    ax2.set_ylabel("cost (-)")
    return fig


def _figure_3d(seed: int):
    rng = np.random.default_rng(seed)
    fig = new_figure(4.0, 4.0)
    ax = fig.add_subplot(projection="3d")
    xyz = np.cumsum(rng.standard_normal((3, 300)), axis=1)
    ax.plot(*xyz)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    return fig


_MAKERS = {
    "lines": lambda s: _figure(s, 1, False),
    "log-3-axes": lambda s: _figure(s, 3, True),
    "heatmap-colorbar": _heatmap_figure,
    "3d": _figure_3d,
}


def _matplotlib_png(plot: Plot) -> bytes:
    """What ``render_png`` did before: a whole draw without rendering, Matplotlib's PNG, decoded
    and quantized (an independent path to the same pixels)."""
    fig = plot.figure
    previous = fig.canvas
    buf = io.BytesIO()
    try:
        canvas = FigureCanvasAgg(fig)
        fig.draw_without_rendering()
        canvas.print_figure(buf, format="png", dpi=plot.dpi, metadata={"Software": None})
    finally:
        fig.set_canvas(previous)
    return _palette_png(buf.getvalue())


@pytest.mark.parametrize("kind", sorted(_MAKERS))
@pytest.mark.parametrize("dpi", [72, 130])
def test_render_png_equals_matplotlib_png_path(kind, dpi):
    make = _MAKERS[kind]
    fast = render_png(Plot("f", make(1), "c", dpi=dpi))
    slow = _matplotlib_png(Plot("f", make(1), "c", dpi=dpi))
    assert fast[:8] == b"\x89PNG\r\n\x1a\n"
    assert fast == slow
    # A line figure rendered twice gives the same bytes (the layout has settled). A colorbar or
    # a 3-D axes changes on its first draw whichever path renders it (the old one too), which
    # is why the report renders every figure once, and the children render a fresh copy.
    if kind in ("lines", "log-3-axes"):
        fig = make(2)
        twice = [render_png(Plot("g", fig, "c", dpi=dpi)) for _ in range(2)]
        assert twice[0] == twice[1]


def test_render_png_leaves_matplotlib_s_own_tick_placement_behind():
    """render_png places each axis's ticks once per state while it draws (figure.py's
    _ticks_updated_once); afterwards the axes answer with Matplotlib's own method again, and a
    changed view gives the ticks of the new view."""
    fig = _MAKERS["lines"](1)
    render_png(Plot("f", fig, "c", dpi=72))
    for ax in fig.get_axes():
        for axis in (ax.xaxis, ax.yaxis):
            assert "_update_ticks" not in vars(axis)
    ax = fig.get_axes()[0]
    ax.set_xlim(0.0, 1000.0)
    locs = [t.get_loc() for t in ax.xaxis._update_ticks()]
    assert max(locs) > 100.0


@pytest.fixture
def child_pids(monkeypatch):
    """The pids of the children :func:`render_plots` forks."""
    pids: list[int] = []
    start = figure_pool._start

    def recording(*args):
        proc, conn = start(*args)
        pids.append(proc.pid)
        return proc, conn

    monkeypatch.setattr(figure_pool, "_start", recording)
    return pids


def _plots(n: int, dpi: int = 60) -> list[Plot]:
    makers = list(_MAKERS.values())
    return [Plot(f"p{i}", makers[i % len(makers)](i), "c", dpi=dpi) for i in range(n)]


def test_parallel_render_gives_the_in_process_bytes_and_tick_sizes(child_pids):
    plots, twins = _plots(5), _plots(5)
    serial = [(render_png(p), smallest_tick_label_pt(p.figure)) for p in twins]
    parallel = render_plots(plots, workers=2)
    assert [png for png, _ in parallel] == [png for png, _ in serial]
    assert [t for _, t in parallel] == [t for _, t in serial]
    assert all(t is not None and t > 0 for _, t in parallel)
    assert len({png for png, _ in parallel}) == 5  # five different figures, in their order
    assert len(child_pids) == 2 and all(map(pid_gone, child_pids))


def test_no_more_children_than_figures(child_pids):
    out = render_plots(_plots(2), workers=8)
    assert len(out) == 2 and len(child_pids) == 2 and all(map(pid_gone, child_pids))


def _report(seed0: int) -> Report:
    figs = [Plot(f"f{i}", _figure(seed0 + i, 2), f"caption {i}", dpi=70) for i in range(3)]
    return Report(
        "parallel",
        ["summary"],
        [
            Section("a", "A", ["text", figs[0]]),
            Section("b", "B", [Details("more", [figs[1], "folded"]), figs[2]]),
        ],
    )


def test_render_html_with_workers_is_the_same_document(child_pids):
    one = render_html(_report(10))
    two = render_html(_report(10), workers=2)
    assert two == one
    assert one.count("<img ") == 3 and 'data-tick-pt="' in one
    assert len(child_pids) == 2


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_workers_must_be_a_positive_int(workers):
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        render_html(_report(1), workers=workers)
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        render_plots(_plots(1), workers=workers)


def test_a_figure_without_units_raises_before_any_fork(child_pids):
    fig = new_figure()
    fig.subplots().plot([0, 1], [0, math.pi])  # no axis labels
    with pytest.raises(FigureLabelError, match="'bad'"):
        render_plots([Plot("ok", _figure(3), "c", dpi=60), Plot("bad", fig, "c")], workers=2)
    assert child_pids == []


class _ChildOnly(Artist):
    """Draws nothing in the test's process; in any other process raises, or ends it."""

    def __init__(self, parent_pid: int, how: str) -> None:
        super().__init__()
        self.parent_pid, self.how = parent_pid, how

    def draw(self, renderer) -> None:
        if os.getpid() == self.parent_pid:
            return
        if self.how == "exit":
            os._exit(3)
        raise RuntimeError("drawn in a child")


@pytest.mark.parametrize("how", ["raise", "exit"])
def test_a_figure_whose_child_fails_is_rendered_here(child_pids, how):
    plots, twins = _plots(3), _plots(3)
    for p in (plots[1], twins[1]):
        p.figure.add_artist(_ChildOnly(os.getpid(), how))
    match = "failed .RuntimeError: drawn in a child" if how == "raise" else "process ended"
    with pytest.warns(RuntimeWarning, match=match):
        out = render_plots(plots, workers=2)
    assert [png for png, _ in out] == [render_png(p) for p in twins]
    assert len(child_pids) == 2 and all(map(pid_gone, child_pids))


def test_children_are_reaped_on_keyboard_interrupt(child_pids, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(figure_pool, "wait", interrupted)
    with pytest.raises(KeyboardInterrupt):
        render_plots(_plots(4), workers=2)
    assert len(child_pids) == 2 and all(map(pid_gone, child_pids))


def test_a_stalled_pool_is_stopped_and_the_rest_rendered_here(child_pids, monkeypatch):
    monkeypatch.setattr(figure_pool, "wait", lambda conns, timeout: [])
    plots, twins = _plots(2), _plots(2)
    with pytest.warns(RuntimeWarning, match="no figure came back"):
        out = render_plots(plots, workers=2)
    assert [png for png, _ in out] == [render_png(p) for p in twins]
    assert len(child_pids) == 2 and all(map(pid_gone, child_pids))


def test_the_pool_preloads_every_module_the_study_units_import():
    """``WORKER_PRELOAD`` lists every quadlab module a study unit function imports when it
    runs (read from their source), and the fork server gets them with the units' own module."""
    import ast
    import importlib
    import inspect

    from quadlab.executor import preload_modules
    from quadlab.studies import study

    tree = ast.parse(inspect.getsource(study))
    imported = {
        node.module
        for fn in tree.body
        if isinstance(fn, ast.FunctionDef)
        and (fn.name.endswith("_unit") or fn.name == "controller_step_time_s")
        for node in ast.walk(fn)
        if isinstance(node, ast.ImportFrom) and node.module.startswith("quadlab.")
    }
    assert imported and imported <= set(study.WORKER_PRELOAD)
    for name in study.WORKER_PRELOAD:
        importlib.import_module(name)
    units = study.study_units(study.plan_study(quick=True))
    assert preload_modules(units) == sorted({"quadlab.studies.study", *study.WORKER_PRELOAD})
    # what `quadlab study` starts the server with before it imports the study
    from quadlab.studies.preload import STUDY_POOL_MODULES

    assert list(STUDY_POOL_MODULES) == preload_modules(units)
    # A function of the main script is never preloaded (the fork server cannot import it).
    from types import SimpleNamespace

    main_unit = SimpleNamespace(fn=SimpleNamespace(__module__="__main__"))
    assert preload_modules([main_unit]) == []


def test_the_pool_server_starts_early_only_for_a_local_pool(monkeypatch):
    """``start_pool_server`` starts the fork server for a local pool (and only then), with the
    units' modules to preload."""
    import multiprocessing.forkserver as fs

    from quadlab.executor import ExecutionConfig, start_pool_server
    from quadlab.studies import study

    if "forkserver" not in __import__("multiprocessing").get_all_start_methods():
        pytest.skip("needs forkserver")
    calls: list[list[str]] = []
    monkeypatch.setattr(
        fs, "ensure_running", lambda: calls.append(list(fs._forkserver._preload_modules))
    )
    units = study.study_units(study.plan_study(quick=True))
    start_pool_server(units, ExecutionConfig(workers=1))
    assert calls == []
    start_pool_server(units, ExecutionConfig(workers=2))
    assert len(calls) == 1 and set(study.WORKER_PRELOAD) <= set(calls[0])


def test_figures_added_while_the_report_is_built_come_back_as_in_process(child_pids):
    """Sections handed to the pool one by one, each built after the children started on the
    previous ones: every figure's bytes are the in-process ones, in the document's order."""
    from quadlab.report.figure_pool import FigurePool

    makers = list(_MAKERS.values())
    with FigurePool(2) as pool:
        sections = []
        for s in range(4):  # each section's figures are drawn up only now
            plots = [
                Plot(f"s{s}f{j}", makers[(s + j) % 4](10 * s + j), "c", dpi=60) for j in (0, 1)
            ]
            sections.append(Section(f"s{s}", f"S{s}", ["text", Details("more", plots)]))
            pool.add_section(sections[-1])
        page = render_html(Report("incremental", ["summary"], sections), pool=pool)
    twins = []
    for s in range(4):
        plots = [Plot(f"s{s}f{j}", makers[(s + j) % 4](10 * s + j), "c", dpi=60) for j in (0, 1)]
        twins.append(Section(f"s{s}", f"S{s}", ["text", Details("more", plots)]))
    assert page == render_html(Report("incremental", ["summary"], twins))
    assert page.count("<img ") == 8
    # Children forked as figures came, never more than two at a time, every one reaped.
    assert 2 <= len(child_pids) <= 8 and all(map(pid_gone, child_pids))


def test_a_pool_closed_by_an_error_while_building_leaves_no_child(child_pids):
    from quadlab.report.figure_pool import FigurePool

    with pytest.raises(ZeroDivisionError):
        with FigurePool(2) as pool:
            pool.add(_plots(3))
            raise ZeroDivisionError("while building")
    assert len(child_pids) == 2 and all(map(pid_gone, child_pids))
