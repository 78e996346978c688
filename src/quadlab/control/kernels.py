"""The six control laws as compiled kernels over explicit state (issue 10).

Each architecture's step is :func:`control_row`: one vehicle ``i`` of a batch, every input and
every piece of state a plain array, so it runs inside other compiled code (the fused closed loop
of :mod:`quadlab.sim.loop`) and over a batch (:func:`control_rows`). The arithmetic is that of
the NumPy controllers of :mod:`quadlab.control.lqr_controllers` and
:mod:`quadlab.control.fl_controllers`, which stay as the readable reference
(``backend="numpy"``); ``tests/test_control_kernels.py`` shows both give the same commands and
states. The FL laws come from :mod:`quadlab.control.fl._generated_kernels`, the scalar form of
the generated NumPy terms.

Array layout (all float64 unless stated; N vehicles):

=============  ==============  ===================================================================
argument       shape           meaning
=============  ==============  ===================================================================
``kind``       int             :data:`ARCH_KIND` of the architecture
``G``          (NG, 8, 5)      gain rows ``K̄`` of (4.23) in :data:`GAIN_ROWS` order, one set per
                               vehicle (NG = N) or shared (NG = 1); unused entries 0
``FB``         (3, 5)          fallback attitude PD gains (roll, pitch, yaw of fl-static-noint)
``ovr``        (4,)            inner-loop overrides ``[φ_ref, θ_ref, φ̇_ref, θ̇_ref]`` (rad, rad/s);
                               NaN where the outer loop is closed
``prm``        (7,) or (8,)    ``[m, g, Ix, Iy, Iz, dt, backward]`` of the nominal vehicle;
                               fl-static(-noint) append their tilt reading (``TILT_MODES``)
``zeta``       (N, 6)          integrators ζ (4.18) in the architecture's ``integrators`` order
``held``       (N, 6)          the references each integrator holds over the coming period
``y_prev``     (N, 6)          the outputs at the previous instant (the "forward" rule)
``comp``       (N, 2)          compensator ``[ε, χ]`` (N, N/s) of fl-dynamic / fl-cascade
``started``    (N,) bool       whether each vehicle's integrators have held a reference
``x``          (N, 12)         estimate of the state (3.9)
``acc, jerk``  (N, 3)          estimated ``[ẍ, ÿ, z̈]`` (m/s²) and jerk (m/s³), read only where
                               ``use_acc`` / ``use_jerk``
``ref``        (N, 4)          ``[x_ref, y_ref, z_ref, ψ_ref]`` (m, rad)
``u``          (N, 4)          output: command ``[T, τφ, τθ, τψ]`` (N, N·m)
``flag``       (N,) bool       output: FL fallback (``last_flags["fl_fallback"]``)
=============  ==============  ===================================================================
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba import njit

from quadlab._numba_cache import refresh_stale_cache
from quadlab.control.fl import _generated_kernels as flk
from quadlab.model.dynamics import sincos

__all__ = [
    "ARCH_KIND",
    "GAIN_ROWS",
    "N_STATE_COLUMNS",
    "ANGLE_LIMIT_RAD",
    "THRUST_MIN_N",
    "control_row",
    "control_row_lanes",
    "control_rows",
    "control_rows_checked",
    "STEP_OK",
    "STEP_X_NONFINITE",
    "STEP_REF_NONFINITE",
]

#: Kernel code of each architecture.
ARCH_KIND = {
    "lqr-single": 0,
    "lqr-cascade": 1,
    "fl-static": 2,
    "fl-static-noint": 3,
    "fl-dynamic": 4,
    "fl-cascade": 5,
}
#: Row of ``G`` holding each subsystem's gain.
GAIN_ROWS = ("x", "y", "height", "yaw", "roll", "pitch", "roll-rate", "pitch-rate")
#: Width of the integrator arrays (the most integrators any architecture has).
N_STATE_COLUMNS = 6

#: Beyond this roll or pitch (80°) the FL controllers fall back to level-and-hover.
ANGLE_LIMIT_RAD = float(np.deg2rad(80.0))
#: Below this compensator thrust ε (N) the dynamic laws fall back (ε = 0 is singular).
THRUST_MIN_N = 1e-3

_GX, _GY, _GH, _GYAW, _GROLL, _GPITCH, _GRR, _GPR = range(8)

# The small helpers below are inlined by Numba into the laws (``inline="always"``): called,
# each took its arrays by value, a dozen calls per vehicle, and LLVM did not inline them.
# Inlined, ``control_rows_checked`` takes 25-35 % less per vehicle (lqr-single 800 -> 610 ns,
# fl-cascade 1,400 -> 970 ns, 1,000 vehicles) and the 10,000-vehicle lanes run 20-50 % more
# plant-steps/s, for the same compilation time (12-13 CPU s for control_rows_checked either
# way; alternating runs on new caches, scripts/control_kernel_cost.py, docs/benchmarks.md). The
# model's ``sincos`` and the generated FL functions stay called. Numba's IR inliner re-types an
# inlined body at every call site, so the laws themselves are compiled once each and called:
# with them inlined a first tracking run compiled about 4 CPU s more. Only
# :data:`control_row_lanes`, the lane kernel's, inlines the laws, where it pays (end of this
# module).


@njit(cache=True, inline="always")
def _euler_rates(phi, theta, p, q, r):  # pragma: no cover - compiled
    """Eq. (3.4): ``(φ̇, θ̇, ψ̇)``, as :func:`quadlab.control._common.euler_rates`
    (sines and cosines by the model's :func:`~quadlab.model.dynamics.sincos`, tan θ = sin/cos)."""
    sf, cf = sincos(phi)
    st, ct = sincos(theta)
    tt = st / ct
    a = q * sf + r * cf
    return p + a * tt, q * cf - r * sf, a / ct


@njit(cache=True, inline="always")
def _integrate(i, col, y, zeta, held, y_prev, started, dt, backward):  # pragma: no cover
    """One integrator of :class:`~quadlab.control._common.IntegratorBank`: ζ += dt·(r − y)."""
    if started[i]:
        meas = y if backward else y_prev[i, col]
        zeta[i, col] = zeta[i, col] + dt * (held[i, col] - meas)
    y_prev[i, col] = y


@njit(cache=True, inline="always")
def _tilt(theta_x, phi_y, psi):  # pragma: no cover - compiled
    """:func:`quadlab.control._common.tilt_references`: ``(θ_ref, φ_ref)``."""
    s, c = sincos(psi)
    ax = theta_x
    ay = -phi_y
    return c * ax + s * ay, s * ax - c * ay


@njit(cache=True, inline="always")
def _fallback(x, i, r0, r1, r2, FB, prm, u):  # pragma: no cover - compiled
    """Level-and-hover command of the FL controllers (nominal hover thrust, attitude PD)."""
    u[i, 0] = prm[0] * prm[1]
    u[i, 1] = -prm[2] * (FB[0, 0] * x[i, 3] + FB[0, 1] * r0)
    u[i, 2] = -prm[3] * (FB[1, 0] * x[i, 4] + FB[1, 1] * r1)
    u[i, 3] = -prm[4] * FB[2, 1] * r2


@njit(cache=True, inline="always")
def _row_or_zeros(x, i, zero):  # pragma: no cover - compiled
    """Row ``i`` of ``x`` (N, 12) as a 12-tuple, or twelve zeros (where the law is not
    evaluated: the FL laws' safe fallback)."""
    if zero:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return (
        x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5],
        x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10], x[i, 11],
    )  # fmt: skip


