"""Per-vehicle cost of the compiled control laws, and the batch lanes' plant-steps/s.

For each architecture: ``control_rows_checked`` (the scalar path ``controller.step`` and the
single-vehicle loops call) over 1,000 vehicles near hover, ns per vehicle, best of 30 calls; then
``quadlab bench``'s batch figure (10,000 vehicles, 0.2 s, best of 3). Run it on two commits (a
``git worktree`` and ``PYTHONPATH``, each with its own ``NUMBA_CACHE_DIR``) alternately to compare
them; wall-clock figures for docs/benchmarks.md, not a test; compilation excluded by a warm-up::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/control_kernel_cost.py [--no-batch]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from quadlab.bench import _batch_steps, _grid
from quadlab.constants import ARCHITECTURES
from quadlab.control import kernels
from quadlab.control.factory import make_controller
from quadlab.estimate import StateEstimate
from quadlab.model.params import VehicleParams

N = 1000


def per_vehicle_ns(arch: str) -> float:
    rng = np.random.default_rng(0)
    ctrl = make_controller(arch, VehicleParams.ardrone2())
    x = np.zeros((N, 12))
    x[:, :3] = rng.normal(0.0, 0.1, (N, 3))
    x[:, 3:6] = rng.normal(0.0, 0.05, (N, 3))
    ref = np.zeros((N, 4))
    ref[:, 0] = 1.0
    ctrl.reset(StateEstimate(x), ref)
    st, sp = ctrl.state, ctrl.spec
    aux = np.zeros((N, 3))
    args = (
        sp.kind, sp.G, sp.FB, sp.ovr, sp.prm, st.zeta, st.held, st.y_prev, st.comp, st.started,
        x, aux, aux, True, True, ref, np.empty((N, 4)), np.empty(N, dtype=bool),
    )  # fmt: skip
    kernels.control_rows_checked(*args)  # compiles or loads
    best = np.inf
    for _ in range(30):
        t0 = time.perf_counter()
        kernels.control_rows_checked(*args)
        best = min(best, time.perf_counter() - t0)
    return best / N * 1e9


def main() -> None:
    plant = None if "--no-batch" in sys.argv else _grid(10_000)
    for arch in ARCHITECTURES:
        line = f"{arch:16s} control_rows_checked {per_vehicle_ns(arch):6.0f} ns/vehicle"
        if plant is not None:
            _batch_steps(arch, plant, 0.05, 1)
            steps = max(_batch_steps(arch, plant, 0.2, 1) for _ in range(3))
            line += f"   lanes {steps / 1e6:5.1f} M plant-steps/s"
        print(line, flush=True)


if __name__ == "__main__":
    main()
