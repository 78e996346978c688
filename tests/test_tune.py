"""Automatic tuning (quadlab.studies.tune): Bryson's rule, noise sensitivity, the search."""

import json
import math
import tomllib

import numpy as np
import pytest
import scipy.linalg
from typer.testing import CliRunner

from quadlab.analysis.sampled_loop import noise_sensitivity, noise_std
from quadlab.cli import app
from quadlab.constants import DEFAULT_DT
from quadlab.control.bryson import actuator_margins
from quadlab.control.designs import SUBSYSTEMS, design_architecture, weights_from_config
from quadlab.executor import ExecutionConfig
from quadlab.model.actuation import actuate
from quadlab.model.params import VehicleParams
from quadlab.sensors.defaults import GYRO_VARIANCE, MOCAP_POSITION_VARIANCE
from quadlab.studies.step import STEP_SPECS, run_step_case
from quadlab.studies.tune import (
    CANDIDATES_PER_UNIT,
    bryson_limits,
    bryson_weights,
    evaluate_candidates,
    run_tune,
    tunable_subsystems,
)

P = VehicleParams.ardrone2()
G = P.g
TAU_POS = 6.0 / 4  # s: a quarter of the 6 s position settling limit
# Small searches that still find feasible designs: 4 generations of 16 (2-4 s each).
FAST = {"generations": 4, "population": 16, "seed": 0}
CASES = [
    ("lqr-cascade", "height"),
    ("lqr-cascade", "x"),
    ("fl-static", "height"),
    ("fl-static", "x"),
]
CHANNEL = {"height": 0, "x": 2}


@pytest.fixture(scope="module")
def tuned():
    return {case: run_tune(*case, **FAST) for case in CASES}


# --- Bryson's rule ----------------------------------------------------------------------------


def test_actuator_margins_are_where_the_first_rotor_saturates():
    margins = actuator_margins(P)
    np.testing.assert_allclose(margins, [3.8863, 0.43293, 0.48233, 0.13557], rtol=1e-4)
    u_hover = np.array([P.m * P.g, 0.0, 0.0, 0.0])
    for j, d in enumerate(margins):
        e = np.eye(4)[j]
        for sign in (1.0, -1.0):
            assert not actuate(u_hover + sign * d * (1 - 1e-9) * e, P).saturated.any()
        # The margin is the nearer of the two directions: one of them saturates just beyond it.
        beyond = [actuate(u_hover + s * d * (1 + 1e-6) * e, P).saturated.any() for s in (1, -1)]
        assert any(beyond)


def test_bryson_height_from_the_criteria_and_the_thrust_margin():
    lim = bryson_limits("lqr-cascade", "height")
    assert lim.states == ("z", "vz", "int_z")
    np.testing.assert_allclose(lim.x_max, [1.0, 1.0 / TAU_POS, TAU_POS])
    Q, R = bryson_weights("lqr-cascade", "height")
    np.testing.assert_allclose(Q, [1.0, TAU_POS**2, 1.0 / TAU_POS**2])  # (4.16)
    np.testing.assert_allclose(R, [1.0 / actuator_margins(P)[0] ** 2])  # (4.17)
    # fl-static's virtual input v = z̈: the same margin as an acceleration.
    _, R_fl = bryson_weights("fl-static", "height")
    np.testing.assert_allclose(R_fl, [(P.m / actuator_margins(P)[0]) ** 2])


def test_bryson_reads_derivative_order_and_gain_off_the_model():
    # lqr-single x (3.39): θ = ẍ/g, θ̇ = x⃛/g, so x_max(θ) = A/(τ² g).
    Q, R = bryson_weights("lqr-single", "x")
    t = TAU_POS
    np.testing.assert_allclose(Q, [1.0, t**2, (t**2 * G) ** 2, (t**3 * G) ** 2, 1 / t**2])
    np.testing.assert_allclose(R, [1.0 / actuator_margins(P)[2] ** 2])
    # fl-dynamic height: chain of four, input z⁽⁴⁾ with no actuator of its own: A/τ⁴.
    Q, R = bryson_weights("fl-dynamic", "height")
    np.testing.assert_allclose(Q, [1.0, t**2, t**4, t**6, 1 / t**2])
    np.testing.assert_allclose(R, [t**8])
    # fl-static roll: 0.1 rad step, 1 s limit; v = φ̈ from the roll-moment margin.
    Q, R = bryson_weights("fl-static", "roll")
    ta = 0.25
    np.testing.assert_allclose(Q, [1 / 0.1**2, (ta / 0.1) ** 2, 1 / (0.1 * ta) ** 2])
    np.testing.assert_allclose(R, [(P.Ix / actuator_margins(P)[1]) ** 2])
    # Outer loops command at most the inner loop's verified 0.1 rad step.
    assert bryson_weights("lqr-cascade", "x")[1] == pytest.approx([100.0])