@njit(cache=True)
def _lqr_single(i, G, gi, zeta, held, y_prev, started, x, ref, prm, u):  # pragma: no cover
    dt, bw = prm[5], prm[6] != 0.0
    # integrators ("x", "y", "z", "psi")
    _integrate(i, 0, x[i, 0], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 1, x[i, 1], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 2, x[i, 2], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 3, x[i, 5], zeta, held, y_prev, started, dt, bw)
    r0, r1, r2 = _euler_rates(x[i, 3], x[i, 4], x[i, 9], x[i, 10], x[i, 11])
    sf, cf = sincos(x[i, 3])
    st, ct = sincos(x[i, 4])
    sp, cp = sincos(x[i, 5])
    vx, vy, vz = x[i, 6], x[i, 7], x[i, 8]
    # ᴮv = ᴮR_I v (columns of R_IB, eq. 3.3); einsum sums this strided product in order
    vb0 = ct * cp * vx + ct * sp * vy + -st * vz
    vb1 = (sf * st * cp - cf * sp) * vx + (sf * st * sp + cf * cp) * vy + sf * ct * vz
    c, s = cp, sp
    px = c * x[i, 0] + s * x[i, 1]
    py = -s * x[i, 0] + c * x[i, 1]
    zx = c * zeta[i, 0] + s * zeta[i, 1]
    zy = -s * zeta[i, 0] + c * zeta[i, 1]
    tau_theta = -(
        G[gi, _GX, 0] * px
        + G[gi, _GX, 1] * vb0
        + G[gi, _GX, 2] * x[i, 4]
        + G[gi, _GX, 3] * r1
        + G[gi, _GX, 4] * zx
    )
    tau_phi = -(
        G[gi, _GY, 0] * py
        + G[gi, _GY, 1] * vb1
        + G[gi, _GY, 2] * x[i, 3]
        + G[gi, _GY, 3] * r0
        + G[gi, _GY, 4] * zy
    )
    T = -(G[gi, _GH, 0] * x[i, 2] + G[gi, _GH, 1] * x[i, 8] + G[gi, _GH, 2] * zeta[i, 2])
    tau_psi = -(G[gi, _GYAW, 0] * x[i, 5] + G[gi, _GYAW, 1] * r2 + G[gi, _GYAW, 2] * zeta[i, 3])
    u[i, 0] = T + prm[0] * prm[1]
    u[i, 1] = tau_phi
    u[i, 2] = tau_theta
    u[i, 3] = tau_psi
    held[i, 0] = ref[i, 0]
    held[i, 1] = ref[i, 1]
    held[i, 2] = ref[i, 2]
    held[i, 3] = ref[i, 3]
    started[i] = True


