"""Wall time of ``quadlab study`` and of its first run after install, for ``quadlab bench``.

Each figure is a whole command in a fresh interpreter, timed from outside (interpreter start,
imports, the sweep on the local pool, the report), as a user waits for it:

* ``quick_first_run_s`` — ``quadlab study --quick`` with an empty Numba cache
  (``NUMBA_CACHE_DIR`` set to a new directory): every kernel the quick study needs is compiled;
* ``quick_s`` — the same command again on that cache (the kernels are loaded), the best of
  ``repeat`` runs (every run in ``quick_runs_s``);
* ``first_run_compile_s`` — ``quick_first_run_s - quick_s``: what the first run after install
  costs extra;
* ``full_s`` — ``quadlab study`` on that cache, the best of ``repeat`` runs (``full_runs_s``)
  after one that compiles the kernels only the full study needs (the batch kernel in SIMD lanes
  of its benchmark units).

The best of several runs, as for every other figure of ``quadlab bench``: on a shared machine a
run is slowed by whatever else runs, never sped up (on this project's 2-core machine the same
quick study took 6.3-11.6 s within an hour). All runs use ``OPENBLAS_NUM_THREADS=1`` and write
into a temporary directory that is removed afterwards. Wall-clock figures: nothing is concluded
from them but whether they meet the targets of :data:`quadlab.bench.TARGETS`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

__all__ = ["STUDY_FIGURES", "StudyTimes", "measure_study", "run_command"]

#: The names of :meth:`StudyTimes.figures` (targets in :data:`quadlab.bench.TARGETS`).
STUDY_FIGURES = ("study_full_s", "study_quick_s", "first_run_compile_s")

#: Longest any one run may take, s (the full study takes well under a minute on 2 cores).
TIMEOUT_S = 1200.0
_CLI = ("-c", "import sys; from quadlab.cli import main; sys.argv[0] = 'quadlab'; main()")


@dataclass(frozen=True)
class StudyTimes:
    """Wall times of whole ``quadlab study`` commands, s (module docstring)."""

    full_runs_s: tuple[float, ...]
    quick_runs_s: tuple[float, ...]
    quick_first_run_s: float

    @property
    def full_s(self) -> float:
        return min(self.full_runs_s)

    @property
    def quick_s(self) -> float:
        return min(self.quick_runs_s)

    @property
    def first_run_compile_s(self) -> float:
        return self.quick_first_run_s - self.quick_s

    def figures(self) -> dict[str, float]:
        """The figures :data:`quadlab.bench.TARGETS` names."""
        return {
            "study_full_s": self.full_s,
            "study_quick_s": self.quick_s,
            "first_run_compile_s": self.first_run_compile_s,
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "full_s": self.full_s,
            "quick_s": self.quick_s,
            **asdict(self),
            "first_run_compile_s": self.first_run_compile_s,
        }


def run_command(args: Sequence[str], env: dict[str, str]) -> float:
    """Run ``quadlab ARGS`` in a new interpreter; its wall time, s. Raises ``RuntimeError`` with
    the end of its stderr if it fails or outlasts :data:`TIMEOUT_S`."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, *_CLI, *args],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            timeout=TIMEOUT_S,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"quadlab {' '.join(args)} took over {TIMEOUT_S:.0f} s") from exc
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-3:]
        raise RuntimeError(f"quadlab {' '.join(args)} failed ({proc.returncode}): {tail}")
    return wall


def measure_study(
    progress: Callable[[str], None] | None = None,
    run: Callable[[Sequence[str], dict[str, str]], float] = run_command,
    repeat: int = 2,
) -> StudyTimes:
    """The runs of the module docstring, in that order, on one new Numba cache: the first
    quick study, ``repeat`` quick ones, the full one that compiles, ``repeat`` full ones."""
    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, got {repeat}")
    say = progress or (lambda msg: None)
    with tempfile.TemporaryDirectory(prefix="quadlab-bench-") as tmp:
        root = Path(tmp)
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NUMBA_CACHE_DIR": str(root / "numba")}

        def study(name: str, *extra: str) -> float:
            return run(["study", *extra, "--out", str(root / name), "--json"], env)

        say("quadlab study --quick, empty kernel cache (first run after install)")
        first = study("quick-first", "--quick")
        quick = []
        for k in range(repeat):
            say(f"quadlab study --quick, cached kernels ({k + 1}/{repeat})")
            quick.append(study(f"quick-{k}", "--quick"))
        say("quadlab study, compiling the kernels only the full study needs")
        study("full-first")
        full = []
        for k in range(repeat):
            say(f"quadlab study, cached kernels ({k + 1}/{repeat})")
            full.append(study(f"full-{k}"))
    return StudyTimes(full_runs_s=tuple(full), quick_runs_s=tuple(quick), quick_first_run_s=first)
