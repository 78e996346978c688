"""The back-ends that run a sweep's units: in this process, a local process pool, or Dask
(see :mod:`quadlab.executor`)."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys
import time
import traceback
import uuid
from collections import Counter, deque
from collections.abc import Iterable, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Literal

from quadlab.executor.results import RunResult, UnitFailure
from quadlab.executor.units import WorkUnit
from quadlab.progress import NullProgress, ProgressSink

__all__ = [
    "ExecutionConfig",
    "default_workers",
    "preload_modules",
    "run_units",
    "start_pool_server",
    "start_pool_server_for",
]

#: Which executor runs a sweep (:attr:`ExecutionConfig.mode`).
ExecutorMode = Literal[
    "in-process",
    "process-pool",
    "dask",
]


def default_workers() -> int:
    """Cores this process may use (its CPU affinity where the OS reports it), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class ExecutionConfig:
    """Where and how a sweep runs; what the CLI's ``--workers``/``--scheduler``/``--retries`` set.

    Attributes
    ----------
    workers : int or None
        Local only. ``1`` runs every unit in this process, in order (no retries: a unit that kills
        its process kills the caller). ``N > 1`` uses a process pool of ``N`` workers (capped at the
        number of units). ``None``: :func:`default_workers`. Must be ``None`` with ``scheduler``,
        whose workers are chosen where they are started.
    scheduler : str or None
        Address of a Dask distributed scheduler, e.g. ``"tcp://10.0.0.5:8786"``; ``None`` runs
        locally.
    retries : int
        How many more times a unit whose worker died under it is run, ``>= 0``; once its worker
        has died ``1 + retries`` times it is reported as ``"worker-lost"``. On the local pool a
        death is blamed on a unit only when it ran alone (units that were running beside it are
        rerun alone first); on Dask, see ``docs/sweeps-and-report.md``. Ordinary exceptions
        raised by a unit's function are never retried.
    timeout_s : float
        Dask only: seconds to wait to connect to the scheduler and for at least one worker.
    """

    workers: int | None = None
    scheduler: str | None = None
    retries: int = 2
    timeout_s: float = 30.0

    def __post_init__(self) -> None:
        if self.workers is not None:
            if isinstance(self.workers, bool) or not isinstance(self.workers, int):
                raise TypeError(f"workers must be an int or None, got {self.workers!r}")
            if self.workers < 1:
                raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.scheduler is not None:
            if not isinstance(self.scheduler, str) or "://" not in self.scheduler:
                raise ValueError(
                    f"scheduler must be a Dask address such as 'tcp://HOST:PORT', "
                    f"got {self.scheduler!r}"
                )
            if self.workers is not None:
                raise ValueError(
                    "workers applies to the local process pool only; with scheduler, the "
                    "cluster's workers are set where they are started (dask worker --nworkers)"
                )
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or self.retries < 0:
            raise ValueError(f"retries must be an int >= 0, got {self.retries!r}")
        if not (isinstance(self.timeout_s, int | float) and self.timeout_s > 0):
            raise ValueError(f"timeout_s must be a number > 0, got {self.timeout_s!r}")

    @property
    def mode(self) -> ExecutorMode:
        """Which executor runs the sweep."""
        if self.scheduler is not None:
            return "dask"
        return "in-process" if self.local_workers == 1 else "process-pool"

    @property
    def local_workers(self) -> int:
        """Local pool size (``workers``, or :func:`default_workers` if ``None``)."""
        return self.workers if self.workers is not None else default_workers()

    def describe(self, n_units: int | None = None) -> str:
        """A one-line description, e.g. ``'local process pool, 2 workers'``."""
        if self.mode == "dask":
            return f"dask cluster at {self.scheduler}"
        if self.mode == "in-process":
            return "in-process"
        n = self.local_workers if n_units is None else max(1, min(self.local_workers, n_units))
        return f"local process pool, {n} workers"


@dataclass(frozen=True)
class _Outcome:
    """What a worker sends back: the value, or the exception the function raised, as text."""

    unit_id: str
    ok: bool
    value: Any = None
    error_type: str = ""
    message: str = ""
    traceback: str = ""


def _execute(unit: WorkUnit) -> _Outcome:
    """Run one unit, catching ordinary exceptions (runs in the worker process).

    A caught exception is reported, not retried: the same inputs and seed would raise again.
    ``SystemExit`` counts as one: a unit that calls ``sys.exit()`` has failed, and must neither end
    an in-process study nor escape a pool's future.
    """
    try:
        value = unit.run()
    except (Exception, SystemExit) as exc:
        return _Outcome(
            unit.unit_id,
            ok=False,
            error_type=type(exc).__name__,
            message=str(exc),
            traceback=traceback.format_exc(),
        )
    return _Outcome(unit.unit_id, ok=True, value=value)