@njit(cache=True)
def _lqr_cascade(i, G, gi, zeta, held, y_prev, started, x, ref, ovr, prm, u):  # pragma: no cover
    dt, bw = prm[5], prm[6] != 0.0
    # integrators ("x", "y", "z", "psi", "phi", "theta")
    _integrate(i, 0, x[i, 0], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 1, x[i, 1], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 2, x[i, 2], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 3, x[i, 5], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 4, x[i, 3], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 5, x[i, 4], zeta, held, y_prev, started, dt, bw)
    r0, r1, r2 = _euler_rates(x[i, 3], x[i, 4], x[i, 9], x[i, 10], x[i, 11])
    theta_x = -(G[gi, _GX, 0] * x[i, 0] + G[gi, _GX, 1] * x[i, 6] + G[gi, _GX, 2] * zeta[i, 0])
    phi_y = -(G[gi, _GY, 0] * x[i, 1] + G[gi, _GY, 1] * x[i, 7] + G[gi, _GY, 2] * zeta[i, 1])
    theta_ref, phi_ref = _tilt(theta_x, phi_y, x[i, 5])
    if not math.isnan(ovr[1]):
        theta_ref = ovr[1]
    if not math.isnan(ovr[0]):
        phi_ref = ovr[0]
    tau_phi = -(G[gi, _GROLL, 0] * x[i, 3] + G[gi, _GROLL, 1] * r0 + G[gi, _GROLL, 2] * zeta[i, 4])
    tau_theta = -(
        G[gi, _GPITCH, 0] * x[i, 4] + G[gi, _GPITCH, 1] * r1 + G[gi, _GPITCH, 2] * zeta[i, 5]
    )
    T = -(G[gi, _GH, 0] * x[i, 2] + G[gi, _GH, 1] * x[i, 8] + G[gi, _GH, 2] * zeta[i, 2])
    tau_psi = -(G[gi, _GYAW, 0] * x[i, 5] + G[gi, _GYAW, 1] * r2 + G[gi, _GYAW, 2] * zeta[i, 3])
    u[i, 0] = T + prm[0] * prm[1]
    u[i, 1] = tau_phi
    u[i, 2] = tau_theta
    u[i, 3] = tau_psi
    held[i, 0] = ref[i, 0]
    held[i, 1] = ref[i, 1]
    held[i, 2] = ref[i, 2]
    held[i, 3] = ref[i, 3]
    held[i, 4] = phi_ref
    held[i, 5] = theta_ref
    started[i] = True


