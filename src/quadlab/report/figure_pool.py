"""Render a report's figures on several cores: forked children, the same bytes as in-process.

Drawing and encoding the figures is most of a report's time (a full study's 65 figures take
about 21 CPU s, ``docs/benchmarks.md``), and one process uses one core. A :class:`FigurePool`
renders :class:`~quadlab.report.document.Plot` s with up to ``workers`` child processes forked
from this one, so the children inherit the drawn-up figures without pickling them. Figures can
be added while the report is still being built (:meth:`FigurePool.add_section`, what
``quadlab study`` does after each section): a child renders only figures that existed when it
was forked, so once a child has nothing left that it can see it is stopped, and a new one is
forked in its place when more figures come. The parent keeps up to :data:`DEPTH` figures queued
with each child (the dearest it can see first), so that a child has its next figure while the
parent is busy elsewhere (building a section, writing data; :meth:`FigurePool.poll` hands out
more in between); the child renders each with
:func:`~quadlab.report.figure.render_png` and sends back the PNG bytes and the smallest tick
label (which :func:`~quadlab.report.figure.smallest_tick_label_pt` reads from the drawn
figure). A figure's bytes do not depend on the process that drew it
(``tests/test_report_parallel.py`` compares them with the in-process rendering).
:func:`render_plots` is the one-shot form.

Bounds: at most ``workers`` children at a time, each a daemon that closes its copies of the
other children's pipes; whatever happens (an error, ``KeyboardInterrupt``), every child is
stopped and reaped when the pool is closed (it is a context manager) — first by its pipe (a
child waiting for work then exits), then ``SIGTERM``, then ``SIGKILL``. If no child reports for
:data:`STALL_S` seconds, the children are stopped and the rest is rendered here.

Forking a process that runs threads (a progress display) is safe here because the children only
draw: they get their own ``sys.stdout``/``sys.stderr`` objects (the parent's may be locked by
another thread at the fork, or hold buffered text that must not be written twice), ignore
``SIGINT`` (the parent stops them), and return their warnings to the parent, which shows them.
Where ``fork`` does not exist, with one worker, or for a figure whose child failed, the figure
is rendered in this process (so a figure that cannot be rendered raises its own error here).
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import signal
import sys
import warnings
from collections.abc import Iterable, Sequence
from multiprocessing.connection import Connection, wait
from typing import TYPE_CHECKING, Any

import numpy as np

from quadlab.report.document import Plot, iter_blocks
from quadlab.report.figure import check_figure_labels, render_png, smallest_tick_label_pt

if TYPE_CHECKING:  # pragma: no cover
    from multiprocessing.process import BaseProcess

    from quadlab.report.document import Section

__all__ = ["STALL_S", "FigurePool", "render_plots"]

#: Seconds without a figure from any busy child after which the children are stopped and the
#: remaining figures are rendered in this process (a figure takes well under 10 s even on a
#: heavily loaded machine).
STALL_S = 300.0

#: Figures handed to a child and not yet returned, at most. With one, a child that finished
#: waited for the parent; the full report's children then stood idle for most of the second
#: in which the parent wrote the data files.
DEPTH = 2

#: Seconds a child that was told to stop gets to exit before it is terminated, then killed.
_EXIT_S = 5.0

#: The streams a child replaced, kept referenced so that they are never finalized (and never
#: flush the parent's buffered text a second time) in the child.
_INHERITED: list[Any] = []

Rendered = tuple[bytes, float | None]


def _render_one(plot: Plot) -> Rendered:
    png = render_png(plot)
    return png, smallest_tick_label_pt(plot.figure)


def _child_main(conn: Connection, plots: Sequence[Plot], others: Sequence[Connection]) -> None:
    """A child's loop: receive a figure's index, send ``("ok", i, png, tick, warnings)`` or
    ``("error", i, text, warnings)``; ``None`` or a closed pipe ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for other in others:  # the other children's pipes: theirs to close, not this child's
        other.close()
    _INHERITED.extend((sys.stdout, sys.stderr))
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the child
    sys.stderr = os.fdopen(os.dup(2), "w", buffering=1)
    try:
        while True:
            try:
                index = conn.recv()
            except EOFError:
                return
            if index is None:
                return
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("default")
                try:
                    png, tick = _render_one(plots[index])
                except Exception as exc:
                    result: tuple = ("error", index, f"{type(exc).__name__}: {exc}")
                else:
                    result = ("ok", index, png, tick)
            shown = [(str(w.message), w.category, f"{w.filename}:{w.lineno}") for w in caught]
            try:
                conn.send((*result, shown))
            except (BrokenPipeError, EOFError, OSError):
                return
    finally:
        conn.close()