def _traceback_text(exc: BaseException) -> str:
    return "".join(traceback.format_exception(exc))


class _Ledger:
    """Attempts, values and failures of one running sweep, shared by every executor."""

    def __init__(self, units: Sequence[WorkUnit], retries: int, progress: ProgressSink) -> None:
        self.units = tuple(units)
        self.retries = retries
        self.progress = progress
        self.attempts = {u.unit_id: 0 for u in units}
        self.deaths = {u.unit_id: 0 for u in units}  # worker deaths blamed on the unit
        self.values: dict[str, Any] = {}
        self.failures: dict[str, UnitFailure] = {}

    def started(self, unit_id: str) -> int:
        self.attempts[unit_id] += 1
        hook = getattr(self.progress, "unit_started", None)  # optional (ProgressSink)
        if hook is not None:
            hook(unit_id)
        return self.attempts[unit_id]

    def finished(self, outcome: _Outcome) -> None:
        if outcome.ok:
            self.values[outcome.unit_id] = outcome.value
        else:
            self.failures[outcome.unit_id] = UnitFailure(
                outcome.unit_id,
                "exception",
                outcome.error_type,
                outcome.message,
                outcome.traceback,
                self.attempts[outcome.unit_id],
            )
        self.progress.advance(outcome.unit_id, outcome.ok)

    def errored(self, unit_id: str, exc: BaseException) -> None:
        """The unit's result could not be produced or delivered for a non-infrastructure reason."""
        self.finished(
            _Outcome(unit_id, False, None, type(exc).__name__, str(exc), _traceback_text(exc))
        )

    def lost(self, unit_id: str, exc: BaseException) -> bool:
        """The unit's worker died under it. True if it should run again, else record a failure."""
        self.deaths[unit_id] += 1
        reason = _reason(exc)
        if self.deaths[unit_id] <= self.retries:
            self.progress.retry(unit_id, f"worker lost ({reason})")
            return True
        self.failures[unit_id] = UnitFailure(
            unit_id,
            "worker-lost",
            type(exc).__name__,
            f"its worker died on {self.deaths[unit_id]} runs (1 + retries={self.retries}); "
            f"last: {reason}",
            "",
            self.attempts[unit_id],
        )
        self.progress.advance(unit_id, False)
        return False

    def suspect(self, unit_id: str, exc: BaseException, n_running: int) -> None:
        """The pool broke while this and other units ran: unknown culprit, nobody is charged."""
        self.progress.retry(
            unit_id,
            f"a worker died while {n_running} units ran ({_reason(exc)}); rerunning each alone",
        )

    def result(self, executor: str, elapsed_s: float) -> RunResult:
        ids = [u.unit_id for u in self.units]
        return RunResult(
            units=self.units,
            values={uid: self.values[uid] for uid in ids if uid in self.values},
            attempts=dict(self.attempts),
            failed=tuple(self.failures[uid] for uid in ids if uid in self.failures),
            executor=executor,
            elapsed_s=elapsed_s,
        )


