"""Step metrics against hand-computed values, an analytic second-order response, and
python-control's ``step_info``."""

import math

import control
import numpy as np
import pytest

from quadlab.analysis.step_metrics import step_metrics

# A hand-made response sampled at 1 s: rises, overshoots to 1.2, settles from sample 4 on.
T_HAND = np.arange(6.0)
Y_HAND = np.array([0.0, 0.5, 1.2, 0.9, 1.01, 1.0])


def test_hand_computed_values():
    m = step_metrics(T_HAND, Y_HAND, target=1.0)
    assert m.overshoot_percent == pytest.approx(20.0)
    # Outside the 2 % band at samples 0..3 (|0.9 - 1| = 0.1), inside from 4 on.
    assert m.settling_time_s == 4.0
    # s >= 0.1 first at sample 1, s >= 0.9 first at sample 2.
    assert m.rise_time_s == 1.0
    assert m.peak_time_s == 2.0
    assert m.steady_state_error == 0.0
    assert m.final_value == 1.0


def test_negative_step_from_nonzero_level_mirrors_the_positive_one():
    # From 3 m down to 1 m: y = 3 - 2 * Y_HAND has the same normalized shape.
    m = step_metrics(T_HAND, 3.0 - 2.0 * Y_HAND, target=1.0)
    assert m.overshoot_percent == pytest.approx(20.0)
    assert (m.settling_time_s, m.rise_time_s, m.peak_time_s) == (4.0, 1.0, 2.0)


def test_steady_state_error_has_units_and_sign():
    y = np.array([0.0, 1.0, 2.0, 2.9, 2.95, 2.95])
    m = step_metrics(np.arange(6.0), y, target=3.0)
    assert m.steady_state_error == pytest.approx(0.05)
    assert m.overshoot_percent == 0.0
    # |2.95/3 - 1| = 1.7 % < 2 %: settled from sample 4.
    assert m.settling_time_s == 4.0


def test_never_settling_is_inf():
    t = np.linspace(0.0, 10.0, 1001)
    y = 1.0 - np.cos(3.0 * t)  # undamped oscillation about the target
    m = step_metrics(t, y, target=1.0)
    assert m.settling_time_s == math.inf
    assert m.overshoot_percent == pytest.approx(100.0, rel=1e-3)


def test_never_reaching_90_percent_gives_infinite_rise_time():
    t = np.arange(5.0)
    m = step_metrics(t, np.array([0.0, 0.2, 0.5, 0.6, 0.6]), target=1.0)
    assert m.rise_time_s == math.inf
    assert m.settling_time_s == math.inf
    assert m.steady_state_error == pytest.approx(0.4)


def test_zero_amplitude_is_an_error():
    with pytest.raises(ValueError, match="step amplitude target - initial is 0.0"):
        step_metrics(T_HAND, np.ones(6), target=1.0)
    with pytest.raises(ValueError, match="response 1"):
        step_metrics(T_HAND, np.stack([Y_HAND, np.zeros(6)]), target=[1.0, 0.0])


def test_bad_inputs_are_errors():
    with pytest.raises(ValueError, match="not finite"):
        step_metrics(T_HAND, np.where(T_HAND == 3, np.nan, Y_HAND), target=1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        step_metrics(T_HAND[::-1], Y_HAND, target=1.0)
    with pytest.raises(ValueError, match="time last"):
        step_metrics(T_HAND, Y_HAND[:5], target=1.0)


def test_step_instant_and_explicit_initial():
    # The same response delayed by 2 s behind a flat start: times are measured from the step.
    t = np.arange(8.0)
    y = np.concatenate([[0.0, 0.0], Y_HAND])
    m = step_metrics(t, y, target=1.0, t_step=2.0)
    assert (m.settling_time_s, m.rise_time_s, m.peak_time_s) == (4.0, 1.0, 2.0)
    m2 = step_metrics(t, y + 5.0, target=6.0, initial=5.0, t_step=2.0)
    assert m2.overshoot_percent == pytest.approx(20.0)


def _second_order(wn, zeta, t):
    wd = wn * math.sqrt(1.0 - zeta**2)
    phase = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * t) * np.sin(wd * t + phase) / math.sqrt(1.0 - zeta**2)


@pytest.mark.parametrize("zeta", [0.3, 0.7])
def test_second_order_matches_analytic_overshoot_and_step_info(zeta):
    wn = 2.0
    t = np.linspace(0.0, 15.0, 15001)
    y = _second_order(wn, zeta, t)
    m = step_metrics(t, y, target=1.0)
    # Analytic peak overshoot of a standard second-order system.
    assert m.overshoot_percent == pytest.approx(
        100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1e-4
    )
    assert m.peak_time_s == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=1e-3)
    ref = control.step_info(y, T=t, yfinal=1.0)
    assert m.settling_time_s == ref["SettlingTime"]
    assert m.rise_time_s == pytest.approx(ref["RiseTime"], abs=1e-12)
    assert m.overshoot_percent == pytest.approx(ref["Overshoot"], abs=1e-9)
    # And on the same system simulated by python-control itself.
    sys = control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2])
    resp = control.step_response(sys, T=t)
    ref2 = control.step_info(sys, T=t)
    m2 = step_metrics(resp.time, resp.outputs, target=1.0)
    assert m2.settling_time_s == pytest.approx(ref2["SettlingTime"], abs=2e-3)
    assert m2.overshoot_percent == pytest.approx(ref2["Overshoot"], abs=1e-4)


def test_batched_equals_one_by_one():
    t = np.linspace(0.0, 15.0, 3001)
    ys = np.stack([3.0 * _second_order(2.0, z, t) for z in (0.3, 0.5, 0.9)])
    targets = np.array([3.0, 3.0, 3.0])
    batch = step_metrics(t, ys, target=targets)
    assert batch.settling_time_s.shape == (3,)
    for i in range(3):
        one = step_metrics(t, ys[i], target=3.0)
        assert batch.overshoot_percent[i] == one.overshoot_percent
        assert batch.settling_time_s[i] == one.settling_time_s
        assert batch.rise_time_s[i] == one.rise_time_s
        assert batch.steady_state_error[i] == one.steady_state_error
    # A better-damped response overshoots less.
    assert np.all(np.diff(batch.overshoot_percent) < 0.0)