@njit(cache=True, inline="always")
def _apply4(alpha, beta, v0, v1, v2, v3):  # pragma: no cover - compiled
    """``α + β v`` for a 4-input law, row by row, summed as NumPy's ``einsum`` sums a row of
    four (even and odd terms apart, then together), so both give the same bits."""
    b0, b1, b2, b3 = beta
    return (
        alpha[0] + ((b0[0] * v0 + b0[2] * v2) + (b0[1] * v1 + b0[3] * v3)),
        alpha[1] + ((b1[0] * v0 + b1[2] * v2) + (b1[1] * v1 + b1[3] * v3)),
        alpha[2] + ((b2[0] * v0 + b2[2] * v2) + (b2[1] * v1 + b2[3] * v3)),
        alpha[3] + ((b3[0] * v0 + b3[2] * v2) + (b3[1] * v1 + b3[3] * v3)),
    )


@njit(cache=True, inline="always")
def _apply3(alpha, beta, v0, v1, v2):  # pragma: no cover - compiled
    """``α + β v`` for a 3-input law, summed in ``einsum``'s order (see :func:`_apply4`)."""
    b0, b1, b2 = beta
    return (
        alpha[0] + ((b0[0] * v0 + b0[2] * v2) + b0[1] * v1),
        alpha[1] + ((b1[0] * v0 + b1[2] * v2) + b1[1] * v1),
        alpha[2] + ((b2[0] * v0 + b2[2] * v2) + b2[1] * v1),
    )


