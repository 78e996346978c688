"""The closed loop compiled: actuation and a whole run with true-state feedback in one call.

:func:`actuate_row` is the actuation chain of :func:`quadlab.model.actuation.actuate` (inverse
mixing (3.8), rotor thrust clipped to what PWM in ``[pwm_min, pwm_max]`` can produce, PWM by
(A.3), the applied force and moments by (3.8)) for one vehicle, with the same arithmetic in the
same order (the mixing products are summed as NumPy's ``einsum`` sums them), so both give the
same bits (``tests/test_sim_loop.py``).

:func:`run_true_state` is :func:`quadlab.sim.simulate.simulate` with
:class:`~quadlab.sim.feedback.TrueStateFeedback` for a controller with a compiled law
(:mod:`quadlab.control.kernels`): every control period of every vehicle — controller, actuation,
the ``n_sub`` RK4 substeps of :func:`~quadlab.sim.integrate.rk4_zoh_rows` and the divergence
check — runs in compiled code, vehicle by vehicle (vehicles never interact), with no Python per
period. The freezing of diverged vehicles is that of ``simulate`` (``docs/simulation.md``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from quadlab._numba_cache import refresh_stale_cache
from quadlab.control.kernels import control_row, control_row_lanes
from quadlab.sim.effects import delay_row, rk4_fx_rows_scratch
from quadlab.sim.integrate import (
    LANE_PAR,
    LANE_ROWS,
    LANE_U,
    LANES,
    divergence_rows,
    rk4_zoh_lanes,
)

__all__ = [
    "actuate_row",
    "actuate_rows",
    "actuate_lanes",
    "actuation_arrays",
    "run_true_state",
    "run_true_state_lanes",
    "LANES_MIN_BATCH",
    "COMMAND_NONFINITE",
]

#: Divergence code of a non-finite command (``DIVERGENCE_CAUSES[5]``).
COMMAND_NONFINITE = 5
#: Smallest batch that :func:`quadlab.sim.simulate.simulate` runs by
#: :func:`run_true_state_lanes` (smaller ones: :func:`run_true_state`; both give the same bits).
LANES_MIN_BATCH = LANES // 2


def actuation_arrays(batch) -> tuple[np.ndarray, ...]:
    """``(unmix, mix, lo, hi, poly, pwm_min, pwm_max)`` of a ``VehicleBatch`` for the kernels."""
    f = np.ascontiguousarray
    lo, hi = batch.thrust_limits_N
    return (
        f(batch.unmixing_matrix, dtype=float), f(batch.mixing_matrix, dtype=float),
        f(lo, dtype=float), f(hi, dtype=float), f(batch.poly_array, dtype=float),
        f(batch.pwm_min, dtype=float), f(batch.pwm_max, dtype=float),
    )  # fmt: skip


@njit(cache=True, inline="always")
def _mat4(M, i, v):  # pragma: no cover - compiled
    """``M[i] @ v`` for a 4-vector, each row summed as ``einsum`` does (even, odd, then both)."""
    r0 = (M[i, 0, 0] * v[0] + M[i, 0, 2] * v[2]) + (M[i, 0, 1] * v[1] + M[i, 0, 3] * v[3])
    r1 = (M[i, 1, 0] * v[0] + M[i, 1, 2] * v[2]) + (M[i, 1, 1] * v[1] + M[i, 1, 3] * v[3])
    r2 = (M[i, 2, 0] * v[0] + M[i, 2, 2] * v[2]) + (M[i, 2, 1] * v[1] + M[i, 2, 3] * v[3])
    r3 = (M[i, 3, 0] * v[0] + M[i, 3, 2] * v[2]) + (M[i, 3, 1] * v[1] + M[i, 3, 3] * v[3])
    return r0, r1, r2, r3


@njit(cache=True, inline="always")
def _rotor(r, i, j, lo_, hi_, poly, pwm_min, pwm_max):  # pragma: no cover - compiled
    """Rotor ``j`` of vehicle ``i``: requested thrust ``r`` (N) → ``(saturated, thrust, PWM %)``
    by (A.3)."""
    lo, hi = lo_[i, j], hi_[i, j]
    a, b, c = poly[i, j, 0], poly[i, j, 1], poly[i, j, 2]
    sat = r < lo or r > hi
    t = min(max(r, lo), hi)
    T = min(max(t, lo), hi)
    if a > 0.0:
        disc = max(b * b - 4.0 * a * (c - T), 0.0)
        p = (-b + math.sqrt(disc)) / (2.0 * a)
    else:
        p = (T - c) / b
    return sat, t, min(max(p, pwm_min), pwm_max)


@njit(cache=True)
def actuate_row(u, i, unmix, mix, lo, hi, poly, pwm_min, pwm_max, u_app, pwm, sat):
    # pragma: no cover - compiled
    """Vehicle ``i``: command ``u (4,)`` → ``u_app (4,)``, ``pwm (4,)`` (%), ``sat (4,)`` bool.

    ``unmix``, ``mix`` (N, 4, 4); ``lo``, ``hi`` (N, 4) rotor thrust limits (N); ``poly``
    (N, 4, 3) the (A.1) coefficients; ``pwm_min``, ``pwm_max`` (N,) in %. Allocates nothing.
    """
    r0, r1, r2, r3 = _mat4(unmix, i, u)
    p0, p1 = pwm_min[i], pwm_max[i]
    sat[0], t0, pwm[0] = _rotor(r0, i, 0, lo, hi, poly, p0, p1)
    sat[1], t1, pwm[1] = _rotor(r1, i, 1, lo, hi, poly, p0, p1)
    sat[2], t2, pwm[2] = _rotor(r2, i, 2, lo, hi, poly, p0, p1)
    sat[3], t3, pwm[3] = _rotor(r3, i, 3, lo, hi, poly, p0, p1)
    u_app[0], u_app[1], u_app[2], u_app[3] = _mat4(mix, i, (t0, t1, t2, t3))


@njit(cache=True)
def actuate_rows(u, unmix, mix, lo, hi, poly, pwm_min, pwm_max, u_app, pwm, sat):
    # pragma: no cover - compiled
    """:func:`actuate_row` for every row of ``u (N, 4)``."""
    for i in range(u.shape[0]):
        actuate_row(u[i], i, unmix, mix, lo, hi, poly, pwm_min, pwm_max, u_app[i], pwm[i], sat[i])


@njit(cache=True)
def run_true_state(
    kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
    refs, times, x0, m, Ix, Iy, Iz, g, unmix, mix, lo, hi, poly, pwm_min, pwm_max,
    h, n_sub, position_m, velocity_m_s, rate_rad_s,
    states, u_cmd, u_app, pwm, sat, flags, t_div, cause, frozen,
    kd, tau, delay, motor, fifo,
):  # fmt: skip  # pragma: no cover - compiled
    """The whole closed loop with true-state feedback, compiled.

    Controller arguments as :func:`quadlab.control.kernels.control_row` (state updated in
    place); ``refs (K, N, 4)``, ``times (K,)``, ``x0 (N, 12)``; plant rows ``m, Ix, Iy, Iz, g``
    and actuation arrays as :func:`actuate_row`; RK4 substep ``h`` (s), ``n_sub`` per period;
    divergence bounds. Outputs, time-major as ``simulate`` records them: ``states (K, N, 12)``,
    ``u_cmd``, ``u_app``, ``pwm (K, N, 4)``, ``sat (K, N, 4)`` bool, ``flags (K, N)`` bool;
    ``t_div``, ``cause``, ``frozen`` (N,) the divergence record.

    Higher-order effects (:mod:`quadlab.model.effects`, all zero = off, the same bits as
    without them): ``kd``, ``tau`` (N,) rotor drag (1/s) and motor lag (s), ``delay`` (N,) int
    the link delay (periods); ``motor (N, 4)`` the rotors' output (in place) and ``fifo
    (D + 1, N, 4)`` the delayed commands (:func:`quadlab.sim.effects.delay_row`).

    Single-threaded, vehicle after vehicle (each vehicle's whole run stays in cache).
    """
    K = refs.shape[0]
    N = x0.shape[0]
    x = x0.copy()
    xn = np.empty((N, 12))
    u = np.empty((N, 4))
    flag = np.zeros(N, dtype=np.bool_)
    code = np.zeros(N, dtype=np.int64)
    no_aux = np.zeros((N, 3))
    off = np.bool_(False)  # run-time False: literal False would compile control_row once more
    ua = np.empty((N, 4))
    ud = np.empty(4)  # the command reaching the rotors (after the link delay)
    us = np.empty((1, 4))
    for i in range(N):
        # Work arrays of this vehicle's RK4 (rows of one, allocated once per vehicle).
        w1 = np.empty((1, 12))
        w2 = np.empty((1, 12))
        w3 = np.empty((1, 12))
        w4 = np.empty((1, 12))
        w5 = np.empty((1, 12))
        uh0 = m[i] * g[i]  # held at hover before t0 (and while the first command is unusable)
        uh1 = 0.0
        uh2 = 0.0
        uh3 = 0.0
        fh = False
        for j in range(12):
            states[0, i, j] = x[i, j]
        for k in range(K):
            control_row(
                kind, i, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
                x, no_aux, no_aux, off, off, refs[k], u, flag,
            )  # fmt: skip
            f = flag[i]
            finite = True
            for j in range(4):
                if not math.isfinite(u[i, j]):
                    finite = False
            if not finite and not frozen[i]:
                t_div[i] = times[k]
                cause[i] = COMMAND_NONFINITE
                frozen[i] = True
            if frozen[i]:
                u[i, 0], u[i, 1], u[i, 2], u[i, 3] = uh0, uh1, uh2, uh3
                f = fh
            uh0, uh1, uh2, uh3 = u[i, 0], u[i, 1], u[i, 2], u[i, 3]
            fh = f
            delay_row(fifo, k, i, delay[i], u[i], ud)
            actuate_row(ud, i, unmix, mix, lo, hi, poly, pwm_min, pwm_max, ua[i], pwm[k, i],
                        sat[k, i])  # fmt: skip
            for j in range(4):
                u_cmd[k, i, j] = u[i, j]
                u_app[k, i, j] = ua[i, j]
            flags[k, i] = f
            if k == K - 1:
                break
            s = slice(i, i + 1)
            rk4_fx_rows_scratch(
                x[s], ua[s], motor[s], m[s], Ix[s], Iy[s], Iz[s], g[s], kd[s], tau[s], h, n_sub,
                xn[s], w1, w2, w3, w4, w5, us,
            )  # fmt: skip
            divergence_rows(xn[s], position_m, velocity_m_s, rate_rad_s, code[s])
            if code[i] != 0 and not frozen[i]:
                t_div[i] = times[k + 1]
                cause[i] = code[i]
                frozen[i] = True
            if not frozen[i]:
                for j in range(12):
                    x[i, j] = xn[i, j]
            for j in range(12):
                states[k + 1, i, j] = x[i, j]


# Rows of the lane buffer after the RK4 block (rows 0 to LANE_ROWS - 1, see
# quadlab.sim.integrate): the command, the actuation parameters of each lane's vehicle, and the
# PWM and saturation the actuation writes back. One buffer, so LLVM sees fixed offsets and no
# aliasing, and the actuation vectorizes across the lanes like the RK4 substeps.
_A_CMD = LANE_ROWS  # 4 rows: the command [T, τφ, τθ, τψ] reaching the rotors
_A_UNMIX = _A_CMD + 4  # 16 rows: unmix[i, r, c] at row _A_UNMIX + 4 r + c
_A_MIX = _A_UNMIX + 16  # 16 rows: mix[i, r, c]
_A_LO = _A_MIX + 16  # 4 rows: lowest rotor thrust (N)
_A_HI = _A_LO + 4  # 4 rows: highest rotor thrust (N)
_A_POLY = _A_HI + 4  # 12 rows: poly[i, j, c] at row _A_POLY + 3 j + c
_A_PMIN = _A_POLY + 12  # PWM range (%)
_A_PMAX = _A_PMIN + 1
_A_PWM = _A_PMAX + 1  # 4 rows out: PWM (%)
_A_SAT = _A_PWM + 4  # 4 rows out: 1.0 where the rotor saturated
_A_ROWS = _A_SAT + 4


@njit(cache=True, inline="always")
def _mat4_lane(W, base, v, c0, c1, c2, c3):  # pragma: no cover - compiled
    """:func:`_mat4` for lane ``v``: the 4 × 4 matrix at rows ``base`` … ``base + 15``."""
    L = LANES

    def e(r, c):
        return W[(base + 4 * r + c) * L + v]

    r0 = (e(0, 0) * c0 + e(0, 2) * c2) + (e(0, 1) * c1 + e(0, 3) * c3)
    r1 = (e(1, 0) * c0 + e(1, 2) * c2) + (e(1, 1) * c1 + e(1, 3) * c3)
    r2 = (e(2, 0) * c0 + e(2, 2) * c2) + (e(2, 1) * c1 + e(2, 3) * c3)
    r3 = (e(3, 0) * c0 + e(3, 2) * c2) + (e(3, 1) * c1 + e(3, 3) * c3)
    return r0, r1, r2, r3


@njit(cache=True, inline="always", error_model="numpy")
def _rotor_lane(W, j, v, r, pwm_min, pwm_max):  # pragma: no cover - compiled
    """:func:`_rotor` for rotor ``j`` of lane ``v``, branch-free (both roots of (A.3) computed,
    the valid one selected: the same bits); writes PWM and saturation, returns the thrust."""
    L = LANES
    lo = W[(_A_LO + j) * L + v]
    hi = W[(_A_HI + j) * L + v]
    a = W[(_A_POLY + 3 * j) * L + v]
    b = W[(_A_POLY + 3 * j + 1) * L + v]
    c = W[(_A_POLY + 3 * j + 2) * L + v]
    W[(_A_SAT + j) * L + v] = 1.0 if (r < lo) | (r > hi) else 0.0
    t = min(max(r, lo), hi)
    T = min(max(t, lo), hi)
    disc = max(b * b - 4.0 * a * (c - T), 0.0)
    p_quad = (-b + math.sqrt(disc)) / (2.0 * a)
    p_lin = (T - c) / b
    p = p_quad if a > 0.0 else p_lin
    W[(_A_PWM + j) * L + v] = min(max(p, pwm_min), pwm_max)
    return t


@njit(cache=True, error_model="numpy")
def actuate_lanes(W):  # pragma: no cover - compiled
    """:func:`actuate_row` for a block of :data:`~quadlab.sim.integrate.LANES` vehicles stored
    structure-of-arrays in ``W`` (≥ ``_A_ROWS · LANES``): the command rows ``_A_CMD`` → the
    applied ``[T, τφ, τθ, τψ]`` in the RK4 input rows, PWM and saturation in ``_A_PWM`` and
    ``_A_SAT``. The same arithmetic in the same order per lane, so the same bits; the loop over
    the lanes is innermost and branch-free, so it runs in SIMD lanes."""
    L = LANES
    for v in range(L):
        c0 = W[_A_CMD * L + v]
        c1 = W[(_A_CMD + 1) * L + v]
        c2 = W[(_A_CMD + 2) * L + v]
        c3 = W[(_A_CMD + 3) * L + v]
        r0, r1, r2, r3 = _mat4_lane(W, _A_UNMIX, v, c0, c1, c2, c3)
        p0 = W[_A_PMIN * L + v]
        p1 = W[_A_PMAX * L + v]
        t0 = _rotor_lane(W, 0, v, r0, p0, p1)
        t1 = _rotor_lane(W, 1, v, r1, p0, p1)
        t2 = _rotor_lane(W, 2, v, r2, p0, p1)
        t3 = _rotor_lane(W, 3, v, r3, p0, p1)
        a0, a1, a2, a3 = _mat4_lane(W, _A_MIX, v, t0, t1, t2, t3)
        W[LANE_U * L + v] = a0
        W[(LANE_U + 1) * L + v] = a1
        W[(LANE_U + 2) * L + v] = a2
        W[(LANE_U + 3) * L + v] = a3


@njit(cache=True, parallel=True, error_model="numpy")
def run_true_state_lanes(
    kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
    refs, times, x0, m, Ix, Iy, Iz, g, unmix, mix, lo, hi, poly, pwm_min, pwm_max,
    h, n_sub, position_m, velocity_m_s, rate_rad_s,
    states, u_cmd, u_app, pwm, sat, flags, t_div, cause, frozen,
):  # fmt: skip  # pragma: no cover - compiled
    """:func:`run_true_state` for a large batch: blocks of :data:`LANES` vehicles, in parallel.

    The same arguments, the same arithmetic per vehicle and so the same bits
    (``tests/test_sim_loop.py``). Each block of :data:`~quadlab.sim.integrate.LANES` vehicles
    keeps its states, inputs and actuation parameters structure-of-arrays in one buffer, so the
    actuation (:func:`actuate_lanes`) and the ``n_sub`` RK4 substeps of a period
    (:func:`~quadlab.sim.integrate.rk4_zoh_lanes`) run across the vehicles in SIMD lanes; the
    controller (a call of :data:`~quadlab.control.kernels.control_row_lanes`, which inlines the
    laws; not inlined here: compiling the six laws into this kernel took minutes) and the divergence
    check run vehicle by vehicle as in :func:`run_true_state`. The blocks are independent and
    are spread over the cores (``prange``; Numba's thread count, ``NUMBA_NUM_THREADS``).
    """
    K = refs.shape[0]
    N = x0.shape[0]
    L = LANES
    n_blocks = (N + L - 1) // L
    x = x0.copy()
    u = np.empty((N, 4))
    flag = np.zeros(N, dtype=np.bool_)
    code = np.zeros(N, dtype=np.int64)
    no_aux = np.zeros((N, 3))
    off = np.bool_(False)  # run-time False: literal False would compile control_row once more
    uh = np.empty((N, 4))
    fh = np.zeros(N, dtype=np.bool_)
    for b in prange(n_blocks):
        i0 = np.int64(b) * L  # an int64 row index: the signature control_row is compiled for
        nv = min(L, N - i0)
        W = np.zeros(_A_ROWS * L)
        for v in range(L):  # lanes past the batch fly a dummy unit vehicle, never read back
            for r in range(LANE_PAR, LANE_ROWS):
                W[r * L + v] = 1.0
            for j in range(4):
                W[(_A_HI + j) * L + v] = 1.0
                W[(_A_POLY + 3 * j + 1) * L + v] = 1.0
            W[_A_PMAX * L + v] = 1.0
        xs = np.empty((1, 12))
        for v in range(nv):
            i = i0 + v
            W[(LANE_PAR + 0) * L + v] = m[i]
            W[(LANE_PAR + 1) * L + v] = Ix[i]
            W[(LANE_PAR + 2) * L + v] = Iy[i]
            W[(LANE_PAR + 3) * L + v] = Iz[i]
            W[(LANE_PAR + 4) * L + v] = g[i]
            for r in range(4):
                for c in range(4):
                    W[(_A_UNMIX + 4 * r + c) * L + v] = unmix[i, r, c]
                    W[(_A_MIX + 4 * r + c) * L + v] = mix[i, r, c]
            for j in range(4):
                W[(_A_LO + j) * L + v] = lo[i, j]
                W[(_A_HI + j) * L + v] = hi[i, j]
                for c in range(3):
                    W[(_A_POLY + 3 * j + c) * L + v] = poly[i, j, c]
            W[_A_PMIN * L + v] = pwm_min[i]
            W[_A_PMAX * L + v] = pwm_max[i]
            uh[i, 0] = m[i] * g[i]  # held at hover before t0
            uh[i, 1] = 0.0
            uh[i, 2] = 0.0
            uh[i, 3] = 0.0
            fh[i] = False
            for j in range(12):
                states[0, i, j] = x[i, j]
                W[j * L + v] = x[i, j]
        for k in range(K):
            ref_k = refs[k]  # a view: the references of this instant, not copied
            for v in range(nv):
                i = i0 + v
                control_row_lanes(
                    kind, i, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
                    x, no_aux, no_aux, off, off, ref_k, u, flag,
                )  # fmt: skip
                f = flag[i]
                finite = True
                for j in range(4):
                    if not math.isfinite(u[i, j]):
                        finite = False
                if not finite and not frozen[i]:
                    t_div[i] = times[k]
                    cause[i] = COMMAND_NONFINITE
                    frozen[i] = True
                if frozen[i]:
                    for j in range(4):
                        u[i, j] = uh[i, j]
                    f = fh[i]
                for j in range(4):
                    uh[i, j] = u[i, j]
                    u_cmd[k, i, j] = u[i, j]
                    W[(_A_CMD + j) * L + v] = u[i, j]
                fh[i] = f
                flags[k, i] = f
            actuate_lanes(W)
            for v in range(nv):
                i = i0 + v
                for j in range(4):
                    u_app[k, i, j] = W[(LANE_U + j) * L + v]
                    pwm[k, i, j] = W[(_A_PWM + j) * L + v]
                    sat[k, i, j] = W[(_A_SAT + j) * L + v] != 0.0
            if k == K - 1:
                break
            rk4_zoh_lanes(W, h, n_sub)
            for v in range(nv):
                i = i0 + v
                for j in range(12):
                    xs[0, j] = W[j * L + v]
                divergence_rows(xs, position_m, velocity_m_s, rate_rad_s, code[i : i + 1])
                if code[i] != 0 and not frozen[i]:
                    t_div[i] = times[k + 1]
                    cause[i] = code[i]
                    frozen[i] = True
                if frozen[i]:  # the lane flies on from the last accepted state
                    for j in range(12):
                        W[j * L + v] = x[i, j]
                else:
                    for j in range(12):
                        x[i, j] = xs[0, j]
                for j in range(12):
                    states[k + 1, i, j] = x[i, j]


refresh_stale_cache(
    globals(),
    [
        "quadlab.control.kernels",
        "quadlab.control.fl._generated_kernels",
        "quadlab.sim.integrate",
        "quadlab.model.dynamics",
        "quadlab.model.effects",
        "quadlab.sim.effects",
    ],
)
