"""Speed of the closed-loop simulator (not a test). Prints one JSON object.

Measures, with the trivial :class:`quadlab.sim.testing.HoverPD` controller so that the figures
are the simulator's (feedback → controller → actuation → RK4 at 1 ms, ZOH over 10 ms):

* ``single``: simulated seconds per wall-clock second for one vehicle;
* ``batch``: vehicle-steps (1 ms plant steps) per second for a batch of vehicles (default 1000),
  each with its own mass and inertia;
* ``python_loop_rk4_baseline``: the same RK4 stepped from Python (plant only, no controller),
  to show what compiling the substep loop buys;
* ``integrator_only``: the compiled RK4 period kernel alone on the same batch (mid-flight
  states), for reference: the rest of ``batch`` is the loop's per-period Python overhead.

Each figure is the best of ``--repeat`` runs after a warm-up (which also loads or compiles the
Numba kernels). Run from the repository root::

    .venv/bin/python benchmarks/bench_sim.py
"""

from __future__ import annotations

import os

# One BLAS thread: the simulator is single-threaded and the machine is shared.
os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402

from quadlab.constants import DEFAULT_DT, DEFAULT_SUBSTEP  # noqa: E402
from quadlab.model.dynamics import dynamics, param_rows  # noqa: E402
from quadlab.model.params import VehicleParams, stack_params  # noqa: E402
from quadlab.sim import robustness_reference, simulate  # noqa: E402
from quadlab.sim.integrate import advance_rows, substeps_per_period  # noqa: E402
from quadlab.sim.testing import HoverPD  # noqa: E402


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--single-seconds", type=float, default=20.0, help="simulated s, 1 vehicle")
    ap.add_argument("--batch", type=int, default=1000, help="vehicles in the batch run")
    ap.add_argument("--batch-seconds", type=float, default=2.0, help="simulated s, batch run")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    nominal = VehicleParams.ardrone2()
    ctrl = HoverPD(nominal)
    ref = robustness_reference()
    rng = np.random.default_rng(0)
    scales = rng.uniform(0.7, 1.3, size=(args.batch, 2))
    batch = stack_params([nominal.scaled(float(a), float(b)) for a, b in scales])
    n_sub = substeps_per_period(DEFAULT_DT, DEFAULT_SUBSTEP)

    simulate(ctrl, nominal, ref, 0.1)  # warm-up: Numba cache load / compile
    warm = simulate(ctrl, batch, ref, args.batch_seconds)

    t_single = _best(lambda: simulate(ctrl, nominal, ref, args.single_seconds), args.repeat)
    t_batch = _best(lambda: simulate(ctrl, batch, ref, args.batch_seconds), args.repeat)
    n_periods = round(args.batch_seconds / DEFAULT_DT)
    batch_steps = args.batch * n_periods * n_sub

    # States and inputs from mid-flight of the batch run: the trigonometry of the model costs
    # more at general angles than at exactly zero, so a kernel timing at rest flatters it.
    mid = warm.n_samples // 2
    x = np.ascontiguousarray(warm.states[:, mid])
    u = np.ascontiguousarray(warm.u_applied[:, mid])
    rows = param_rows(batch, args.batch)
    out = np.empty_like(x)
    code = np.zeros(args.batch, dtype=np.int64)

    def kernel_only():
        for _ in range(n_periods):
            advance_rows(x, u, *rows, DEFAULT_SUBSTEP, n_sub, 1e3, 1e3, 1e3, out, code)

    kernel_only()
    t_kernel = _best(kernel_only, args.repeat)

    def python_loop(xb, ub, params, n_periods):
        # Baseline: the same RK4 with the substep loop in Python over the NumPy face of the
        # model (one call of the compiled kernel per stage), input held per period.
        h = DEFAULT_SUBSTEP
        for _ in range(n_periods):
            for _ in range(n_sub):
                k1 = dynamics(xb, ub, params)
                k2 = dynamics(xb + 0.5 * h * k1, ub, params)
                k3 = dynamics(xb + 0.5 * h * k2, ub, params)
                k4 = dynamics(xb + h * k3, ub, params)
                xb = xb + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        return xb

    base_periods = 100
    t_base_1 = _best(lambda: python_loop(x[:1], u[:1], nominal, base_periods), args.repeat)
    t_base_n = _best(lambda: python_loop(x, u, batch, base_periods // 10), args.repeat)

    report = {
        "command": "python benchmarks/bench_sim.py " + " ".join(argv or sys.argv[1:]),
        "controller": ctrl.name,
        "dt_s": DEFAULT_DT,
        "substep_s": DEFAULT_SUBSTEP,
        "single": {
            "simulated_s": args.single_seconds,
            "wall_s": round(t_single, 4),
            "realtime_factor": round(args.single_seconds / t_single, 1),
            "period_us": round(t_single / round(args.single_seconds / DEFAULT_DT) * 1e6, 1),
        },
        "batch": {
            "vehicles": args.batch,
            "simulated_s": args.batch_seconds,
            "wall_s": round(t_batch, 4),
            "vehicle_steps_per_s": round(batch_steps / t_batch),
            "realtime_factor": round(args.batch_seconds / t_batch, 2),
        },
        "integrator_only": {
            "vehicles": args.batch,
            "vehicle_steps_per_s": round(batch_steps / t_kernel),
        },
        "python_loop_rk4_baseline": {
            "single_realtime_factor": round(base_periods * DEFAULT_DT / t_base_1, 1),
            "batch_vehicle_steps_per_s": round(args.batch * base_periods // 10 * n_sub / t_base_n),
        },
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "repeat": args.repeat,
        },
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
