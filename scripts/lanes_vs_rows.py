"""Small batches row by row against SIMD lanes: what ``LANES_MIN_BATCH`` trades.

For 8, 16 and 32 vehicles (fl-static, combined step, 5 s simulated) the best of five wall times
of ``simulate`` row by row and in lanes, and whether both give the same states; then the CPU s of
one full-study tuning unit (``CANDIDATES_PER_UNIT`` candidates a batch) with the threshold at 128
(row by row) and at the default. Wall-clock figures for docs/benchmarks.md, not a test;
compilation excluded by a warm-up::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/lanes_vs_rows.py
"""

from __future__ import annotations

import importlib
import time

import numpy as np

import quadlab.sim.loop as loop
from quadlab.control.factory import make_controller
from quadlab.model.params import VehicleParams, stack_params
from quadlab.sim.references import step_reference
from quadlab.studies.study import plan_study, study_units

simulate_module = importlib.import_module("quadlab.sim.simulate")  # the module, not the function


def _threshold(n: int) -> None:
    loop.LANES_MIN_BATCH = simulate_module.LANES_MIN_BATCH = n


def main() -> None:
    p = VehicleParams.ardrone2()
    ref = step_reference([1.0, -1.0, 1.0, 0.5])
    default = loop.LANES_MIN_BATCH
    for n in (8, 16, 32):
        batch = stack_params([p.scaled(1.0 + 0.01 * i, 1.0) for i in range(n)])
        ctrl = make_controller("fl-static", p)
        best, states = {}, {}
        for how, threshold in (("rows", 10**9), ("lanes", 1)):
            _threshold(threshold)
            simulate_module.simulate(ctrl, batch, ref, 0.5)  # compile outside the timing
            times = []
            for _ in range(5):
                t = time.perf_counter()
                out = simulate_module.simulate(ctrl, batch, ref, 5.0)
                times.append(time.perf_counter() - t)
            best[how], states[how] = min(times), out.states
        same = np.array_equal(states["rows"], states["lanes"])
        print(f"{n:3d} vehicles: rows {best['rows'] * 1e3:.1f} ms, lanes "
              f"{best['lanes'] * 1e3:.1f} ms, same states: {same}")  # fmt: skip
    units = {u.unit_id: u for u in study_units(plan_study(quick=False))}
    for threshold in (128, default):
        _threshold(threshold)
        units["tune-fl-static-x"].run()  # warm-up
        t = time.process_time()
        units["tune-lqr-cascade-height"].run()
        cpu = time.process_time() - t
        print(f"LANES_MIN_BATCH {threshold}: tune-lqr-cascade-height {cpu:.2f} CPU s")
    _threshold(default)


if __name__ == "__main__":
    main()