@njit(cache=True)
def _fl_static(i, integral, G, gi, FB, zeta, held, y_prev, started, x, ref, ovr, prm, u):
    # pragma: no cover - compiled
    dt, bw = prm[5], prm[6] != 0.0
    if integral:  # integrators ("x", "y", "z", "phi", "theta", "psi")
        _integrate(i, 0, x[i, 0], zeta, held, y_prev, started, dt, bw)
        _integrate(i, 1, x[i, 1], zeta, held, y_prev, started, dt, bw)
        _integrate(i, 2, x[i, 2], zeta, held, y_prev, started, dt, bw)
        _integrate(i, 3, x[i, 3], zeta, held, y_prev, started, dt, bw)
        _integrate(i, 4, x[i, 4], zeta, held, y_prev, started, dt, bw)
        _integrate(i, 5, x[i, 5], zeta, held, y_prev, started, dt, bw)
    bad = abs(x[i, 3]) > ANGLE_LIMIT_RAD or abs(x[i, 4]) > ANGLE_LIMIT_RAD
    if bad:  # the law is not evaluated there: the rates of a zeroed row
        r0, r1, r2 = _euler_rates(0.0, 0.0, 0.0, 0.0, 0.0)
    else:
        r0, r1, r2 = _euler_rates(x[i, 3], x[i, 4], x[i, 9], x[i, 10], x[i, 11])
    if integral:
        theta_x = -(G[gi, _GX, 0] * x[i, 0] + G[gi, _GX, 1] * x[i, 6] + G[gi, _GX, 2] * zeta[i, 0])
        phi_y = -(G[gi, _GY, 0] * x[i, 1] + G[gi, _GY, 1] * x[i, 7] + G[gi, _GY, 2] * zeta[i, 1])
    else:
        theta_x = -(G[gi, _GX, 0] * (x[i, 0] - ref[i, 0]) + G[gi, _GX, 1] * x[i, 6])
        phi_y = -(G[gi, _GY, 0] * (x[i, 1] - ref[i, 1]) + G[gi, _GY, 1] * x[i, 7])
    # tilt reading (fl_controllers.TILT_MODES, prm[7]): 0 ψ̂, 1 ψ_ref, 2 ψ̂ + yaw-rate
    # feed-forward, 3 none
    mode = prm[7] if prm.shape[0] > 7 else 0.0
    if mode == 3.0:
        theta_ref, phi_ref = theta_x, phi_y
    elif mode == 1.0:
        theta_ref, phi_ref = _tilt(theta_x, phi_y, ref[i, 3])
    else:
        theta_ref, phi_ref = _tilt(theta_x, phi_y, x[i, 5])
    d_theta, d_phi = 0.0, 0.0
    if mode == 2.0:
        d_theta, d_phi = -r2 * phi_ref, r2 * theta_ref
    if not math.isnan(ovr[1]):
        theta_ref = ovr[1]
    if not math.isnan(ovr[0]):
        phi_ref = ovr[0]
    if integral:
        v0 = -(G[gi, _GH, 0] * x[i, 2] + G[gi, _GH, 1] * x[i, 8] + G[gi, _GH, 2] * zeta[i, 2])
        v1 = -(
            G[gi, _GROLL, 0] * x[i, 3] + G[gi, _GROLL, 1] * (r0 - d_phi)
            + G[gi, _GROLL, 2] * zeta[i, 3]
        )
        v2 = -(
            G[gi, _GPITCH, 0] * x[i, 4] + G[gi, _GPITCH, 1] * (r1 - d_theta)
            + G[gi, _GPITCH, 2] * zeta[i, 4]
        )
        v3 = -(G[gi, _GYAW, 0] * x[i, 5] + G[gi, _GYAW, 1] * r2 + G[gi, _GYAW, 2] * zeta[i, 5])
    else:
        v0 = -(G[gi, _GH, 0] * (x[i, 2] - ref[i, 2]) + G[gi, _GH, 1] * x[i, 8])
        v1 = -(G[gi, _GROLL, 0] * (x[i, 3] - phi_ref) + G[gi, _GROLL, 1] * (r0 - d_phi))
        v2 = -(G[gi, _GPITCH, 0] * (x[i, 4] - theta_ref) + G[gi, _GPITCH, 1] * (r1 - d_theta))
        v3 = -(G[gi, _GYAW, 0] * (x[i, 5] - ref[i, 3]) + G[gi, _GYAW, 1] * r2)
    if bad:
        _fallback(x, i, r0, r1, r2, FB, prm, u)
    else:  # (5.23)
        alpha, beta = flk.static_alpha_beta(
            x[i, 3], x[i, 4], x[i, 9], x[i, 10], x[i, 11], prm[0], prm[2], prm[3], prm[4], prm[1]
        )
        u[i, 0], u[i, 1], u[i, 2], u[i, 3] = _apply4(alpha, beta, v0, v1, v2, v3)
    if integral:
        held[i, 0] = ref[i, 0]
        held[i, 1] = ref[i, 1]
        held[i, 2] = ref[i, 2]
        held[i, 3] = phi_ref
        held[i, 4] = theta_ref
        held[i, 5] = ref[i, 3]
        started[i] = True
    return bad


