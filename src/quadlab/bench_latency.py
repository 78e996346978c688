"""The control-step latency of ``quadlab bench``: what the flight software pays each period.

:func:`best_latency` times ``EstimationPipeline.observe`` + ``controller.step`` for one vehicle
(:func:`_control_step_latency`, per period), ``repeat`` times, and keeps the run with the lowest
median (:class:`Latency`); :mod:`quadlab.bench` reports the worst architecture × filter.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from quadlab.constants import DEFAULT_DT
from quadlab.control.factory import make_controller
from quadlab.model.params import VehicleParams

__all__ = ["Latency", "best_latency"]


@dataclass(frozen=True)
class Latency:
    """Wall time of one control period (``observe`` + ``step``), µs: median and 99th percentile."""

    p50: float
    p99: float


def _control_step_latency(arch: str, attitude: str, periods: int) -> np.ndarray:
    """Per-period wall time (µs) of pipeline.observe + controller.step, one vehicle."""
    from quadlab.estimate import StateEstimate
    from quadlab.estimation.pipeline import EstimationPipeline, SensorSamples

    rng = np.random.default_rng(5)
    ctrl = make_controller(arch, VehicleParams.ardrone2())
    n = periods + 1
    gyr = 1e-3 * rng.standard_normal((n, 2, 1, 3))
    acc = np.array([0.0, 0.0, 9.80665]) + 1e-2 * rng.standard_normal((n, 2, 1, 3))
    mag = np.full((n, 2, 1, 3), np.nan)
    mag[:, 1] = np.array([20.0, 0.0, -40.0]) + rng.standard_normal((n, 1, 3))
    pos = 1e-4 * rng.standard_normal((n, 1, 3))
    att = 1e-3 * rng.standard_normal((n, 1, 3))
    samples = [
        SensorSamples(
            position=pos[k],
            gyr=gyr[k],
            acc=acc[k],
            mag=mag[k],
            attitude=att[k] if attitude == "nonlinear" else None,
        )  # fmt: skip
        for k in range(n)
    ]
    it = iter(samples)
    pipe = EstimationPipeline(
        lambda t, x, u, r: next(it), attitude, jerk=bool(ctrl.needs), acc_compensation=True
    )
    x0 = np.zeros((1, 12))
    ref = np.zeros((1, 4))
    pipe.reset(x0, None)
    ctrl.reset(StateEstimate(x0), ref)
    out = np.empty(periods)
    clock = time.perf_counter_ns
    for k in range(periods):
        t = (k + 1) * DEFAULT_DT
        t0 = clock()
        est = pipe.observe(t, x0, None, None)
        ctrl.step(t, est, ref)
        out[k] = (clock() - t0) * 1e-3
    return out


def best_latency(arch: str, attitude: str, periods: int, repeat: int) -> Latency:
    """:func:`_control_step_latency`'s median and 99th percentile, of the run (of ``repeat``, after
    a warm-up) with the lowest median: the best of several runs, as for the other figures."""
    _control_step_latency(arch, attitude, min(periods, 200))
    runs = [_control_step_latency(arch, attitude, periods) for _ in range(repeat)]
    us = min(runs, key=lambda r: float(np.percentile(r, 50)))
    return Latency(float(np.percentile(us, 50)), float(np.percentile(us, 99)))
