"""The modules a local pool's workers need for the study, named without importing any of them.

``quadlab study`` starts the pool's fork server with :data:`STUDY_POOL_MODULES` before it
imports the study itself, so that the server's imports run beside its own
(:func:`quadlab.executor.start_pool_server_for`).
"""

from __future__ import annotations

__all__ = ("STUDY_POOL_MODULES", "WORKER_PRELOAD")

#: The modules the unit functions of :mod:`quadlab.studies.study` import when they run, loaded
#: once by a local pool's fork server before it forks the workers
#: (:func:`quadlab.executor.preload_modules`).
WORKER_PRELOAD = tuple(
    f"quadlab.{m}"
    for m in "analysis.bode analysis.opcount bench control.designs control.factory "
    "studies.robustness studies.step studies.track studies.tune".split()
)

#: What :func:`quadlab.executor.preload_modules` gives for the study's units: their module and
#: its :data:`WORKER_PRELOAD`, sorted.
STUDY_POOL_MODULES = tuple(sorted({"quadlab.studies.study", *WORKER_PRELOAD}))