@njit(cache=True)
def _fl_dynamic(
    i, G, gi, FB, zeta, held, y_prev, started, comp, x, acc, jerk, use_aj, ref, prm, u
):  # pragma: no cover - compiled
    m, g, Ix, Iy, Iz, dt, bw = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6] != 0.0
    # integrators ("x", "y", "z", "psi")
    _integrate(i, 0, x[i, 0], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 1, x[i, 1], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 2, x[i, 2], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 3, x[i, 5], zeta, held, y_prev, started, dt, bw)
    hover = m * g
    eps, chi = comp[i, 0], comp[i, 1]
    unsafe = abs(x[i, 3]) > ANGLE_LIMIT_RAD or abs(x[i, 4]) > ANGLE_LIMIT_RAD
    bad = unsafe or eps < THRUST_MIN_N
    xs = _row_or_zeros(x, i, unsafe)
    r0, r1, r2 = _euler_rates(xs[3], xs[4], xs[9], xs[10], xs[11])
    e_eff = hover if bad else eps
    c_eff = 0.0 if bad else chi
    if use_aj:
        a0, a1, a2 = acc[i, 0], acc[i, 1], acc[i, 2]
        j0, j1, j2 = jerk[i, 0], jerk[i, 1], jerk[i, 2]
    else:  # (5.64)
        xi = flk.dynamic_coordinates(
            xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7], xs[8],
            e_eff, c_eff, xs[9], xs[10], xs[11], m, g,
        )  # fmt: skip
        a0, a1, a2 = xi[2], xi[6], xi[10]
        j0, j1, j2 = xi[3], xi[7], xi[11]
    Kh = G[gi, _GH]
    v0 = -(Kh[0] * x[i, 0] + Kh[1] * x[i, 6] + Kh[2] * a0 + Kh[3] * j0 + Kh[4] * zeta[i, 0])
    v1 = -(Kh[0] * x[i, 1] + Kh[1] * x[i, 7] + Kh[2] * a1 + Kh[3] * j1 + Kh[4] * zeta[i, 1])
    v2 = -(Kh[0] * x[i, 2] + Kh[1] * x[i, 8] + Kh[2] * a2 + Kh[3] * j2 + Kh[4] * zeta[i, 2])
    v3 = -(G[gi, _GYAW, 0] * x[i, 5] + G[gi, _GYAW, 1] * r2 + G[gi, _GYAW, 2] * zeta[i, 3])
    if bad:
        _fallback(x, i, r0, r1, r2, FB, prm, u)
        comp[i, 0] = hover
        comp[i, 1] = 0.0
    else:  # (5.54)
        alpha, beta = flk.dynamic_alpha_beta(
            xs[3], xs[4], xs[5], e_eff, c_eff, xs[9], xs[10], xs[11], m, Ix, Iy, Iz
        )
        chidot, t1, t2, t3 = _apply4(alpha, beta, v0, v1, v2, v3)
        u[i, 0] = eps
        u[i, 1] = t1
        u[i, 2] = t2
        u[i, 3] = t3
        # The compensator integrates exactly over the period for a held χ̇.
        comp[i, 0] = eps + chi * dt + 0.5 * chidot * dt**2
        comp[i, 1] = chi + chidot * dt
    held[i, 0] = ref[i, 0]
    held[i, 1] = ref[i, 1]
    held[i, 2] = ref[i, 2]
    held[i, 3] = ref[i, 3]
    started[i] = True
    return bad


