"""Every architecture on the nonlinear model: hover, steps, protocol, bad input."""

import numpy as np
import pytest

from quadlab.constants import ARCHITECTURES
from quadlab.control.base import Controller, StateEstimate
from quadlab.control.factory import make_controller
from quadlab.model import VehicleParams
from quadlab.sim.references import step_reference
from quadlab.sim.simulate import simulate

P = VehicleParams.ardrone2()


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_conforms_to_the_controller_protocol(arch):
    c = make_controller(arch, P)
    assert isinstance(c, Controller)
    assert c.name == arch and c.dt == 0.01


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_holds_hover_exactly(arch):
    x0 = np.zeros(12)
    x0[2] = 1.0
    res = simulate(make_controller(arch, P), P, step_reference([0, 0, 1.0, 0]), 3.0, x0)
    assert not res.diverged.any()
    np.testing.assert_allclose(res.states[0, -1, :3], [0, 0, 1.0], atol=1e-6)
    np.testing.assert_allclose(res.u_applied[0, -1], [P.m * P.g, 0, 0, 0], atol=1e-6)


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_follows_a_combined_step(arch):
    res = simulate(make_controller(arch, P), P, step_reference([0.5, -0.5, 1.0, 0.3]), 15.0)
    assert not res.diverged.any()
    tol = 0.05 if arch == "fl-static-noint" else 0.01
    np.testing.assert_allclose(res.states[0, -1, [0, 1, 2, 5]], [0.5, -0.5, 1.0, 0.3], atol=tol)


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_non_finite_estimate_or_reference_is_an_error(arch):
    c = make_controller(arch, P)
    x = np.zeros((2, 12))
    c.reset(StateEstimate(x), np.zeros((2, 4)))
    bad = x.copy()
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"state estimate is not finite for vehicle\(s\) \[1\]"):
        c.step(0.0, StateEstimate(bad), np.zeros((2, 4)))
    ref = np.zeros((2, 4))
    ref[0, 2] = np.inf
    with pytest.raises(ValueError, match=r"reference is not finite for vehicle\(s\) \[0\]"):
        c.step(0.0, StateEstimate(x), ref)


def test_unknown_architecture():
    with pytest.raises(ValueError, match="unknown architecture 'pid'"):
        make_controller("pid", P)


def test_batch_of_controllers_equals_single_runs():
    refs = np.array([[1.0, 0, 0, 0], [0, 1.0, 0.5, 0.2]])

    def reference(t):
        return refs

    batch = simulate(make_controller("lqr-cascade", P), P, reference, 2.0, x0=np.zeros((2, 12)))
    for k in range(2):
        single = simulate(make_controller("lqr-cascade", P), P, step_reference(refs[k]), 2.0)
        np.testing.assert_allclose(batch.states[k], single.states[0], rtol=0, atol=1e-12)
