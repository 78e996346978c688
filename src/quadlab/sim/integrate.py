"""Fixed-step RK4 of the continuous plant with the input held over each control period.

The plant is ``ẋ = f(x) + g(x) u`` of eqs. (3.11)–(3.13), evaluated by the one compiled kernel
:func:`quadlab.model.dynamics.dynamics_rows`. A control period ``dt`` (Chapter 7: 0.01 s) is
split into ``n = dt / h`` RK4 substeps of ``h`` (default 1 ms); the applied input is constant
over the whole period (zero-order hold), so the plant sees a piecewise-constant input exactly
as a sampled-data controller delivers it.

Every row of a batch is one vehicle with its own parameters; rows never interact, so a batch of
N gives the same numbers as N runs of one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from quadlab._numba_cache import refresh_stale_cache
from quadlab.constants import DEFAULT_DT, DEFAULT_SUBSTEP
from quadlab.model.dynamics import dynamics_row, dynamics_rows, param_rows
from quadlab.model.params import VehicleBatch, VehicleParams

__all__ = [
    "DivergenceBounds",
    "DIVERGENCE_CAUSES",
    "substeps_per_period",
    "rk4_zoh_rows",
    "rk4_zoh_rows_scratch",
    "rk4_step_row",
    "rk4_zoh_lanes",
    "LANES",
    "divergence_rows",
    "advance_rows",
    "integrate_zoh",
    "kernels_match_model",
]

#: Meaning of the per-vehicle divergence codes (index = code). Code 5 is assigned by the
#: closed loop (:func:`quadlab.sim.simulate.simulate`), not by :func:`divergence_rows`.
DIVERGENCE_CAUSES = (
    "",
    "state-nonfinite",
    "position-bound",
    "velocity-bound",
    "rate-bound",
    "command-nonfinite",
)


@dataclass(frozen=True)
class DivergenceBounds:
    """Limits beyond which a vehicle is declared diverged and frozen.

    A vehicle whose state leaves these bounds (or becomes non-finite) is not a flight any more:
    the simulator stops integrating it, holds its last accepted state and flags it.

    Attributes
    ----------
    position_m : float
        Largest allowed ``|x|``, ``|y|`` or ``|z|``, m. Default 1e3.
    velocity_m_s : float
        Largest allowed ``|ẋ|``, ``|ẏ|`` or ``|ż|``, m/s. Default 1e3.
    rate_rad_s : float
        Largest allowed ``|p|``, ``|q|`` or ``|r|``, rad/s. Default 1e3.

    Each must be > 0; ``inf`` disables that bound (non-finite states are always caught).
    """

    position_m: float = 1e3
    velocity_m_s: float = 1e3
    rate_rad_s: float = 1e3

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            v = float(value)
            if not v > 0.0:  # also rejects NaN; inf is allowed and disables the bound
                raise ValueError(f"DivergenceBounds.{name} must be > 0, got {value!r}")
            object.__setattr__(self, name, v)

    def to_dict(self) -> dict:
        return asdict(self)


def substeps_per_period(dt: float, substep: float) -> int:
    """Number of RK4 substeps in one control period, ``dt / substep`` as an exact integer.

    Raises
    ------
    ValueError
        If either is not finite and > 0, or ``dt`` is not an integer multiple of ``substep``
        (to a relative 1e-9, which absorbs the rounding of decimal periods such as 0.01/0.001).
    """
    for name, v in (("dt", dt), ("substep", substep)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
            raise ValueError(f"{name} must be a number of seconds, got {v!r}")
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} must be a finite number of seconds > 0, got {v!r}")
    dt, substep = float(dt), float(substep)
    n = round(dt / substep)
    if n < 1 or abs(n * substep - dt) > 1e-9 * dt:
        raise ValueError(
            f"control period dt={dt} s must be an integer multiple of the RK4 substep "
            f"substep={substep} s (dt/substep = {dt / substep:.6g})"
        )
    return n


@njit(cache=True)
def rk4_zoh_rows(x, u, m, Ix, Iy, Iz, g, h, n_sub, out):  # pragma: no cover - compiled
    """``n_sub`` classical RK4 steps of size ``h`` of eqs. (3.11)–(3.13) with ``u`` held.

    x (N, 12) start state (read only), u (N, 4) held input ``[T, τφ, τθ, τψ]`` (N, N·m),
    per-row parameters m, Ix, Iy, Iz, g (N,) (kg, kg·m², m/s²), h in s; ``out`` (N, 12)
    receives the state after ``n_sub·h`` seconds. The derivative is
    :func:`~quadlab.model.dynamics.dynamics_rows`, the project's single model.
    """
    k1 = np.empty_like(x)
    k2 = np.empty_like(x)
    k3 = np.empty_like(x)
    k4 = np.empty_like(x)
    xs = np.empty_like(x)
    rk4_zoh_rows_scratch(x, u, m, Ix, Iy, Iz, g, h, n_sub, out, k1, k2, k3, k4, xs)


@njit(cache=True, inline="always", error_model="numpy")
def rk4_step_row(
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, T, t1, t2, t3, m, Ix, Iy, Iz, g, h
):  # fmt: skip  # pragma: no cover - compiled
    """One classical RK4 step of size ``h`` for one vehicle, as scalars (a 12-tuple back).

    ``k1 = f(x)``, ``k2 = f(x + h/2·k1)``, ``k3 = f(x + h/2·k2)``, ``k4 = f(x + h·k3)``,
    ``x + h/6·(k1 + 2(k2 + k3) + k4)`` with :func:`~quadlab.model.dynamics.dynamics_row`; every
    path of the integrator takes this step, so they agree bit for bit.
    """
    half = 0.5 * h
    sixth = h / 6.0
    a = dynamics_row(x6, x7, x8, x3, x4, x5, x9, x10, x11, T, t1, t2, t3, m, Ix, Iy, Iz, g)
    b = dynamics_row(
        x6 + half * a[6], x7 + half * a[7], x8 + half * a[8], x3 + half * a[3],
        x4 + half * a[4], x5 + half * a[5], x9 + half * a[9], x10 + half * a[10],
        x11 + half * a[11], T, t1, t2, t3, m, Ix, Iy, Iz, g,
    )  # fmt: skip
    c = dynamics_row(
        x6 + half * b[6], x7 + half * b[7], x8 + half * b[8], x3 + half * b[3],
        x4 + half * b[4], x5 + half * b[5], x9 + half * b[9], x10 + half * b[10],
        x11 + half * b[11], T, t1, t2, t3, m, Ix, Iy, Iz, g,
    )  # fmt: skip
    d = dynamics_row(
        x6 + h * c[6], x7 + h * c[7], x8 + h * c[8], x3 + h * c[3], x4 + h * c[4],
        x5 + h * c[5], x9 + h * c[9], x10 + h * c[10], x11 + h * c[11],
        T, t1, t2, t3, m, Ix, Iy, Iz, g,
    )  # fmt: skip
    return (
        x0 + sixth * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
        x1 + sixth * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
        x2 + sixth * (a[2] + 2.0 * (b[2] + c[2]) + d[2]),
        x3 + sixth * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
        x4 + sixth * (a[4] + 2.0 * (b[4] + c[4]) + d[4]),
        x5 + sixth * (a[5] + 2.0 * (b[5] + c[5]) + d[5]),
        x6 + sixth * (a[6] + 2.0 * (b[6] + c[6]) + d[6]),
        x7 + sixth * (a[7] + 2.0 * (b[7] + c[7]) + d[7]),
        x8 + sixth * (a[8] + 2.0 * (b[8] + c[8]) + d[8]),
        x9 + sixth * (a[9] + 2.0 * (b[9] + c[9]) + d[9]),
        x10 + sixth * (a[10] + 2.0 * (b[10] + c[10]) + d[10]),
        x11 + sixth * (a[11] + 2.0 * (b[11] + c[11]) + d[11]),
    )


@njit(cache=True, error_model="numpy")
def rk4_zoh_rows_scratch(
    x, u, m, Ix, Iy, Iz, g, h, n_sub, out, k1, k2, k3, k4, xs
):  # pragma: no cover - compiled
    """:func:`rk4_zoh_rows` without allocating (the work arrays ``k1…k4, xs`` of the earlier
    array-at-a-time form are no longer needed: :func:`rk4_step_row` keeps a step in registers;
    they stay in the signature for the compiled loops that pass them)."""
    for i in range(x.shape[0]):
        s = (
            x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5],
            x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10], x[i, 11],
        )  # fmt: skip
        T, t1, t2, t3 = u[i, 0], u[i, 1], u[i, 2], u[i, 3]
        for _ in range(n_sub):
            s = rk4_step_row(
                s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11],
                T, t1, t2, t3, m[i], Ix[i], Iy[i], Iz[i], g[i], h,
            )  # fmt: skip
        (out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5],
         out[i, 6], out[i, 7], out[i, 8], out[i, 9], out[i, 10], out[i, 11]) = s  # fmt: skip


#: Vehicles per SIMD block of :func:`rk4_zoh_lanes` (a compile-time constant: the block's
#: rows are at fixed offsets of one buffer, so LLVM vectorizes without aliasing checks).
LANES = 64
#: Rows of a lane block: the 12 states, the 4 held inputs, then ``m, Ix, Iy, Iz, g``.
LANE_U = 12
LANE_PAR = 16
LANE_ROWS = 21


@njit(cache=True, error_model="numpy")
def rk4_zoh_lanes(W, h, n_sub):  # pragma: no cover - compiled
    """:func:`rk4_zoh_rows` for a block of :data:`LANES` vehicles stored structure-of-arrays.

    ``W`` (≥ LANE_ROWS·LANES,) holds row ``j`` of the block at ``W[j·LANES : (j+1)·LANES]``:
    the states (rows 0–11, updated in place), the held input ``[T, τφ, τθ, τψ]`` (rows 12–15)
    and ``m, Ix, Iy, Iz, g`` (rows 16–20). The loop over the vehicles is innermost and
    branch-free, so it runs in SIMD lanes; each lane computes exactly :func:`rk4_step_row`.
    """
    L = LANES
    for _ in range(n_sub):
        for v in range(L):
            s = rk4_step_row(
                W[v], W[L + v], W[2 * L + v], W[3 * L + v], W[4 * L + v], W[5 * L + v],
                W[6 * L + v], W[7 * L + v], W[8 * L + v], W[9 * L + v], W[10 * L + v],
                W[11 * L + v], W[12 * L + v], W[13 * L + v], W[14 * L + v], W[15 * L + v],
                W[16 * L + v], W[17 * L + v], W[18 * L + v], W[19 * L + v], W[20 * L + v], h,
            )  # fmt: skip
            W[v] = s[0]
            W[L + v] = s[1]
            W[2 * L + v] = s[2]
            W[3 * L + v] = s[3]
            W[4 * L + v] = s[4]
            W[5 * L + v] = s[5]
            W[6 * L + v] = s[6]
            W[7 * L + v] = s[7]
            W[8 * L + v] = s[8]
            W[9 * L + v] = s[9]
            W[10 * L + v] = s[10]
            W[11 * L + v] = s[11]


@njit(cache=True)
def divergence_rows(x, position_m, velocity_m_s, rate_rad_s, code):  # pragma: no cover
    """Classify each row of ``x`` (N, 12): write a code of :data:`DIVERGENCE_CAUSES` to ``code``.

    0 fine; 1 a non-finite entry; 2 ``|x|,|y|,|z| > position_m``; 3 a velocity beyond
    ``velocity_m_s``; 4 a body rate beyond ``rate_rad_s``. Returns the number of non-zero codes.
    """
    bad = 0
    for i in range(x.shape[0]):
        c = 0
        for j in range(12):
            if not np.isfinite(x[i, j]):
                c = 1
        if c == 0:
            for j in range(0, 3):
                if abs(x[i, j]) > position_m:
                    c = 2
        if c == 0:
            for j in range(6, 9):
                if abs(x[i, j]) > velocity_m_s:
                    c = 3
        if c == 0:
            for j in range(9, 12):
                if abs(x[i, j]) > rate_rad_s:
                    c = 4
        code[i] = c
        if c != 0:
            bad += 1
    return bad


@njit(cache=True)
def advance_rows(
    x, u, m, Ix, Iy, Iz, g, h, n_sub, position_m, velocity_m_s, rate_rad_s, out, code
):  # pragma: no cover - compiled
    """One control period: :func:`rk4_zoh_rows` then :func:`divergence_rows` on the result.

    One compiled call per period keeps the Python overhead of the loop small. Returns the
    number of rows whose end state is non-finite or out of bounds.
    """
    rk4_zoh_rows(x, u, m, Ix, Iy, Iz, g, h, n_sub, out)
    return divergence_rows(out, position_m, velocity_m_s, rate_rad_s, code)


def kernels_match_model() -> bool:
    """Whether the compiled RK4 kernels compute RK4 of the current ``dynamics_rows``.

    One substep from a general state (every term of eqs. 3.11–3.13 non-zero) by
    :func:`rk4_zoh_rows` and by :func:`advance_rows` is compared with the same RK4 step built in
    NumPy from :func:`~quadlab.model.dynamics.dynamics_rows` itself.
    """
    x = np.array([[0.1, -0.2, 0.3, 0.2, -0.15, 0.4, 0.5, -0.3, 0.2, 1.0, -2.0, 3.0]])
    u = np.array([[5.0, 1e-2, -2e-2, 3e-3]])
    # Arbitrary values (m, Ix, Iy, Iz, g): only agreement between the two paths matters.
    par = tuple(np.array([v]) for v in (0.5, 2e-3, 3e-3, 5e-3, 7.5))
    h = 1e-3

    def f(z):
        out = np.empty_like(z)
        dynamics_rows(z, u, *par, out)
        return out

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    expect = x + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
    got = np.empty_like(x)
    rk4_zoh_rows(x, u, *par, h, 1, got)
    got_adv = np.empty_like(x)
    inf = math.inf
    advance_rows(x, u, *par, h, 1, inf, inf, inf, got_adv, np.zeros(1, dtype=np.int64))
    return bool(
        np.allclose(got, expect, rtol=1e-12, atol=1e-15)
        and np.allclose(got_adv, expect, rtol=1e-12, atol=1e-15)
    )


def integrate_zoh(
    x,
    u,
    params: VehicleParams | VehicleBatch,
    dt: float = DEFAULT_DT,
    substep: float = DEFAULT_SUBSTEP,
) -> np.ndarray:
    """State after one control period with the input held (ZOH), by RK4 substeps.

    Parameters
    ----------
    x : array_like, shape (12,) or (N, 12)
        State of eq. (3.9) at the start of the period (m, rad, m/s, rad/s).
    u : array_like, shape (4,) or (N, 4)
        Applied ``[T, τφ, τθ, τψ]`` (N, N·m), held for the whole period; broadcast against x.
    params : VehicleParams or VehicleBatch
        One vehicle for every row, or one per row.
    dt : float
        Period, s (default :data:`~quadlab.constants.DEFAULT_DT`).
    substep : float
        RK4 step, s (default :data:`~quadlab.constants.DEFAULT_SUBSTEP`); ``dt/substep`` must be
        an integer.

    Returns
    -------
    ndarray, shape (12,) or (N, 12)
        The state at the end of the period. Global error O(substep⁴).
    """
    n_sub = substeps_per_period(dt, substep)
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape[-1:] != (12,) or x.ndim > 2:
        raise ValueError(f"x must have shape (12,) or (N, 12), got {x.shape}")
    if u.shape[-1:] != (4,) or u.ndim > 2:
        raise ValueError(f"u must have shape (4,) or (N, 4), got {u.shape}")
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    xb = np.ascontiguousarray(np.broadcast_to(x, batch + (12,)).reshape(-1, 12))
    ub = np.ascontiguousarray(np.broadcast_to(u, batch + (4,)).reshape(-1, 4))
    out = np.empty_like(xb)
    rk4_zoh_rows(xb, ub, *param_rows(params, xb.shape[0]), float(substep), n_sub, out)
    return out.reshape(batch + (12,))


# Numba keys its on-disk cache on a function's own source file only, so an edit to
# dynamics_rows (another module) would leave these cached kernels running the old model (numba
# issue #1833): the fingerprint of this module and the model drops them then. (No check by
# running the kernels at import: it compiled the RK4 kernels in every fresh install even for a
# run that never calls them; kernels_match_model stays as the test's check.)
refresh_stale_cache(globals(), ["quadlab.model.dynamics"])