# --- noise sensitivity ------------------------------------------------------------------------


def test_noise_std_comes_from_the_sensor_tables():
    sz = math.sqrt(MOCAP_POSITION_VARIANCE[2])
    np.testing.assert_allclose(noise_std(["z", "vz"]), [sz, math.sqrt(2) * sz / DEFAULT_DT])
    np.testing.assert_allclose(noise_std(["dphi"]), [math.sqrt(GYRO_VARIANCE[0])])
    with pytest.raises(ValueError, match=r"no measurement-noise level for state\(s\) \['w'\]"):
        noise_std(["w"])


def _impulse_h2(base, K, sigma, integral, dt=DEFAULT_DT, steps=6000):
    """Sum of squared impulse responses of the controller recursion itself (independent)."""
    A, B, C = (np.asarray(M) for M in (base.A, base.B, base.C))
    n = A.shape[0]
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
    Ad, Bd = M[:n, :n], M[:n, n:]
    K = np.asarray(K)[0]
    total = 0.0
    for i in range(n):
        x, zeta = np.zeros(n), 0.0
        for k in range(steps):
            xm = x + (sigma[i] * np.eye(n)[i] if k == 0 else 0.0)
            if integral:
                zeta = zeta - dt * (C[0] @ xm)  # backward rule, reference 0
                u = -(K[:n] @ xm) - K[n] * zeta
            else:
                u = -(K @ xm)
            total += u * u
            x = Ad @ x + Bd[:, 0] * u
    return math.sqrt(total)


@pytest.mark.parametrize(
    ("arch", "sub", "integral"),
    [
        ("lqr-cascade", "height", True),
        ("fl-static", "x", True),
        ("fl-static-noint", "height", False),
    ],
)
def test_noise_sensitivity_is_the_h2_norm_of_the_sampled_loop(arch, sub, integral):
    spec = next(s for s in SUBSYSTEMS[arch] if s.name == sub)
    base = spec.model(P)
    K = design_architecture(arch, P)[sub].K
    sigma = noise_std(base.state_labels)
    got = noise_sensitivity(base, K, sigma, integral=integral)
    assert got == pytest.approx(_impulse_h2(base, K, sigma, integral), rel=1e-8)
    # Channel by channel too (the velocity noise dominates the sum above).
    for e in np.eye(sigma.size):
        one = noise_sensitivity(base, K, e, integral=integral)
        assert one == pytest.approx(_impulse_h2(base, K, e, integral), rel=1e-8)
    # Twice the noise, twice the RMS input.
    assert noise_sensitivity(base, K, 2 * sigma, integral=integral) == pytest.approx(2 * got)
    # A gain that destabilizes the sampled loop has no finite H2 norm.
    assert noise_sensitivity(base, -K, sigma, integral=integral) == math.inf


# --- judging a step ----------------------------------------------------------------------------


# --- the search --------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=["/".join(c) for c in CASES])
def test_tuned_design_meets_the_criteria_on_the_nonlinear_loop(tuned, case):
    arch, sub = case
    r = tuned[case]
    assert r.best.meets_criteria and r.best.feasible
    # Independently, one vehicle through run_step_case with the tuned weights.
    weights = {sub: {"Q": list(r.best.Q), "R": list(r.best.R)}}
    m, res = run_step_case(arch, STEP_SPECS[sub], P, weights=weights)
    assert m.meets_criteria
    assert m.settling_time_s < 0.95 * 6.0 and m.overshoot_percent < 0.95 * 2.0  # the margin
    t = r.best.values
    assert t.settling_time_s == m.settling_time_s
    assert t.overshoot_percent == pytest.approx(m.overshoot_percent, rel=1e-12, abs=1e-12)
    assert t.steady_state_error == pytest.approx(m.steady_state_error, rel=1e-12)
    du = res.u_applied[0, :, CHANNEL[sub]] - (P.m * P.g if sub == "height" else 0.0)
    assert t.effort == pytest.approx(math.sqrt(np.mean(du**2)), rel=1e-12)
    np.testing.assert_array_equal(t.K, design_architecture(arch, P, weights=weights)[sub].K)
    # Bryson's point is where the search started: generation 0, candidate 0.
    np.testing.assert_allclose(r.bryson.Q, bryson_weights(arch, sub)[0], rtol=5e-4)


