"""RK4 with held input: analytic solutions, convergence order, substep validation, divergence."""

import dataclasses
import math

import numpy as np
import pytest
from numba import njit
from scipy.integrate import solve_ivp

from quadlab.model.dynamics import dynamics
from quadlab.model.params import VehicleParams, stack_params
from quadlab.sim import integrate
from quadlab.sim.integrate import (
    DIVERGENCE_CAUSES,
    DivergenceBounds,
    divergence_rows,
    integrate_zoh,
    substeps_per_period,
)

P = VehicleParams.ardrone2()


def test_free_fall_and_constant_thrust_match_the_parabola():
    # z̈ = T/m - g with level attitude; RK4 is exact on polynomials of degree <= 4.
    x0 = np.zeros((2, 12))
    x0[:, 2] = 10.0
    x0[:, 6] = 1.0  # vx, m/s
    x0[:, 8] = 2.0  # vz, m/s
    T = np.array([0.0, 1.5 * P.m * P.g])
    u = np.zeros((2, 4))
    u[:, 0] = T
    t = 1.3
    x = integrate_zoh(x0, u, P, dt=t, substep=0.001)
    a = T / P.m - P.g
    np.testing.assert_allclose(x[:, 2], 10.0 + 2.0 * t + 0.5 * a * t**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[:, 8], 2.0 + a * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[:, 0], 1.0 * t, rtol=0, atol=1e-12)
    assert np.all(x[:, [1, 3, 4, 5, 7, 9, 10, 11]] == 0.0)


def test_constant_torque_spin_up_per_vehicle_parameters():
    # From rest, a torque about one body axis alone: ω = τ t / I, angle = τ t² / (2 I).
    batch = stack_params([P, P.scaled(inertia_scale=2.0)])
    u = np.array([[0.0, 2e-3, 0.0, 0.0], [0.0, 0.0, 0.0, -3e-3]])
    t = 0.5
    x = integrate_zoh(np.zeros(12), u, batch, dt=t, substep=0.001)
    Ix, Iz = batch.Ix, batch.Iz
    assert x[0, 9] == pytest.approx(2e-3 * t / Ix[0], abs=1e-12)
    assert x[0, 3] == pytest.approx(2e-3 * t**2 / (2 * Ix[0]), abs=1e-12)
    assert x[1, 11] == pytest.approx(-3e-3 * t / Iz[1], abs=1e-12)
    assert x[1, 5] == pytest.approx(-3e-3 * t**2 / (2 * Iz[1]), abs=1e-12)


def _precession(t, p0, q0, r0, Ix, Iz):
    # Torque-free axisymmetric body (Ix = Iy): (p, q) rotate at Ω = (Iz - Ix) r0 / Ix.
    w = (Iz - Ix) * r0 / Ix
    return p0 * math.cos(w * t) - q0 * math.sin(w * t), p0 * math.sin(w * t) + q0 * math.cos(w * t)


def _observed_order(errors):
    return [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]


def test_torque_free_precession_and_fourth_order_convergence():
    sym = dataclasses.replace(P, Iy=P.Ix)
    x0 = np.zeros(12)
    x0[9:] = (1.0, -0.5, 10.0)
    t = 2.0
    w = (sym.Iz - sym.Ix) * 10.0 / sym.Ix
    p_ref, q_ref = _precession(t, 1.0, -0.5, 10.0, sym.Ix, sym.Iz)
    errors = []
    for h in (0.02, 0.01, 0.005):
        x = integrate_zoh(x0, np.zeros(4), sym, dt=t, substep=h)
        assert x[11] == pytest.approx(10.0, abs=1e-12)  # r is constant
        # With r constant, p + i q obeys the linear ODE ż = iΩz, on which n RK4 steps multiply
        # by R(iΩh)^n, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24: the scheme itself, checked exactly.
        zh = 1j * w * h
        rk4 = (1 + zh + zh**2 / 2 + zh**3 / 6 + zh**4 / 24) ** round(t / h) * complex(1.0, -0.5)
        assert abs(complex(x[9], x[10]) - rk4) < 1e-12
        errors.append(math.hypot(x[9] - p_ref, x[10] - q_ref))
    for order in _observed_order(errors):
        assert 3.8 < order < 4.2


