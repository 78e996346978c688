"""Work units and the executors that run a study's sweep: in-process, local process pool, Dask.

A study is split into independent :class:`WorkUnit` s. Each names a top-level function, its keyword
arguments and a seed derived from the study seed and the unit id (:func:`unit_seed`), so a unit
computes the same value whichever process, pool or cluster runs it. :func:`run_units` runs them

* in this process (``workers=1``; what tests and debuggers use),
* on a local :class:`concurrent.futures.ProcessPoolExecutor` (``workers=N``, default all cores), or
* on a Dask distributed cluster (``scheduler="tcp://HOST:PORT"``) through ``Client.submit`` and
  ``as_completed``,

and returns a :class:`RunResult` whose values are keyed by unit id, in the order the units were
given (never completion order). A unit whose worker process dies (``BrokenProcessPool`` for the
local pool, ``KilledWorker`` or a lost future for Dask) is run again, up to
``ExecutionConfig.retries`` more times; a unit whose function raises is reported as failed with its
traceback and is not retried (the same inputs and seed would raise again). ``RunResult.complete``
says whether every unit succeeded; :func:`write_results` writes ``results.json`` only if so, and
otherwise writes ``results.partial.json`` and raises :class:`SweepIncomplete`. Every file is written
atomically (:func:`quadlab.io_edge.write_atomic`). See ``docs/sweeps-and-report.md``.

Three modules: :mod:`.units` (work units and seeds), :mod:`.backends` (in-process, pool, Dask)
and :mod:`.results` (the run's outcome and ``results.json``); this package re-exports them.
"""

from __future__ import annotations

from quadlab.executor.backends import (
    ExecutionConfig,
    default_workers,
    preload_modules,
    run_units,
    start_pool_server,
    start_pool_server_for,
)
from quadlab.executor.results import (
    PARTIAL_RESULTS_NAME,
    RESULTS_FORMAT,
    RESULTS_NAME,
    RunResult,
    SweepIncomplete,
    UnitFailure,
    results_document,
    write_results,
)
from quadlab.executor.units import WorkUnit, make_units, unit_seed
from quadlab.io_edge import to_jsonable, write_atomic

__all__ = [
    "WorkUnit",
    "unit_seed",
    "make_units",
    "ExecutionConfig",
    "UnitFailure",
    "RunResult",
    "SweepIncomplete",
    "run_units",
    "default_workers",
    "preload_modules",
    "start_pool_server",
    "start_pool_server_for",
    "write_atomic",
    "to_jsonable",
    "results_document",
    "write_results",
    "RESULTS_FORMAT",
    "RESULTS_NAME",
    "PARTIAL_RESULTS_NAME",
]