def _cost(plot: Plot) -> int:
    """A rough rendering cost: axes and plotted points."""
    axes = plot.figure.get_axes()
    return 200 * len(axes) + sum(int(np.size(ln.get_xdata())) for ax in axes for ln in ax.lines)


def _start(
    ctx: Any, k: int, plots: Sequence[Plot], others: Sequence[Connection]
) -> tuple[BaseProcess, Connection]:
    parent_end, child_end = ctx.Pipe(duplex=True)
    proc = ctx.Process(
        target=_child_main,
        args=(child_end, plots, others),
        name=f"quadlab-figures-{k}",
        daemon=True,
    )
    with warnings.catch_warnings():
        # Python >= 3.12 warns about forking a process with threads; see the module docstring.
        warnings.filterwarnings("ignore", message=r".*use of fork\(\) may lead to deadlocks")
        gc.freeze()  # the child's collector then never walks (and copies) the parent's objects
        try:
            proc.start()
        finally:
            gc.unfreeze()
    child_end.close()
    return proc, parent_end


def _reap(proc: BaseProcess, conn: Connection, *, patient: bool) -> None:
    """Close the pipe, then wait for, terminate or kill the child, and reap it."""
    conn.close()
    proc.join(_EXIT_S if patient else 0.5)
    if proc.is_alive():
        proc.terminate()
        proc.join(_EXIT_S)
    if proc.is_alive():
        proc.kill()
        proc.join()
    proc.close()


class _Child:
    """One forked child: it sees the figures ``[0, horizon)``; ``queue`` is what it was handed
    and has not returned, in the order it renders them."""

    def __init__(self, proc: BaseProcess, conn: Connection, horizon: int) -> None:
        self.proc, self.conn, self.horizon = proc, conn, horizon
        self.queue: list[int] = []


