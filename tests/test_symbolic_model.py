"""The SymPy model of eqs. (3.11)–(3.13) against the numerical dynamics kernel."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from quadlab.model.dynamics import dynamics
from quadlab.model.params import VehicleParams
from quadlab.model.rotations import R_IB, euler_rate_matrix
from quadlab.model.symbolic import (
    PARAM_NAMES,
    quadrotor_model,
    thrust_direction,
)
from quadlab.model.symbolic import euler_rate_matrix as euler_rate_matrix_sym


def _random_states(rng, n):
    return np.column_stack(
        [
            rng.uniform(-10, 10, (n, 3)),
            rng.uniform(-1.4, 1.4, (n, 2)),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-5, 5, (n, 3)),
            rng.uniform(-4, 4, (n, 3)),
        ]
    )


@pytest.fixture(scope="module")
def model():
    return quadrotor_model()


@pytest.fixture(scope="module")
def xdot_fn(model):
    args = [*model.x, *model.u, *(model.params[k] for k in PARAM_NAMES)]
    return sp.lambdify(args, model.xdot, "numpy", cse=True)


def test_model_equals_numerical_dynamics(model, xdot_fn):
    rng = np.random.default_rng(31)
    n = 300
    x = _random_states(rng, n)
    u = np.column_stack([rng.uniform(0, 12, n), rng.uniform(-0.3, 0.3, (n, 3))])
    # A different vehicle per draw so every parameter symbol is exercised.
    vehicles = [
        VehicleParams.ardrone2().scaled(rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0))
        for _ in range(20)
    ]
    for k, veh in enumerate(vehicles):
        rows = slice(k * 15, (k + 1) * 15)
        pars = [getattr(veh, name) for name in PARAM_NAMES]
        sym = np.array(xdot_fn(*x[rows].T, *u[rows].T, *pars), dtype=float)[:, 0, :].T
        num = dynamics(x[rows], u[rows], veh)
        scale = np.maximum(1.0, np.abs(num))
        assert np.all(np.abs(sym - num) <= 1e-12 * scale)


def test_model_structure(model):
    # f has no input; g is the input matrix with thrust in the velocity rows only (3.13).
    assert not (model.f.free_symbols & set(model.u))
    assert model.g.shape == (12, 4)
    assert model.g[:6, :] == sp.zeros(6, 4)
    assert model.g[6:9, 1:] == sp.zeros(3, 3)
    assert model.g[9:, 0] == sp.zeros(3, 1)
    m, Ix, Iy, Iz = (model.params[k] for k in ("m", "Ix", "Iy", "Iz"))
    assert model.g[9:, 1:] == sp.diag(1 / Ix, 1 / Iy, 1 / Iz)
    # Thrust direction is a unit vector (third column of a rotation), divided by m.
    r3 = model.g[6:9, 0] * m
    assert sp.simplify(r3.dot(r3)) == 1
    assert all(s.is_positive for s in model.params.values())


def test_sym_lookup(model):
    assert model.sym("theta") == model.x[4]
    assert model.sym("tau_psi") == model.u[3]
    assert model.sym("Iz") == model.params["Iz"]
    with pytest.raises(KeyError, match="no symbol 'omega'"):
        model.sym("omega")


def test_kinematic_pieces_match_rotations_module():
    rng = np.random.default_rng(5)
    phi, theta, psi = sp.symbols("phi theta psi", real=True)
    T_fn = sp.lambdify((phi, theta), euler_rate_matrix_sym(phi, theta), "numpy")
    r3_fn = sp.lambdify((phi, theta, psi), thrust_direction(phi, theta, psi), "numpy")
    for eta in rng.uniform([-1.4, -1.4, -np.pi], [1.4, 1.4, np.pi], (50, 3)):
        np.testing.assert_allclose(T_fn(eta[0], eta[1]), euler_rate_matrix(eta), rtol=1e-13)
        np.testing.assert_allclose(r3_fn(*eta)[:, 0], R_IB(eta)[:, 2], rtol=1e-13, atol=1e-15)