@pytest.mark.parametrize("case", CASES, ids=["/".join(c) for c in CASES])
def test_thesis_side_equals_run_step_case(tuned, case):
    arch, sub = case
    th = tuned[case].thesis
    m, res = run_step_case(arch, STEP_SPECS[sub], P)
    assert th.values.meets_criteria == m.meets_criteria
    assert th.values.settling_time_s == m.settling_time_s
    assert th.values.overshoot_percent == pytest.approx(m.overshoot_percent, abs=1e-12)
    assert th.values.steady_state_error == pytest.approx(m.steady_state_error, rel=1e-12)
    du = res.u_applied[0, :, CHANNEL[sub]] - (P.m * P.g if sub == "height" else 0.0)
    assert th.values.effort == pytest.approx(math.sqrt(np.mean(du**2)), rel=1e-12)
    d = design_architecture(arch, P)[sub]
    np.testing.assert_array_equal(th.values.K, d.K)
    assert th.cost == pytest.approx(1.0)
    assert list(th.Q) == list(d.spec.Q) and list(th.R) == list(d.spec.R)


def test_toml_round_trips_through_the_design_config(tuned, tmp_path):
    for (arch, sub), r in tuned.items():
        text = r.to_toml()
        w = weights_from_config(tomllib.loads(text))
        assert w == {arch: {sub: {"Q": list(r.best.Q), "R": list(r.best.R)}}}
        d = design_architecture(arch, P, weights=w[arch])[sub]
        np.testing.assert_array_equal(d.K, r.best.values.K)
        eig = [[z.real, z.imag] for z in d.eigenvalues]
        np.testing.assert_allclose(eig, r.best.values.eigenvalues, rtol=0, atol=1e-15)
    # ... and through the command line itself.
    arch, sub = CASES[1]
    f = tmp_path / "tuned.toml"
    f.write_text(tuned[(arch, sub)].to_toml())
    res = CliRunner().invoke(app, ["design", "-a", arch, "--config", str(f), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)["architectures"][arch]["subsystems"][sub]
    assert out["weights_overridden"]
    np.testing.assert_array_equal(out["K"], tuned[(arch, sub)].best.values.K)


def test_result_dict_reports_all_three_designs(tuned):
    r = tuned[("lqr-cascade", "height")]
    d = r.to_dict()
    json.dumps(d, allow_nan=False)  # strict JSON
    assert d["evaluations"] == 4 * 16 and len(d["history"]) == 4 and d["seed"] == 0
    assert d["states"] == ["z", "vz", "int_z"]
    for side in ("tuned", "thesis", "bryson"):
        for key in (
            "Q", "R", "K", "eigenvalues", "overshoot_percent", "settling_time_s",
            "steady_state_error", "effort", "noise_sensitivity", "cost", "meets_criteria",
        ):  # fmt: skip
            assert key in d[side], (side, key)
    assert d["bryson"]["limits"]["u_reason"].startswith("collective thrust margin")
    assert d["thesis"]["Q"] == [5.0, 1.0, 3.0] and d["thesis"]["cost"] == pytest.approx(1.0)
    # The best-so-far never gets worse over the generations.
    costs = [h["best_cost"] for h in d["history"] if h["best_feasible"]]
    assert costs == sorted(costs, reverse=True)
    assert d["tuned"]["cost"] == costs[-1]


def test_same_seed_same_result_and_the_seed_matters():
    a = run_tune("lqr-cascade", "height", generations=2, population=8, seed=3)
    b = run_tune("lqr-cascade", "height", generations=2, population=8, seed=3)
    c = run_tune("lqr-cascade", "height", generations=2, population=8, seed=4)
    assert a.to_dict() == b.to_dict() and a.to_toml() == b.to_toml()
    assert a.to_dict()["tuned"]["Q"] != c.to_dict()["tuned"]["Q"]


def test_same_result_in_process_and_on_a_two_worker_pool():
    # 32 candidates = 2 work units per generation, so the pool really splits them.
    kw = {"generations": 2, "population": 32, "seed": 1}
    one = run_tune("lqr-cascade", "x", config=ExecutionConfig(workers=1), **kw)
    pool = run_tune("lqr-cascade", "x", config=ExecutionConfig(workers=2), **kw)
    assert one.to_dict() == pool.to_dict()


class _Recorder:
    def __init__(self):
        self.events = []

    def start(self, total):
        self.events.append(("start", total))

    def advance(self, unit_id, ok):
        self.events.append(("advance", unit_id, ok))

    def retry(self, unit_id, reason):
        self.events.append(("retry", unit_id))

    def stop(self):
        self.events.append(("stop",))


def test_progress_is_one_bar_over_all_generations():
    rec = _Recorder()
    population = CANDIDATES_PER_UNIT + 4  # 2 units per generation
    run_tune("lqr-cascade", "height", generations=2, population=population, progress=rec)
    # 2 units per generation, plus the thesis design in generation 0.
    assert rec.events[0] == ("start", 5) and rec.events[-1] == ("stop",)
    done = [e[1] for e in rec.events if e[0] == "advance"]
    assert sorted(done) == sorted(
        ["thesis", "gen000-part0", "gen000-part1", "gen001-part0", "gen001-part1"]
    )


def test_tunable_subsystems():
    assert tunable_subsystems("lqr-cascade") == ("height", "yaw", "roll", "pitch", "x", "y")
    assert tunable_subsystems("fl-dynamic") == ("height", "yaw")  # x, y run on the height design
    assert tunable_subsystems("fl-cascade") == ("roll-rate", "pitch-rate", "yaw", "height")


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"architecture": "pid"}, ValueError, r"architecture: unknown 'pid'; allowed: \['lqr-"),
        ({"subsystem": "z"}, ValueError, r"subsystem: unknown 'z' .*allowed: \['height', 'yaw'"),
        ({"architecture": "fl-dynamic", "subsystem": "x"}, ValueError, r"\['height', 'yaw'\]$"),
        ({"generations": 0}, ValueError, r"generations must be an int >= 1, got 0"),
        ({"generations": 2.5}, TypeError, r"generations must be an int >= 1, got float"),
        ({"population": 0}, ValueError, r"population must be an int >= 2, got 0"),
        ({"population": 1}, ValueError, r"population must be an int >= 2, got 1"),
        ({"population": True}, TypeError, r"population must be an int"),
        ({"seed": -1}, ValueError, r"seed must be an int >= 0, got -1"),
        ({"margin": 0.7}, ValueError, r"margin must be a number in \[0, 0.5\], got 0.7"),
    ],
)  # fmt: skip
def test_validation_names_the_argument_and_allowed_values(kwargs, exc, match):
    args = {"architecture": "lqr-cascade", "subsystem": "height", **kwargs}
    with pytest.raises(exc, match=match):
        run_tune(args.pop("architecture"), args.pop("subsystem"), **args)