def test_full_model_converges_at_fourth_order_to_an_independent_solver():
    # Tilted, spinning, thrusting: every term of (3.11)-(3.13) is active.
    x0 = np.array([0.0, 0.0, 1.0, 0.3, -0.2, 0.5, 1.0, -1.0, 0.5, 2.0, -1.5, 3.0])
    u = np.array([1.2 * P.m * P.g, 1e-3, -2e-3, 5e-4])
    t = 1.0
    ref = solve_ivp(
        lambda _t, x: dynamics(x, u, P), (0.0, t), x0, method="DOP853", rtol=1e-13, atol=1e-13
    ).y[:, -1]
    errors = [
        np.max(np.abs(integrate_zoh(x0, u, P, dt=t, substep=h) - ref)) for h in (0.02, 0.01, 0.005)
    ]
    for order in _observed_order(errors):
        assert 3.7 < order < 4.3
    # At the default 1 ms substep the error over 1 s is far below anything a study resolves.
    assert np.max(np.abs(integrate_zoh(x0, u, P, dt=t, substep=0.001) - ref)) < 1e-8


def test_substeps_per_period():
    assert substeps_per_period(0.01, 0.001) == 10
    assert substeps_per_period(0.02, 0.004) == 5
    assert substeps_per_period(0.01, 0.01) == 1
    with pytest.raises(ValueError, match="integer multiple of the RK4 substep"):
        substeps_per_period(0.01, 0.003)
    with pytest.raises(ValueError, match="integer multiple"):
        substeps_per_period(0.001, 0.01)
    with pytest.raises(ValueError, match="substep must be a finite number of seconds > 0"):
        substeps_per_period(0.01, -0.001)
    with pytest.raises(ValueError, match="dt must be a finite"):
        substeps_per_period(math.nan, 0.001)


def test_divergence_codes():
    x = np.zeros((6, 12))
    x[1, 4] = np.nan
    x[2, 1] = -2e3
    x[3, 8] = 1.5e3
    x[4, 10] = 2e3
    x[5, 0] = 999.0  # inside the bound
    code = np.full(6, -1)
    n_bad = divergence_rows(x, 1e3, 1e3, 1e3, code)
    assert n_bad == 4
    assert [DIVERGENCE_CAUSES[c] for c in code] == [
        "",
        "state-nonfinite",
        "position-bound",
        "velocity-bound",
        "rate-bound",
        "",
    ]


def test_divergence_bounds_validate():
    with pytest.raises(ValueError, match="rate_rad_s must be > 0"):
        DivergenceBounds(rate_rad_s=0.0)
    with pytest.raises(ValueError, match="position_m"):
        DivergenceBounds(position_m=math.nan)


def test_integrate_zoh_shapes():
    x = integrate_zoh(np.zeros(12), np.array([P.m * P.g, 0, 0, 0]), P)
    assert x.shape == (12,)
    np.testing.assert_allclose(x, 0.0, atol=1e-15)  # hover is an equilibrium
    with pytest.raises(ValueError, match=r"x must have shape \(12,\) or \(N, 12\)"):
        integrate_zoh(np.zeros(11), np.zeros(4), P)


def test_compiled_kernels_run_the_current_model(monkeypatch):
    assert integrate.kernels_match_model()

    # The check must notice a model that differs from the one compiled into the kernels
    # (what a stale Numba cache would hold after an edit of dynamics_rows).
    original = integrate.dynamics_rows

    @njit
    def other_model(x, u, m, Ix, Iy, Iz, g, out):
        original(x, u, m, Ix, Iy, Iz, g, out)
        out[:, 8] += 1e-3

    monkeypatch.setattr(integrate, "dynamics_rows", other_model)
    assert not integrate.kernels_match_model()
