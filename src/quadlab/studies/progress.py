"""Sweep progress: a Rich progress bar on stderr, or nothing.

The executor (:func:`quadlab.studies.executor.run_units`) reports unit completions to a
:class:`ProgressSink`; what it shows is the sink's business. :class:`RichProgress` draws a bar with
the count of finished units, the elapsed time and an estimate of the time left (Rich's estimate
from the completion rate), and prints one line per retried or failed unit above the bar.
:class:`NullProgress` is silent. Progress always goes to **stderr**, so ``--json`` output on
stdout stays clean.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

__all__ = ["ProgressSink", "NullProgress", "RichProgress", "make_progress"]


@runtime_checkable
class ProgressSink(Protocol):
    """Receives the life of a sweep, one call per event, all from the caller's thread."""

    def start(self, total: int) -> None:
        """The sweep begins with ``total`` units."""

    def advance(self, unit_id: str, ok: bool) -> None:
        """Unit ``unit_id`` is settled: succeeded (``ok``) or failed for good."""

    def retry(self, unit_id: str, reason: str) -> None:
        """Unit ``unit_id`` lost its worker and is being run again."""

    def stop(self) -> None:
        """The sweep ended (normally or not); release the display."""


class NullProgress:
    """A :class:`ProgressSink` that shows nothing."""

    def start(self, total: int) -> None:
        pass

    def advance(self, unit_id: str, ok: bool) -> None:
        pass

    def retry(self, unit_id: str, reason: str) -> None:
        pass

    def stop(self) -> None:
        pass


class RichProgress:
    """A Rich progress bar: units done / total, failures, elapsed time and time left.

    Parameters
    ----------
    description : str
        Label at the left of the bar, e.g. the study name.
    console : rich.console.Console, optional
        Where to draw. Default: a console on ``sys.stderr``. Tests pass a console writing to a
        string buffer.
    """

    def __init__(self, description: str = "sweep", *, console: Console | None = None) -> None:
        self._description = description
        self._console = console if console is not None else Console(stderr=True)
        self._bar: Progress | None = None
        self._task: TaskID | None = None
        self._failed = 0

    def start(self, total: int) -> None:
        """Create and show the bar for ``total`` units."""
        self._failed = 0
        self._bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("units, {task.fields[failed]} failed"),
            TextColumn("• elapsed"),
            TimeElapsedColumn(),
            TextColumn("• left"),
            TimeRemainingColumn(),
            console=self._console,
        )
        self._task = self._bar.add_task(self._description, total=total, failed=0)
        self._bar.start()

    def advance(self, unit_id: str, ok: bool) -> None:
        """Count one settled unit; print a line if it failed."""
        bar, task = self._require_started()
        if not ok:
            self._failed += 1
            bar.console.print(f"[red]unit {escape(unit_id)} failed[/red]")
        bar.update(task, advance=1, failed=self._failed)

    def retry(self, unit_id: str, reason: str) -> None:
        """Print a line saying the unit is being run again, and why."""
        bar, _ = self._require_started()
        bar.console.print(f"[yellow]retrying unit {escape(unit_id)}[/yellow]: {escape(reason)}")

    def stop(self) -> None:
        """Draw the final state and release the terminal. Safe to call twice."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
            self._task = None

    def _require_started(self) -> tuple[Progress, TaskID]:
        if self._bar is None or self._task is None:
            raise RuntimeError("RichProgress.start(total) must be called before reporting units")
        return self._bar, self._task


def make_progress(enabled: bool, description: str = "sweep") -> ProgressSink:
    """A :class:`RichProgress` on stderr if ``enabled``, else a :class:`NullProgress`."""
    return RichProgress(description) if enabled else NullProgress()