@pytest.mark.slow
@pytest.mark.parametrize(
    "case",
    [(a, s) for a in SUBSYSTEMS for s in tunable_subsystems(a)],
    ids=lambda c: "/".join(c),
)
def test_batched_evaluation_equals_run_step_case_for_every_subsystem(case):
    # The thesis design as vehicle 0 of a batch of two (Bryson's point beside it).
    arch, sub = case
    spec = next(s for s in SUBSYSTEMS[arch] if s.name == sub)
    Qb, Rb = bryson_weights(arch, sub)
    v = evaluate_candidates(
        seed=0,
        architecture=arch,
        subsystem=sub,
        params=P,
        Q=[list(spec.Q), list(Qb)],
        R=[list(spec.R), list(Rb)],
    )[0]
    m, _ = run_step_case(arch, STEP_SPECS[sub], P)
    assert v.settling_time_s == m.settling_time_s
    assert v.overshoot_percent == pytest.approx(m.overshoot_percent, abs=1e-12)
    assert v.steady_state_error == pytest.approx(m.steady_state_error, rel=1e-12, abs=1e-15)
    assert v.meets_criteria == m.meets_criteria
    assert math.isfinite(v.noise_sensitivity) and v.noise_sensitivity > 0


@pytest.mark.slow
def test_default_search_beats_the_thesis_on_effort_and_noise():
    r = run_tune("lqr-cascade", "height")
    t, th = r.best.values, r.thesis.values
    assert r.best.meets_criteria and r.best.feasible
    assert t.effort < th.effort and t.noise_sensitivity < th.noise_sensitivity
    assert r.best.cost < 0.7
