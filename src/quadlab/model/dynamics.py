"""Nonlinear rigid-body quadrotor dynamics, eqs. (3.1), (3.2), (3.4), (3.11)–(3.13).

``ẋ = f(x) + g(x) u`` with the state of eq. (3.9) and input ``u = [T, τφ, τθ, τψ]``.
The arithmetic lives once, in the compiled scalar kernel :func:`dynamics_row` (one vehicle, the
12 derivatives as a tuple); :func:`dynamics_rows` applies it to the rows of a batch,
:func:`dynamics` is its batched NumPy face, and the simulator's RK4 calls the same kernel from
compiled code (also over vehicles in SIMD lanes: :func:`quadlab.sim.integrate.rk4_zoh_lanes`).

The sines and cosines are :func:`sincos`, a branch-free fdlibm-style implementation (Cody–Waite
reduction by π/2 in three parts, the fdlibm kernel polynomials) that LLVM vectorizes across
vehicles, where libm's ``sin``/``cos`` are scalar calls. It is within 0.75 ulp of the exact value
(libm: 0.51) and equals libm's result in about 97 % of arguments, the others differing in the last
bit (``tests/test_dynamics.py``); every path of the simulator uses it, so a vehicle gives the same
bits alone, in a batch and in SIMD lanes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadlab._numba_cache import refresh_stale_cache
from quadlab.model.params import VehicleBatch, VehicleParams

__all__ = ["dynamics", "dynamics_row", "dynamics_rows", "param_rows", "sincos"]


# π/2 = _PIO2_1 + _PIO2_2 + _PIO2_3 + _PIO2_3T (fdlibm's constants): the first three carry 33
# significant bits, so ``n·_PIO2_k`` is exact for |n| <= 2**20 (|x| up to 1.6e6 rad).
_PIO2_1 = float.fromhex("0x1.921fb54400000p+0")
_PIO2_2 = float.fromhex("0x1.0b4611a600000p-34")
_PIO2_3 = float.fromhex("0x1.3198a2e000000p-69")
_PIO2_3T = float.fromhex("0x1.b839a252049c1p-104")
_INV_PIO2 = 0.6366197723675814  # 2/π
_TO_INT = 6755399441055744.0  # 1.5·2**52: (v + _TO_INT) − _TO_INT rounds v to an integer
#: Largest |x| (rad) for which :func:`sincos` is accurate to < 1 ulp (its reduction is exact).
SINCOS_EXACT_RANGE = 1.6e6
# fdlibm's __kernel_sin / __kernel_cos minimax coefficients on [−π/4, π/4].
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


# Not ``inline="always"``: Numba's IR inlining re-types the polynomial at every call site, and
# the RK4 step has twelve (9.2 CPU s to compile ``rk4_zoh_rows_scratch``, 1.7 s without); LLVM
# inlines this small function by itself, so the lanes still vectorize and the bits are the same.
@njit(cache=True, error_model="numpy")
def sincos(x):  # pragma: no cover - compiled
    """``(sin x, cos x)`` of a float ``x`` (rad), branch-free so that LLVM vectorizes it.

    ``x = n·π/2 + y`` with ``n`` the nearest integer and ``y = y0 + y1`` (|y0| <= π/4) by a
    compensated three-part Cody–Waite reduction, then fdlibm's kernel polynomials and the
    quadrant. Within 0.75 ulp of the exact value for ``|x| <= SINCOS_EXACT_RANGE``
    (``tests/test_dynamics.py``); beyond, the reduction loses about ``|x|·2⁻⁵³`` absolutely.
    NaN for NaN and ±inf; ``sincos(-0.0)`` is ``(0.0, 1.0)`` (the sign of a zero sine is not kept).
    """
    fn = (x * _INV_PIO2 + _TO_INT) - _TO_INT  # nearest integer to x / (π/2)
    r1 = x - fn * _PIO2_1  # exact
    w = fn * _PIO2_2  # exact
    r2 = r1 - w  # two-sum: r2 + e2 = r1 − w exactly
    bb = r2 - r1
    e2 = (r1 - (r2 - bb)) - (w + bb)
    w = fn * _PIO2_3  # exact
    r = r2 - w  # two-sum: r + e3 = r2 − w exactly
    bb = r - r2
    e3 = (r2 - (r - bb)) - (w + bb)
    y1 = (e2 + e3) - fn * _PIO2_3T
    y0 = r + y1  # the reduced argument as y0 + y1
    y1 = y1 - (y0 - r)
    z = y0 * y0
    v = z * y0
    rs = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    ks = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * _S1)
    zz = z * z
    rc = z * (_C1 + z * (_C2 + z * _C3)) + zz * zz * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w1 = 1.0 - hz
    kc = w1 + (((1.0 - w1) - hz) + (z * rc - y0 * y1))
    n = np.int64(fn) & 3  # quadrant
    odd = (n & 1) != 0
    s0 = kc if odd else ks
    c0 = ks if odd else kc
    s = -s0 if (n & 2) != 0 else s0
    c = -c0 if ((n + 1) & 2) != 0 else c0
    return s, c


@njit(cache=True, inline="always", error_model="numpy")
def dynamics_row(
    x6, x7, x8, phi, th, psi, p, q, r, T, tau_phi, tau_theta, tau_psi, m, Ix, Iy, Iz, g
):  # pragma: no cover - compiled
    """Eqs. (3.11)–(3.13) for one vehicle: the 12 derivatives ``ẋ`` as a tuple.

    Takes the velocities ``ẋ, ẏ, ż`` (m/s), ``φ, θ, ψ`` (rad), ``p, q, r`` (rad/s), the input
    ``[T, τφ, τθ, τψ]`` (N, N·m) and ``m, Ix, Iy, Iz, g`` (SI); the position does not enter.
    """
    sf, cf = sincos(phi)
    st, ct = sincos(th)
    sp, cp = sincos(psi)
    # Divisions are the slowest arithmetic here: one per evaluation (1/cos θ), and the
    # reciprocals of m, Ix, Iy, Iz, which are the same in every RK4 stage (computed once a step).
    sec = 1.0 / ct
    T_m = T * (1.0 / m)
    return (
        x6,
        x7,
        x8,
        # Euler rates, eq. (3.4).
        p + (q * sf + r * cf) * st * sec,
        q * cf - r * sf,
        (q * sf + r * cf) * sec,
        # Translational, eq. (3.1): thrust along the third column of R_IB.
        (cf * st * cp + sf * sp) * T_m,
        (cf * st * sp - sf * cp) * T_m,
        cf * ct * T_m - g,
        # Rotational, eq. (3.2) with a diagonal inertia.
        ((Iy - Iz) * q * r + tau_phi) * (1.0 / Ix),
        ((Iz - Ix) * p * r + tau_theta) * (1.0 / Iy),
        ((Ix - Iy) * p * q + tau_psi) * (1.0 / Iz),
    )


@njit(cache=True, error_model="numpy")
def dynamics_rows(x, u, m, Ix, Iy, Iz, g, out):  # pragma: no cover - compiled
    """Eqs. (3.11)–(3.13) for each row: ``out[k] = f(x[k]) + g(x[k]) u[k]``
    (:func:`dynamics_row`).

    x (N, 12), u (N, 4) and the per-row parameters m, Ix, Iy, Iz, g (N,) in SI units.
    """
    for k in range(x.shape[0]):
        d = dynamics_row(
            x[k, 6], x[k, 7], x[k, 8], x[k, 3], x[k, 4], x[k, 5], x[k, 9], x[k, 10], x[k, 11],
            u[k, 0], u[k, 1], u[k, 2], u[k, 3], m[k], Ix[k], Iy[k], Iz[k], g[k],
        )  # fmt: skip
        (out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4], out[k, 5],
         out[k, 6], out[k, 7], out[k, 8], out[k, 9], out[k, 10], out[k, 11]) = d  # fmt: skip


def param_rows(params: VehicleParams | VehicleBatch, n: int):
    """Per-row (m, Ix, Iy, Iz, g) arrays of length ``n`` for the compiled kernels."""
    out = []
    for name in ("m", "Ix", "Iy", "Iz", "g"):
        v = np.asarray(getattr(params, name), dtype=float)
        if v.ndim == 0:
            out.append(np.full(n, float(v)))
        elif v.shape == (n,):
            out.append(np.ascontiguousarray(v))
        else:
            raise ValueError(f"params.{name} has shape {v.shape}, expected () or ({n},)")
    return tuple(out)


def dynamics(x, u, params: VehicleParams | VehicleBatch) -> np.ndarray:
    """State derivative ``ẋ = f(x) + g(x) u`` of eqs. (3.11)–(3.13).

    Parameters
    ----------
    x : array_like, shape (12,) or (..., 12)
        State ``[x, y, z, φ, θ, ψ, ẋ, ẏ, ż, p, q, r]`` (m, rad, m/s, rad/s).
    u : array_like, shape (4,) or (..., 4)
        Input ``[T, τφ, τθ, τψ]`` (N, N·m); broadcast against the batch of ``x``.
    params : VehicleParams or VehicleBatch
        One vehicle for every row, or a :class:`VehicleBatch` whose size equals the batch size.

    Returns
    -------
    ndarray, shape of ``x``
        ``ẋ`` in SI units. Undefined (division by cos θ) at ``|θ| = π/2``.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape[-1:] != (12,):
        raise ValueError(f"x must have shape (..., 12), got {x.shape}")
    if u.shape[-1:] != (4,):
        raise ValueError(f"u must have shape (..., 4), got {u.shape}")
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    xb = np.ascontiguousarray(np.broadcast_to(x, batch + (12,)).reshape(-1, 12))
    ub = np.ascontiguousarray(np.broadcast_to(u, batch + (4,)).reshape(-1, 4))
    n = xb.shape[0]
    out = np.empty_like(xb)
    dynamics_rows(xb, ub, *param_rows(params, n), out)
    return out.reshape(batch + (12,))


refresh_stale_cache(globals(), [])
