"""The higher-order effects in the integration: motor lag in RK4, link delay (issue 12).

The physics is in :mod:`quadlab.model.effects` (module docstring); these kernels are what the
closed loops (:mod:`quadlab.sim.loop`, :mod:`quadlab.sim.loop_estimated` and the per-period
loop of :func:`quadlab.sim.simulate.simulate`) call in place of
:func:`~quadlab.sim.integrate.rk4_zoh_rows_scratch` and before the actuation chain.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadlab._numba_cache import refresh_stale_cache
from quadlab.model.effects import EffectRows, dynamics_fx_rows
from quadlab.sim.integrate import divergence_rows, rk4_zoh_rows_scratch

__all__ = [
    "rk4_fx_rows_scratch",
    "rk4_fx_rows",
    "advance_fx_rows",
    "delay_row",
    "fifo_for",
    "state_delay_rows",
]


@njit(cache=True)
def _any_nonzero(a):  # pragma: no cover - compiled
    for i in range(a.shape[0]):
        if a[i] != 0.0:
            return True
    return False


@njit(cache=True)
def rk4_fx_rows_scratch(
    x, u, w, m, Ix, Iy, Iz, g, kd, tau, h, n_sub, out, k1, k2, k3, k4, xs, us
):  # pragma: no cover - compiled
    """``n_sub`` RK4 substeps of ``h`` with the effects; ``w (N, 4)`` the motor output, in place.

    ``u (N, 4)`` is the applied command held over the substeps; ``w`` enters as the force and
    moments the rotors produce at the start and leaves as those at the end (the motor lag,
    exact per substep; rows with ``tau == 0`` have ``w = u``). ``us (N, 4)`` is work space.
    With no drag and no lag in any row this is :func:`rk4_zoh_rows_scratch` itself (and
    ``w ← u``), bit for bit.
    """
    n = x.shape[0]
    if not _any_nonzero(kd) and not _any_nonzero(tau):
        rk4_zoh_rows_scratch(x, u, m, Ix, Iy, Iz, g, h, n_sub, out, k1, k2, k3, k4, xs)
        for i in range(n):
            for j in range(4):
                w[i, j] = u[i, j]
        return
    e_half = np.empty(n)
    e_full = np.empty(n)
    for i in range(n):
        if tau[i] > 0.0:
            e_half[i] = math.exp(-0.5 * h / tau[i])
            e_full[i] = math.exp(-h / tau[i])
        else:
            e_half[i] = 0.0
            e_full[i] = 0.0
            for j in range(4):
                w[i, j] = u[i, j]
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(n):  # a loop, not ``out[:, :] = x``: that one compiles a shape check's error
        for j in range(12):  # message (about 3 CPU s on the first run)
            out[i, j] = x[i, j]
    for _ in range(n_sub):
        dynamics_fx_rows(out, w, m, Ix, Iy, Iz, g, kd, k1)
        for i in range(n):
            for j in range(12):
                xs[i, j] = out[i, j] + half * k1[i, j]
            for j in range(4):
                us[i, j] = u[i, j] + (w[i, j] - u[i, j]) * e_half[i]
        dynamics_fx_rows(xs, us, m, Ix, Iy, Iz, g, kd, k2)
        for i in range(n):
            for j in range(12):
                xs[i, j] = out[i, j] + half * k2[i, j]
        dynamics_fx_rows(xs, us, m, Ix, Iy, Iz, g, kd, k3)
        for i in range(n):
            for j in range(12):
                xs[i, j] = out[i, j] + h * k3[i, j]
            for j in range(4):
                w[i, j] = u[i, j] + (w[i, j] - u[i, j]) * e_full[i]
        dynamics_fx_rows(xs, w, m, Ix, Iy, Iz, g, kd, k4)
        for i in range(n):
            for j in range(12):
                out[i, j] += sixth * (k1[i, j] + 2.0 * (k2[i, j] + k3[i, j]) + k4[i, j])


@njit(cache=True)
def rk4_fx_rows(x, u, w, m, Ix, Iy, Iz, g, kd, tau, h, n_sub, out):  # pragma: no cover
    """:func:`rk4_fx_rows_scratch` allocating its own work arrays."""
    k1 = np.empty_like(x)
    k2 = np.empty_like(x)
    k3 = np.empty_like(x)
    k4 = np.empty_like(x)
    xs = np.empty_like(x)
    us = np.empty_like(u)
    rk4_fx_rows_scratch(x, u, w, m, Ix, Iy, Iz, g, kd, tau, h, n_sub, out, k1, k2, k3, k4, xs, us)


@njit(cache=True)
def delay_row(fifo, k, i, d, u_in, u_out):  # pragma: no cover - compiled
    """The link delay of vehicle ``i`` at sample ``k``: push ``u_in (4,)``, pop into ``u_out``.

    ``fifo (D + 1, N, 4)`` holds the last ``D + 1`` commands (filled with the hover command
    before the run); ``u_out`` is the command of sample ``k − d`` (``d <= D``).
    """
    size = fifo.shape[0]
    slot = k % size
    for j in range(4):
        fifo[slot, i, j] = u_in[j]
    src = (k - d) % size
    for j in range(4):
        u_out[j] = fifo[src, i, j]


def advance_fx_rows(x, u, w, rows, fx: EffectRows, h, n_sub, limits, out, code) -> int:
    """One control period with the effects then the divergence check (as
    :func:`~quadlab.sim.integrate.advance_rows`); returns the number of bad rows."""
    rk4_fx_rows(x, u, w, *rows, fx.drag, fx.tau, h, n_sub, out)
    return int(divergence_rows(out, *limits, code))


@njit(cache=True)
def state_delay_rows(fifo, k, x, d, out):  # pragma: no cover - compiled
    """The mocap link delay at sample ``k``: push the states ``x (N, 12)`` into ``fifo
    (D + 1, N, 12)`` and write to ``out`` each vehicle's state of sample ``k − d[i]``."""
    size = fifo.shape[0]
    slot = k % size
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            fifo[slot, i, j] = x[i, j]
    for i in range(x.shape[0]):
        src = (k - d[i]) % size
        for j in range(x.shape[1]):
            out[i, j] = fifo[src, i, j]


def fifo_for(fx: EffectRows, hold: np.ndarray) -> np.ndarray:
    """The command FIFO ``(max_delay + 1, N, 4)`` of :func:`delay_row`, every slot ``hold``
    (``(N, 4)``, the hover command the vehicles hold before t₀)."""
    return np.ascontiguousarray(np.broadcast_to(hold, (fx.max_delay + 1,) + hold.shape)).copy()


refresh_stale_cache(
    globals(), ["quadlab.model.effects", "quadlab.model.dynamics", "quadlab.sim.integrate"]
)
