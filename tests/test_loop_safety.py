"""Issue item 5 in the closed loop: singularity fallback, saturation, non-finite input."""

import numpy as np
import pytest

from quadlab.control.factory import make_controller
from quadlab.control.fl_controllers import ANGLE_LIMIT_RAD
from quadlab.model import VehicleParams
from quadlab.sim.references import step_reference
from quadlab.sim.simulate import simulate

P = VehicleParams.ardrone2()


@pytest.mark.parametrize("arch", ["fl-static", "fl-dynamic", "fl-cascade"])
def test_fl_controllers_fall_back_near_the_singularity_and_recover(arch):
    x0 = np.zeros((2, 12))
    x0[:, 2] = 5.0
    x0[0, 3] = np.deg2rad(85.0)  # vehicle 0 starts rolled past the safe domain
    x0[1, 4] = np.deg2rad(10.0)  # vehicle 1 is inside it
    res = simulate(make_controller(arch, P), P, step_reference([0, 0, 5.0, 0]), 4.0, x0)
    flag = res.controller_flags["fl_fallback"]
    assert flag[0, 0] and not flag[1].any()
    assert not flag[0, -1]  # levelled out and back under the linearizing law
    assert np.all(np.isfinite(res.states)) and np.all(np.isfinite(res.u_commanded))
    assert np.all(np.abs(res.states[0, flag[0].argmin():, 3]) <= ANGLE_LIMIT_RAD)
    assert not res.diverged.any()


def test_saturation_acts_in_the_loop():
    res = simulate(make_controller("lqr-single", P), P, step_reference([0, 0, 30.0, 0]), 2.0)
    sat = res.saturated[0].any(axis=1)
    assert sat.any()
    k = int(np.argmax(sat))
    # What the rotors produce differs from the command exactly where they saturate.
    assert res.u_commanded[0, k, 0] > res.u_applied[0, k, 0]
    assert np.all((res.pwm_percent >= 0) & (res.pwm_percent <= 100))
    np.testing.assert_allclose(res.u_commanded[0, ~sat], res.u_applied[0, ~sat], atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"x0": np.full(12, np.nan)}, "x0"),
        ({"reference": lambda t: np.array([0, 0, np.nan, 0])}, "reference"),
    ],
)
def test_non_finite_input_is_an_error_naming_it(kwargs, match):
    args = {"reference": step_reference([0, 0, 1.0, 0]), **kwargs}
    with pytest.raises(ValueError, match=match):
        simulate(make_controller("fl-static", P), P, t_final=1.0, **args)


def test_non_finite_parameter_is_an_error():
    from quadlab.model.params import ParameterError

    with pytest.raises(ParameterError, match="m must be finite"):
        VehicleParams.from_mapping({"m": float("nan")})
