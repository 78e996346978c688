"""References: values, switching on sample instants, batch shapes and validation."""

import math

import numpy as np
import pytest

from quadlab.sim.references import (
    AxisReference,
    Constant,
    PerVehicle,
    Ramp,
    Step,
    Waypoints,
    robustness_reference,
    sample_reference,
    step_reference,
)


def test_scalar_signals():
    s = Step(amplitude=-2.0, t_step=1.0, initial=5.0)
    assert (s(0.5), s(1.0), s(7.0)) == (5.0, 3.0, 3.0)
    r = Ramp(slope=0.1, t_start=2.0, initial=1.0)
    assert (r(0.0), r(2.0)) == (1.0, 1.0)
    assert r(12.0) == pytest.approx(2.0)
    assert Constant(4.0)(123.0) == 4.0
    with pytest.raises(ValueError, match="Step.amplitude must be finite"):
        Step(math.inf)


def test_step_switches_on_the_sample_despite_rounding():
    # With dt = 0.03 s the computed time of sample 11, 11*0.03, falls one ulp below 0.33.
    dt, k = 0.03, 11
    assert k * dt < 0.33
    s = Step(1.0, t_step=0.33)
    assert s(k * dt) == 1.0
    assert s((k - 1) * dt) == 0.0


def test_section_7_2_reference():
    ref = robustness_reference()
    np.testing.assert_array_equal(ref(0.0), [3.0, 3.0, 3.0, 0.0])
    np.testing.assert_allclose(ref(20.0), [3.0, 3.0, 3.0, 2.0])
    delayed = robustness_reference(step_m=1.0, yaw_rate_rad_s=-0.5, t_step=1.0)
    np.testing.assert_array_equal(delayed(0.5), [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(delayed(3.0), [1.0, 1.0, 1.0, -1.0])


def test_axis_and_step_reference():
    ref = AxisReference(x=Step(1.0, 0.5), y=2.0, z=Ramp(1.0), psi=lambda t: 0.1 * t**2)
    np.testing.assert_allclose(ref(1.0), [1.0, 2.0, 1.0, 0.1])
    s = step_reference([1.0, 2.0, 3.0, 0.5], t_step=1.0, initial=[0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(s(0.0), [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(s(1.0), [1.0, 2.0, 3.0, 0.5])
    with pytest.raises(ValueError, match=r"\[x, y, z, psi\]"):
        step_reference([1.0, 2.0])


def test_waypoints_hold_and_linear():
    times = [1.0, 3.0]
    pts = [[0.0, 0.0, 1.0, 0.0], [2.0, -2.0, 3.0, 1.0]]
    hold = Waypoints(times, pts)
    np.testing.assert_array_equal(hold(0.0), pts[0])
    np.testing.assert_array_equal(hold(2.9), pts[0])
    np.testing.assert_array_equal(hold(3.0), pts[1])
    lin = Waypoints(times, pts, interpolation="linear")
    np.testing.assert_allclose(lin(2.0), [1.0, -1.0, 2.0, 0.5])
    np.testing.assert_allclose(lin(10.0), pts[1])
    with pytest.raises(ValueError, match="strictly increasing"):
        Waypoints([1.0, 1.0], pts)
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        Waypoints(times, [[0.0, 0.0, 0.0]] * 2)
    with pytest.raises(ValueError, match="'hold' or 'linear'"):
        Waypoints(times, pts, interpolation="cubic")


def test_sample_reference_shapes_and_errors():
    t = np.arange(5) * 0.1
    out = sample_reference(robustness_reference(), t, 3)
    assert out.shape == (5, 3, 4)
    assert not out.flags.writeable
    per = PerVehicle((step_reference([1, 0, 0, 0]), step_reference([0, 2, 0, 0])))
    out = sample_reference(per, t, 2)
    np.testing.assert_array_equal(out[:, 1, 1], 2.0)
    with pytest.raises(ValueError, match=r"shape \(4,\) or \(3, 4\)"):
        sample_reference(per, t, 3)
    with pytest.raises(
        ValueError, match=r"not finite at t=0.3 s \(sample 3\): vehicle 0, z_ref = nan"
    ):
        sample_reference(lambda s: [0, 0, np.nan if s > 0.25 else 0, 0], t, 1)
    with pytest.raises(TypeError, match="callable"):
        sample_reference(np.zeros(4), t, 1)
