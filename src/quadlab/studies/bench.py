"""Simulation speed of each architecture's closed loop (issue 3, item 8).

Two figures per architecture, the controller in the loop with the actuation chain:

* ``realtime_factor`` — simulated seconds per wall second for one vehicle;
* ``vehicle_steps_per_s`` — plant steps (1 ms RK4 substeps) per wall second for a batch.

Run ``quadlab bench`` (it sets ``OPENBLAS_NUM_THREADS=1``: BLAS threads stall on 2 cores).
Compilation is excluded by a warm-up run. This is a benchmark, never a unit test.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from quadlab.constants import ARCHITECTURES, DEFAULT_SUBSTEP
from quadlab.control.factory import make_controller
from quadlab.model.params import VehicleParams, as_batch
from quadlab.sim.references import step_reference
from quadlab.sim.simulate import simulate

__all__ = ["BenchResult", "bench_architecture"]


@dataclass(frozen=True)
class BenchResult:
    architecture: str
    single_sim_s: float
    single_wall_s: float
    batch_size: int
    batch_sim_s: float
    batch_wall_s: float

    @property
    def realtime_factor(self) -> float:
        return self.single_sim_s / self.single_wall_s

    @property
    def vehicle_steps_per_s(self) -> float:
        return self.batch_size * (self.batch_sim_s / DEFAULT_SUBSTEP) / self.batch_wall_s

    def to_dict(self) -> dict:
        return {
            "architecture": self.architecture,
            "single": {
                "sim_s": self.single_sim_s,
                "wall_s": self.single_wall_s,
                "realtime_factor": self.realtime_factor,
            },
            "batch": {
                "vehicles": self.batch_size,
                "sim_s": self.batch_sim_s,
                "wall_s": self.batch_wall_s,
                "vehicle_steps_per_s": self.vehicle_steps_per_s,
            },
        }


def _run(arch: str, params, n: int, t_final: float) -> float:
    ref = step_reference([1.0, -1.0, 1.0, 0.5])
    ctrl = make_controller(arch, VehicleParams.ardrone2())
    plant = params if n == 1 else as_batch(params, n)
    t0 = time.perf_counter()
    simulate(ctrl, plant, ref, t_final)
    return time.perf_counter() - t0


def bench_architecture(
    arch: str, single_s: float = 20.0, batch: int = 1000, batch_s: float = 2.0
) -> BenchResult:
    """Time one vehicle for ``single_s`` simulated seconds and ``batch`` vehicles for
    ``batch_s``; each the best of three runs (the least disturbed by other work)."""
    if arch not in ARCHITECTURES:
        raise ValueError(f"unknown architecture {arch!r}; allowed: {list(ARCHITECTURES)}")
    p = VehicleParams.ardrone2()
    _run(arch, p, 2, 0.1)  # compile and warm caches
    single = min(_run(arch, p, 1, single_s) for _ in range(3))
    wall_b = min(_run(arch, p, batch, batch_s) for _ in range(3))
    return BenchResult(arch, single_s, single, batch, batch_s, wall_b)
