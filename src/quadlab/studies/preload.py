"""The modules a local pool's workers need for the study, named without importing any of them.

``quadlab study`` starts the pool's fork server with :data:`STUDY_POOL_MODULES` before it
imports the study itself, so that the server's imports run beside its own
(:func:`quadlab.executor.start_pool_server_for`); :func:`import_worker_modules` imports them
here, when the study is about to start its sweep.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable

__all__ = ("SERVER_ONLY", "STUDY_POOL_MODULES", "WORKER_PRELOAD", "import_worker_modules")

#: The modules the unit functions of :mod:`quadlab.studies.study` import when they run, loaded
#: once by a local pool's fork server before it forks the workers
#: (:func:`quadlab.executor.preload_modules`).
WORKER_PRELOAD = (
    "control",  # python-control: quadlab imports it where a model is built, as every unit does
    *(
        f"quadlab.{m}"
        for m in "_numba_target analysis.bode analysis.opcount bench control.designs "
        "control.factory studies.robustness studies.step studies.track studies.tune".split()
    ),
)

#: Of those, the ones only the fork server imports: this process builds no model and loads no
#: kernel in the sweep (python-control with SciPy's signal takes 0.8 s to import; the server
#: prepares Numba's target for the workers it forks, :mod:`quadlab._numba_target`).
SERVER_ONLY = frozenset({"control", "quadlab._numba_target"})

#: What :func:`quadlab.executor.preload_modules` gives for the study's units: their module and
#: its :data:`WORKER_PRELOAD`, sorted.
STUDY_POOL_MODULES = tuple(sorted({"quadlab.studies.study", *WORKER_PRELOAD}))


def import_worker_modules(units: Iterable) -> None:
    """Import in this process what the pool's workers import for ``units``
    (:func:`quadlab.executor.preload_modules`), before the sweep starts.

    The units' results are unpickled with those modules' classes; imported by the pool's result
    thread during the sweep, they held up the handing out of the next units (``quadlab study
    --quick``'s ``sweep_s`` 2.13 → 1.76 s on average over twelve interleaved runs,
    docs/benchmarks.md).
    """
    from quadlab.executor import preload_modules

    for name in preload_modules(units):
        if name not in SERVER_ONLY:
            importlib.import_module(name)