def _reason(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _run_in_process(ledger: _Ledger) -> None:
    for unit in ledger.units:
        ledger.started(unit.unit_id)
        ledger.finished(_execute(unit))


def _mp_context(preload: Iterable[str] = ()) -> multiprocessing.context.BaseContext:
    # Not "fork": the caller may hold threads (Rich's refresh thread, a Dask client), and forking a
    # threaded process can deadlock. "forkserver" forks workers from a clean single-threaded server.
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" not in methods:
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # Import the units' modules once, in the server, so every forked worker starts with NumPy,
    # SciPy, python-control and quadlab loaded: otherwise each new pool pays ~2 s per worker
    # (a 13x slowdown measured on `quadlab tune`, which builds a pool per generation). It only
    # takes effect before the server first starts, which is the first pool of a process.
    modules = sorted({m for m in preload if m and m != "__main__"})
    if modules:
        ctx.set_forkserver_preload(modules)
    _ensure_server()
    return ctx


#: The environment of the fork server and so of every worker it forks, where the caller's own
#: environment does not set these: one BLAS thread per worker. The pool already runs a worker per
#: core; OpenBLAS's own threads on top of that spin for the cores the other workers use (a quick
#: study's units took 2-3x their CPU time, the sweep 3.0 s instead of 1.7 s, on 2 cores).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _ensure_server() -> None:
    """Start the fork server (a no-op once it runs) with :data:`WORKER_ENV` in its environment;
    this process's environment is left as it was."""
    from multiprocessing import forkserver

    added = {k: v for k, v in WORKER_ENV.items() if k not in os.environ}
    os.environ.update(added)
    try:
        forkserver.ensure_running()
    finally:
        for k in added:
            os.environ.pop(k, None)


def preload_modules(units: Iterable[WorkUnit]) -> list[str]:
    """The modules a local pool's fork server imports before it forks any worker.

    Each unit function's module, and the modules that module lists in its ``WORKER_PRELOAD``
    (a tuple of module names: those its unit functions import when they run, e.g.
    :data:`quadlab.studies.study.WORKER_PRELOAD`), sorted. ``__main__`` is left out (the fork
    server cannot import it).
    """
    names: set[str] = set()
    for u in units:
        module = u.fn.__module__
        names.add(module)
        names.update(getattr(sys.modules.get(module), "WORKER_PRELOAD", ()))
    return sorted(n for n in names if n and n != "__main__")


def start_pool_server(units: Iterable[WorkUnit], config: ExecutionConfig) -> None:
    """Start the local pool's fork server now, if ``config`` runs ``units`` on a local pool.

    The server is a new interpreter that imports :func:`preload_modules` before it forks any
    worker; :func:`run_units` would start it when its pool starts its first worker, and wait
    for those imports. Started early, it imports them while the caller does something else
    (``quadlab study`` imports its report modules meanwhile). Returns at once; a no-op for
    in-process and Dask runs, where ``forkserver`` does not exist, or once the server runs.
    """
    start_pool_server_for(preload_modules(units), config)


def start_pool_server_for(modules: Iterable[str], config: ExecutionConfig) -> None:
    """:func:`start_pool_server` with the modules to preload named, not read from units (a
    command can then start the server before it imports the units' modules itself)."""
    if config.mode != "process-pool":
        return
    _mp_context(modules)  # starts the fork server where there is one


_Casualties = list[tuple[WorkUnit, BaseException]]


def _drain(
    pool: cf.ProcessPoolExecutor,
    ledger: _Ledger,
    queue: deque[WorkUnit],
    suspects: deque[WorkUnit],
    workers: int,
) -> tuple[_Casualties, bool]:
    """Feed ``pool`` until the work runs out or the pool breaks.

    Suspects run one at a time with nothing else in flight; other units up to ``workers`` at a
    time, so every unit in flight is running. Returns the units that were in flight when the pool
    broke (with the exception), and whether it broke.
    """
    in_flight: dict[cf.Future[_Outcome], WorkUnit] = {}
    solo: cf.Future[_Outcome] | None = None  # a suspect's future: nothing else may run with it
    casualties: _Casualties = []
    broken = False
    while True:
        while not broken and solo is None:
            if suspects:
                source, limit = suspects, 1
            elif queue:
                source, limit = queue, workers
            else:
                break
            if len(in_flight) >= limit:
                break
            unit = source.popleft()
            try:
                future = pool.submit(_execute, unit)
            except BrokenProcessPool:
                source.appendleft(unit)  # never started: not charged
                broken = True
                break
            ledger.started(unit.unit_id)
            in_flight[future] = unit
            if source is suspects:
                solo = future
        if not in_flight:
            return casualties, broken
        done, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
        for future in done:
            if future is solo:
                solo = None
            unit = in_flight.pop(future)
            try:
                outcome = future.result()
            except BrokenProcessPool as exc:
                broken = True
                casualties.append((unit, exc))
            except Exception as exc:  # e.g. an unpicklable result
                ledger.errored(unit.unit_id, exc)
            else:
                ledger.finished(outcome)


def _run_pool(ledger: _Ledger, workers: int) -> None:
    """Run on a local process pool, rebuilding it whenever a worker process dies.

    A broken pool cannot say which process died. If one unit was running, it is blamed (charged a
    death, rerun while deaths <= retries). If several were, none is blamed: each becomes a suspect
    and is rerun alone, where a death is unambiguous. So a unit that always kills its worker is
    reported, and the units that happened to run beside it are not.
    """
    ctx = _mp_context(preload_modules(ledger.units))
    order = {u.unit_id: i for i, u in enumerate(ledger.units)}
    queue: deque[WorkUnit] = deque(ledger.units)
    suspects: deque[WorkUnit] = deque()
    idle_breaks = 0
    while queue or suspects:
        pool = cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(queue))), mp_context=ctx)
        try:
            casualties, broken = _drain(pool, ledger, queue, suspects, workers)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        if len(casualties) == 1:
            unit, exc = casualties[0]
            if ledger.lost(unit.unit_id, exc):
                suspects.appendleft(unit)
        else:
            for unit, exc in sorted(casualties, key=lambda c: order[c[0].unit_id]):
                ledger.suspect(unit.unit_id, exc, len(casualties))
                suspects.append(unit)
        idle_breaks = idle_breaks + 1 if broken and not casualties else 0
        if idle_breaks >= 3:
            raise RuntimeError(
                "the local process pool broke 3 times before running any unit; worker processes "
                "cannot start (see the errors above)"
            )