@njit(cache=True)
def _fl_cascade(
    i, G, gi, FB, zeta, held, y_prev, started, comp, x, acc, use_acc, ref, ovr, prm, u
):  # pragma: no cover - compiled
    m, g, Ix, Iy, Iz, dt, bw = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6] != 0.0
    hover = m * g
    eps = comp[i, 0]
    unsafe = abs(x[i, 3]) > ANGLE_LIMIT_RAD or abs(x[i, 4]) > ANGLE_LIMIT_RAD
    bad = unsafe or eps < THRUST_MIN_N
    xs = _row_or_zeros(x, i, unsafe)
    r0, r1, r2 = _euler_rates(xs[3], xs[4], xs[9], xs[10], xs[11])
    # integrators ("x", "y", "z", "dphi", "dtheta", "psi")
    _integrate(i, 0, x[i, 0], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 1, x[i, 1], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 2, x[i, 2], zeta, held, y_prev, started, dt, bw)
    _integrate(i, 3, r0, zeta, held, y_prev, started, dt, bw)
    _integrate(i, 4, r1, zeta, held, y_prev, started, dt, bw)
    _integrate(i, 5, x[i, 5], zeta, held, y_prev, started, dt, bw)
    if use_acc:
        a0, a1, a2 = acc[i, 0], acc[i, 1], acc[i, 2]
    else:  # (5.42)–(5.44) with the compensator thrust
        sf, cf = sincos(xs[3])
        st, ct = sincos(xs[4])
        sp, cp = sincos(xs[5])
        a = eps / m
        a0 = (cf * st * cp + sf * sp) * a
        a1 = (cf * st * sp - sf * cp) * a
        a2 = cf * ct * a - g
    Kh = G[gi, _GH]
    vp0 = -(Kh[0] * x[i, 0] + Kh[1] * x[i, 6] + Kh[2] * a0 + Kh[3] * zeta[i, 0])
    vp1 = -(Kh[0] * x[i, 1] + Kh[1] * x[i, 7] + Kh[2] * a1 + Kh[3] * zeta[i, 1])
    vp2 = -(Kh[0] * x[i, 2] + Kh[1] * x[i, 8] + Kh[2] * a2 + Kh[3] * zeta[i, 2])
    eps_dot = 0.0
    rc0 = 0.0
    rc1 = 0.0
    if not bad:  # (5.90), ψ̇ from the state by (3.4)
        psi_dot = flk.yaw_rate(xs[3], xs[4], xs[10], xs[11])
        alpha, beta = flk.translational_alpha_beta(xs[3], xs[4], xs[5], eps, psi_dot, m)
        eps_dot, rc0, rc1 = _apply3(alpha, beta, vp0, vp1, vp2)
    if not math.isnan(ovr[2]):
        rc0 = ovr[2]
    if not math.isnan(ovr[3]):
        rc1 = ovr[3]
    w0 = -(G[gi, _GRR, 0] * r0 + G[gi, _GRR, 1] * zeta[i, 3])
    w1 = -(G[gi, _GPR, 0] * r1 + G[gi, _GPR, 1] * zeta[i, 4])
    w2 = -(G[gi, _GYAW, 0] * x[i, 5] + G[gi, _GYAW, 1] * r2 + G[gi, _GYAW, 2] * zeta[i, 5])
    if bad:
        _fallback(x, i, r0, r1, r2, FB, prm, u)
        comp[i, 0] = hover
    else:  # (5.75)
        alpha, beta = flk.rate_alpha_beta(xs[3], xs[4], xs[9], xs[10], xs[11], Ix, Iy, Iz)
        u[i, 0] = eps
        u[i, 1], u[i, 2], u[i, 3] = _apply3(alpha, beta, w0, w1, w2)
        comp[i, 0] = eps + eps_dot * dt
    held[i, 0] = ref[i, 0]
    held[i, 1] = ref[i, 1]
    held[i, 2] = ref[i, 2]
    held[i, 3] = rc0
    held[i, 4] = rc1
    held[i, 5] = ref[i, 3]
    started[i] = True
    return bad


