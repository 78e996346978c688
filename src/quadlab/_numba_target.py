"""Numba's CPU target made ready on import, for a process that forks workers which load kernels.

Before Numba loads the first cached kernel of a process (or compiles one), it fills its CPU
target's tables of typing and lowering rules: about 0.4-0.5 s, once per process. A local pool's
fork server imports this module (:data:`quadlab.studies.preload.WORKER_PRELOAD`), so the workers
it forks start with the tables filled instead of each filling them on its first kernel; the
kernels themselves are still loaded by each worker from the cache when it first calls them.
Nothing is compiled here and no result depends on it.
"""

from __future__ import annotations

from numba.core.registry import cpu_target

__all__: list[str] = []

# What Numba's cache does before it loads a kernel (numba.core.caching.Cache.load_overload);
# a later call only adds rules registered since, which is cheap.
cpu_target.target_context.refresh()