def _run_dask(ledger: _Ledger, config: ExecutionConfig) -> None:
    """Run on a Dask cluster; resubmit units whose worker died or whose future was lost."""
    # Imported here: dask is heavy, and local runs do not need it.
    from concurrent.futures import CancelledError

    from distributed import Client, KilledWorker, as_completed

    # KilledWorker: the scheduler gave up on the task after its workers died. CancelledError
    # (FutureCancelledError): the future was lost, e.g. the scheduler restarted. OSError covers
    # CommClosedError. Everything else is a genuine error of the unit and is not retried.
    lost_types = (KilledWorker, CancelledError, OSError, TimeoutError)
    address, timeout_s = str(config.scheduler), config.timeout_s
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(
            f"could not connect to the Dask scheduler at {address} within {timeout_s} s: {exc}"
        ) from exc
    token = uuid.uuid4().hex[:12]
    by_key: dict[Any, WorkUnit] = {}  # Dask future key (the str given here) -> unit

    def submit(unit: WorkUnit) -> Any:
        attempt = ledger.started(unit.unit_id)
        future = client.submit(
            _execute, unit, key=f"quadlab-{token}-{unit.unit_id}-{attempt}", pure=False
        )
        by_key[future.key] = unit
        return future

    try:
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except TimeoutError as exc:
            raise ConnectionError(
                f"the Dask scheduler at {address} has no workers after {timeout_s} s; start some "
                f"with `dask worker {address}`"
            ) from exc
        pending = as_completed([submit(u) for u in ledger.units], loop=client.loop)
        for future in pending:
            unit = by_key.pop(future.key)
            try:
                outcome = future.result()
            except lost_types as exc:
                if ledger.lost(unit.unit_id, exc):
                    pending.add(submit(unit))
            except Exception as exc:
                ledger.errored(unit.unit_id, exc)
            else:
                ledger.finished(outcome)
    finally:
        client.close()


def _check_units(units: Iterable[WorkUnit]) -> tuple[WorkUnit, ...]:
    units = tuple(units)
    for u in units:
        if not isinstance(u, WorkUnit):
            raise TypeError(f"units must be WorkUnit instances, got {type(u).__name__}")
    counts = Counter(u.unit_id for u in units)
    duplicates = sorted(uid for uid, n in counts.items() if n > 1)
    if duplicates:
        raise ValueError(f"unit ids must be unique; repeated: {duplicates}")
    return units


def run_units(
    units: Iterable[WorkUnit],
    config: ExecutionConfig | None = None,
    *,
    progress: ProgressSink | None = None,
) -> RunResult:
    """Run every unit and collect the values, keyed by unit id in the order given.

    Parameters
    ----------
    units : iterable of WorkUnit
        The sweep; ids must be unique.
    config : ExecutionConfig, optional
        Executor and retries. Default ``ExecutionConfig()``: a local pool on all cores.
    progress : ProgressSink, optional
        Receives start/advance/retry/stop. Default: silent.

    Returns
    -------
    RunResult
        Never raises for a failing unit: check ``complete`` / ``failed``, or call
        :meth:`RunResult.require_complete`.

    Raises
    ------
    ConnectionError
        Dask only: the scheduler cannot be reached or has no workers within ``timeout_s``.
    """
    config = config if config is not None else ExecutionConfig()
    units = _check_units(units)
    progress = progress if progress is not None else NullProgress()
    ledger = _Ledger(units, config.retries, progress)
    t0 = time.perf_counter()
    progress.start(len(units))
    try:
        if config.mode == "dask":
            _run_dask(ledger, config)
        elif config.mode == "in-process":
            _run_in_process(ledger)
        else:
            _run_pool(ledger, config.local_workers)
    finally:
        progress.stop()
    return ledger.result(config.describe(len(units)), time.perf_counter() - t0)