@njit(cache=True)
def control_row(
    kind, i, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
    x, acc, jerk, use_acc, use_jerk, ref, u, flag,
):  # fmt: skip  # pragma: no cover - compiled
    """Advance vehicle ``i`` one control period: write ``u[i]`` and ``flag[i]``, update its
    state rows in place. Arguments as in the module table."""
    i = np.int64(i)  # (a prange index is unsigned; keep the gain index an integer)
    gi = i if G.shape[0] > 1 else np.int64(0)
    bad = False
    if kind == 0:
        _lqr_single(i, G, gi, zeta, held, y_prev, started, x, ref, prm, u)
    elif kind == 1:
        _lqr_cascade(i, G, gi, zeta, held, y_prev, started, x, ref, ovr, prm, u)
    elif kind == 2 or kind == 3:
        # One call with a run-time flag: literal True/False compile (and inline) the law twice.
        integral = kind == 2
        bad = _fl_static(i, integral, G, gi, FB, zeta, held, y_prev, started, x, ref, ovr, prm, u)
    elif kind == 4:
        bad = _fl_dynamic(
            i, G, gi, FB, zeta, held, y_prev, started, comp, x, acc, jerk,
            use_acc and use_jerk, ref, prm, u,
        )  # fmt: skip
    else:
        bad = _fl_cascade(
            i, G, gi, FB, zeta, held, y_prev, started, comp, x, acc, use_acc, ref, ovr, prm, u
        )
    flag[i] = bad


@njit(cache=True)
def control_rows(
    kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
    x, acc, jerk, use_acc, use_jerk, ref, u, flag,
):  # fmt: skip  # pragma: no cover - compiled
    """:func:`control_row` for every vehicle of the batch."""
    for i in range(x.shape[0]):
        control_row(
            kind, i, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
            x, acc, jerk, use_acc, use_jerk, ref, u, flag,
        )  # fmt: skip


#: Return codes of :func:`control_rows_checked`.
STEP_OK = 0
STEP_X_NONFINITE = 1
STEP_REF_NONFINITE = 2


@njit(cache=True)
def control_rows_checked(
    kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
    x, acc, jerk, use_acc, use_jerk, ref, u, flag,
):  # fmt: skip  # pragma: no cover - compiled
    """:func:`control_rows` after checking that ``x`` and ``ref`` are finite; on a non-finite
    entry returns :data:`STEP_X_NONFINITE` / :data:`STEP_REF_NONFINITE` and changes nothing
    (the caller raises the error naming the vehicles), else :data:`STEP_OK`."""
    for i in range(x.shape[0]):
        for j in range(12):
            if not math.isfinite(x[i, j]):
                return STEP_X_NONFINITE
    for i in range(ref.shape[0]):
        for j in range(4):
            if not math.isfinite(ref[i, j]):
                return STEP_REF_NONFINITE
    control_rows(
        kind, G, FB, ovr, prm, zeta, held, y_prev, comp, started,
        x, acc, jerk, use_acc, use_jerk, ref, u, flag,
    )  # fmt: skip
    return STEP_OK


def _inlining_laws(fn, name: str):
    """``fn`` (a plain function of this module) as a new function ``name`` that calls the laws
    through ``inline="always"`` copies of them: the same code, other globals. Inlined, the batch
    lanes run the FL laws faster (fl-static on 10,000 vehicles: 22.5 against 13–14 M
    plant-steps/s); called, a first tracking run compiles about 4 CPU s less."""
    laws = {n: njit(cache=True, inline="always")(globals()[n].py_func) for n in _LAWS}
    f = types.FunctionType(fn.__code__, {**fn.__globals__, **laws}, name, fn.__defaults__)
    f.__qualname__ = name  # its own cache file (Numba names them by qualname and line)
    f.__doc__ = fn.__doc__
    return f


_LAWS = ("_lqr_single", "_lqr_cascade", "_fl_static", "_fl_dynamic", "_fl_cascade")

#: :func:`control_row` with the laws inlined, for the batch lanes
#: (:func:`quadlab.sim.loop.run_true_state_lanes`); the same results.
control_row_lanes = njit(cache=True)(_inlining_laws(control_row.py_func, "control_row_lanes"))

refresh_stale_cache(globals(), [flk, "quadlab.model.dynamics"])
