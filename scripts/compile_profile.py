"""CPU seconds Numba spends compiling each kernel while one ``quadlab`` command runs.

Runs ``quadlab ARGS`` in this process with a listener on Numba's compile events and prints, on
stderr, the command's CPU s, the sum of the compilations and the dearest kernels: exclusive
CPU s (nested compilations subtracted), inclusive CPU s and how many times each was compiled.
Start it with an empty cache to see a first run after install, and ``--workers 1`` for a
study, so that everything compiles in this process::

    NUMBA_CACHE_DIR=$(mktemp -d) OPENBLAS_NUM_THREADS=1 .venv/bin/python \\
        scripts/compile_profile.py study --quick --workers 1 --out /tmp/q --json > /dev/null

``--unit ID [ID …]`` runs those units of the quick study's plan in this process instead of a
command (``--unit track-lqr-single``: the tracking unit a pool worker starts with).

CPU seconds of one process: they vary with the machine's load, less than wall time does.
"""

from __future__ import annotations

import sys
import time

from numba.core import event

TOP = 30


class _Compilations(event.Listener):
    """Inclusive and exclusive CPU s per kernel (module.qualname), and the count."""

    def __init__(self) -> None:
        self.open: list[list] = []  # [name, start, CPU s of nested compilations]
        self.inclusive: dict[str, float] = {}
        self.exclusive: dict[str, float] = {}
        self.count: dict[str, int] = {}

    def on_start(self, ev: event.Event) -> None:
        fn = ev.data["dispatcher"].py_func
        self.open.append([f"{fn.__module__}.{fn.__qualname__}", time.process_time(), 0.0])

    def on_end(self, ev: event.Event) -> None:
        name, start, nested = self.open.pop()
        took = time.process_time() - start
        self.inclusive[name] = self.inclusive.get(name, 0.0) + took
        self.exclusive[name] = self.exclusive.get(name, 0.0) + took - nested
        self.count[name] = self.count.get(name, 0) + 1
        if self.open:
            self.open[-1][2] += took


def main() -> None:
    seen = _Compilations()
    event.register("numba:compile", seen)
    t0 = time.process_time()
    if sys.argv[1:2] == ["--unit"]:
        from quadlab.studies.study import plan_study, study_units

        units = {u.unit_id: u for u in study_units(plan_study(quick=True))}
        for unit_id in sys.argv[2:]:
            units[unit_id].run()
    else:
        sys.argv = ["quadlab", *sys.argv[1:]]
        # The app, not quadlab.cli.main: main ends the process (quadlab._exit.exit_now) before
        # the figures below are printed.
        from quadlab.cli import app

        try:
            app()
        except SystemExit:
            pass
    err = sys.stderr
    print(f"command: {time.process_time() - t0:.1f} CPU s", file=err)
    print(f"compilation: {sum(seen.exclusive.values()):.1f} CPU s", file=err)
    print("exclusive  inclusive  times  kernel", file=err)
    for name in sorted(seen.exclusive, key=lambda k: -seen.exclusive[k])[:TOP]:
        e, i, c = seen.exclusive[name], seen.inclusive[name], seen.count[name]
        print(f"{e:9.2f}  {i:9.2f}  {c:5d}  {name}", file=err)


if __name__ == "__main__":
    main()