class FigurePool:
    """Figures rendered by forked children as they are added; :meth:`results` collects them.

    Parameters
    ----------
    workers : int
        Children at most, ``>= 1``; ``1`` renders every figure in this process, in the order
        added, when :meth:`results` is called.

    Use it as a context manager, so that its children are reaped whatever happens::

        with FigurePool(2) as pool:
            for section in sections:
                pool.add_section(section)
            rendered = pool.results(plots)

    Raises
    ------
    ValueError
        If ``workers`` is not an int >= 1.
    """

    def __init__(self, workers: int = 1) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.workers = workers
        self._parallel = workers > 1 and "fork" in multiprocessing.get_all_start_methods()
        self._ctx = multiprocessing.get_context("fork") if self._parallel else None
        self._plots: list[Plot] = []
        self._index: dict[int, int] = {}  # id(plot) -> its index
        self._cost: list[int] = []
        self._out: list[Rendered | None] = []
        self._pending: list[int] = []  # added, not handed to a child
        self._children: list[_Child] = []
        self._forked = 0

    # -- the parent's side -----------------------------------------------------------------

    def add(self, plots: Iterable[Plot]) -> None:
        """Queue ``plots`` (each once; a plot already added is skipped) and let idle children
        start on them. Raises :class:`~quadlab.report.figure.FigureLabelError` for a figure
        with an unlabelled axis, before anything is forked for it."""
        new = [p for p in plots if id(p) not in self._index]
        for p in new:
            check_figure_labels(p.figure, name=f"figure {p.figure_id!r}")
        for p in new:
            if id(p) in self._index:  # the same plot twice in one call
                continue
            self._index[id(p)] = len(self._plots)
            self._pending.append(len(self._plots))
            self._plots.append(p)
            self._cost.append(_cost(p) if self._parallel else 0)
            self._out.append(None)
        if self._parallel and self._pending:
            self._collect(timeout=0.0)
            self._dispatch()

    def add_section(self, section: Section) -> None:
        """:meth:`add` every plot of ``section`` (those inside a ``Details`` too)."""
        self.add(b for b in iter_blocks(section.blocks) if isinstance(b, Plot))

    def results(self, plots: Sequence[Plot]) -> list[Rendered]:
        """``(png, smallest tick label pt)`` of each of ``plots`` (added first if need be),
        in order, once every figure added has been rendered; the children are then stopped."""
        plots = list(plots)
        self.add(plots)
        if self._parallel:
            self._drain()
        self.close()
        for i, r in enumerate(self._out):
            if r is None:
                self._out[i] = _render_one(self._plots[i])
        return [self._out[self._index[id(p)]] for p in plots]  # type: ignore[misc]

    def poll(self) -> None:
        """Collect the figures the children have finished and hand them more, without waiting
        (for a caller that is busy with something else meanwhile)."""
        if self._parallel:
            self._collect(timeout=0.0)
            self._dispatch()

    def close(self, *, patient: bool = True) -> None:
        """Stop and reap every child (at once if ``patient`` is false)."""
        children, self._children = self._children, []
        for c in children:
            # what it was handed is rendered here, if it is ever asked for
            self._pending.extend(c.queue)
            _reap(c.proc, c.conn, patient=patient and not c.queue)

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(patient=exc_type is None)

    # -- internals --------------------------------------------------------------------------

    def _fork(self) -> _Child:
        others = [c.conn for c in self._children]
        proc, conn = _start(self._ctx, self._forked, self._plots, others)
        self._forked += 1
        child = _Child(proc, conn, len(self._plots))
        self._children.append(child)
        return child

    def _drop(self, child: _Child, *, patient: bool) -> None:
        self._children.remove(child)
        _reap(child.proc, child.conn, patient=patient)

    def _dispatch(self) -> None:
        """Give every idle child the dearest pending figure it can see; stop an idle child that
        can see none; fork children while there are fewer than ``workers`` and figures waiting;
        then fill the queues to :data:`DEPTH` with what is left (so that every core gets a
        figure before any child gets a second)."""
        for child in list(self._children):
            self._hand_out(child, 1)
        while len(self._children) < self.workers and self._pending:
            self._hand_out(self._fork(), 1)
        for child in list(self._children):
            self._hand_out(child, DEPTH)

    def _hand_out(self, child: _Child, depth: int) -> None:
        while len(child.queue) < depth:
            visible = [i for i in self._pending if i < child.horizon]
            if not visible and child.queue:
                return
            index = max(visible, key=lambda i: self._cost[i]) if visible else None
            try:
                child.conn.send(index)
            except OSError:  # the child is gone; that figure stays pending, its queue is
                self._drop(child, patient=False)  # rendered here (results)
                return
            if index is None:
                self._drop(child, patient=True)  # told to stop: it exits at once
                return
            self._pending.remove(index)
            child.queue.append(index)

    def _collect(self, timeout: float) -> bool:
        """Receive what the busy children have finished (waiting up to ``timeout`` s); False if
        some were busy and none reported in time."""
        busy = {c.conn: c for c in self._children if c.queue}
        if not busy:
            return True
        ready = wait(list(busy), timeout=timeout)
        for conn in ready:
            assert isinstance(conn, Connection)
            child = busy[conn]
            index = child.queue.pop(0)
            try:
                kind, i, *payload, shown = conn.recv()
            except (EOFError, OSError) as exc:
                queued = "".join(f", then {self._plots[j].figure_id!r}" for j in child.queue)
                warnings.warn(
                    f"a figure-rendering process ended while rendering figure "
                    f"{self._plots[index].figure_id!r}{queued} ({type(exc).__name__}); "
                    "rendering it in this process",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self._drop(child, patient=False)
                continue
            assert i == index, (i, index)  # a child renders its queue in order
            for message, category, where in shown:
                warnings.warn(
                    f"{message} (figure {self._plots[i].figure_id!r}, {where})", category, 3
                )
            if kind == "ok":
                self._out[i] = (payload[0], payload[1])
            else:
                warnings.warn(
                    f"rendering figure {self._plots[i].figure_id!r} in a child process failed "
                    f"({payload[0]}); rendering it in this process",
                    RuntimeWarning,
                    stacklevel=3,
                )
        return bool(ready) or timeout == 0.0

    def _drain(self) -> None:
        """Hand out and collect until every figure added is rendered or given up on."""
        self._dispatch()
        while any(c.queue for c in self._children):
            if not self._collect(timeout=STALL_S):
                warnings.warn(
                    f"no figure came back from the rendering processes in {STALL_S:g} s; "
                    "rendering the rest in this process",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self.close(patient=False)
                return
            self._dispatch()


def render_plots(plots: Sequence[Plot], workers: int = 1) -> list[Rendered]:
    """``(png, smallest tick label pt)`` of every plot, in order (a :class:`FigurePool` of
    ``workers`` that is given them all at once).

    Parameters
    ----------
    plots : sequence of Plot
        The figures to render (drawn up, not yet rendered).
    workers : int
        Processes to render with, ``>= 1``; ``1`` renders in this process. At most
        ``min(workers, len(plots))`` children are forked.

    Returns
    -------
    list of (bytes, float or None)
        What :func:`~quadlab.report.figure.render_png` and
        :func:`~quadlab.report.figure.smallest_tick_label_pt` give for each plot.

    Raises
    ------
    FigureLabelError
        If a figure has an axis without a labelled unit (checked before any child is forked).
    ValueError
        If ``workers`` is not an int >= 1.
    """
    with FigurePool(workers) as pool:
        return pool.results(plots)
