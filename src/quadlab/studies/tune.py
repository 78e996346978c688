"""Automatic LQR tuning (issue 5, item 4): Bryson's rule, then a seeded nonlinear-loop search.

The thesis chose Q and R by simulating candidates by hand, starting from Bryson's rule
(Section 4.1, eqs. 4.16–4.17). :func:`run_tune` does the same automatically for one subsystem of
one architecture; ``docs/tuning.md`` has the method, the cost and the results.

1. **Bryson's rule** (:mod:`quadlab.control.bryson`; :func:`bryson_limits`,
   :func:`bryson_weights` apply it to a step case): ``Q = diag(1/x_max²)``,
   ``R = diag(1/u_max²)`` with the largest desired deviations taken from the step the subsystem
   must follow (amplitude of :data:`~quadlab.studies.step.STEP_SPECS`, time scale a quarter of
   the Chapter 7 settling limit of :func:`~quadlab.analysis.criteria.criteria_for`) and the
   actuators the vehicle has; an outer position loop's attitude reference may reach the inner
   loop's own verified step (0.1 rad, the roll/pitch case).

2. **The search** (:func:`run_tune`): an elitist (1+λ) evolution strategy with the
   success-rule step size (:class:`_Strategy`) in ``log10 Q``. Scaling Q and R together leaves
   K unchanged, so R stays at Bryson's value and only the n diagonal entries of Q are searched,
   within :data:`SEARCH_HALF_WIDTH_DECADES` of Bryson's point; every weight is kept to
   :data:`SIGNIFICANT_DIGITS` significant digits, so the TOML file holds exactly the weights that
   were evaluated. Generation 0 evaluates Bryson's point and ``population − 1`` children of it;
   each later generation ``population`` children of the best design so far. Every candidate is
   designed with ``lqrd`` (docs/errata.md item 6) and stepped on the **nonlinear** closed loop; the
   candidates of one work unit (:data:`CANDIDATES_PER_UNIT`) are ONE batched simulation, one
   vehicle per candidate, the controller built ``with_gains({sub: K})`` with per-vehicle gains
   ``K`` of shape ``(N, n)``.

3. **Ranking** (:func:`~quadlab.analysis.step_metrics.judge_step`, :func:`candidate_cost`). A
   candidate is *feasible* if its step meets the Chapter 7 criteria, tightened by ``margin``
   (default :data:`DEFAULT_MARGIN`: settle within 95 % of the limit, overshoot below 95 % of
   2 %, …) so that the design found does not sit exactly on a limit; with ``margin=0`` the test
   is exactly that of :func:`~quadlab.studies.step.run_step_case`. Feasible candidates rank by
   the cost

   ``J = ½ (E / E_thesis + S / S_thesis)``

   where ``E`` is the **effort**, the RMS over the step of the applied input of the subsystem's
   channel minus its hover trim (``T − m g`` in N or a moment in N·m, from
   ``SimResult.u_applied``), and ``S`` the **noise sensitivity**, the H2 norm (python-control) of
   the discrete linear closed loop from measurement noise on the fed-back states to the
   subsystem's input (:mod:`quadlab.analysis.sampled_loop`). Both are divided by
   the thesis design's values, so ``J = 1`` for the thesis design. Infeasible candidates rank
   behind every feasible one, by their constraint violation.

Randomness comes only from ``numpy.random.SeedSequence(seed)``, drawn in the driver in a fixed
order; the work units are deterministic and their values are assembled by unit id, never by
completion order, so the result is the same in-process, on a process pool or on a Dask cluster.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadlab.analysis.criteria import criteria_for
from quadlab.analysis.sampled_loop import noise_sensitivity, noise_std
from quadlab.analysis.step_metrics import judge_step, settled_or_none, step_metrics, tail_error
from quadlab.constants import DEFAULT_DT
from quadlab.control.bryson import BrysonLimits
from quadlab.control.bryson import bryson_limits as _bryson_limits
from quadlab.control.designs import SUBSYSTEMS, SubsystemSpec, design_architecture
from quadlab.control.factory import make_controller
from quadlab.control.lqr import DesignError, lqrd
from quadlab.executor import ExecutionConfig, make_units, run_units
from quadlab.model.params import VehicleParams
from quadlab.progress import NullProgress, ProgressSink
from quadlab.sim.references import step_reference
from quadlab.sim.simulate import simulate
from quadlab.studies.step import STEP_CASES, STEP_SPECS, set_up_step, step_outputs
from quadlab.studies.tune_results import (
    CandidateMetrics,
    CandidateRecord,
    TuneResult,
    candidate_cost,
)

__all__ = [
    "DEFAULT_GENERATIONS",
    "DEFAULT_POPULATION",
    "DEFAULT_MARGIN",
    "CANDIDATES_PER_UNIT",
    "SIGNIFICANT_DIGITS",
    "CandidateMetrics",
    "CandidateRecord",
    "TuneResult",
    "tunable_subsystems",
    "bryson_limits",
    "bryson_weights",
    "candidate_cost",
    "evaluate_candidates",
    "run_tune",
]

#: Generations of the search run by default (``quadlab tune`` without options).
DEFAULT_GENERATIONS = 20
#: Candidates per generation by default.
DEFAULT_POPULATION = 32
#: Fraction by which the search tightens every Chapter 7 limit by default.
DEFAULT_MARGIN = 0.05
#: Candidates simulated together in one work unit (one batched simulation). Fixed, so the split
#: never depends on the executor (and each vehicle's trajectory depends only on its own gains).
CANDIDATES_PER_UNIT = 32
#: Work-unit id of the thesis design's evaluation (beside generation 0).
_THESIS_UNIT = "thesis"
#: Significant digits kept in every searched weight (what the TOML file prints, exactly).
SIGNIFICANT_DIGITS = 4
#: Initial step of the search around Bryson's point, decades of each Q entry.
INITIAL_STEP_DECADES = 0.5
#: Smallest step, decades: keeps the search from collapsing onto one point.
MIN_STEP_DECADES = 0.02
#: The search stays within this many decades of Bryson's point (keeps every Riccati problem
#: well conditioned).
SEARCH_HALF_WIDTH_DECADES = 4.0

# The subsystem's channel of [T, τφ, τθ, τψ]: what the effort is measured on.
_CHANNEL = {
    "height": 0,
    "roll": 1,
    "y": 1,
    "roll-rate": 1,
    "pitch": 2,
    "x": 2,
    "pitch-rate": 2,
    "yaw": 3,
}
_CHANNEL_UNIT = ("N", "N*m", "N*m", "N*m")


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def tunable_subsystems(architecture: str) -> tuple[str, ...]:
    """Subsystems of ``architecture`` that have both a design and a step case, in step order.

    (fl-dynamic and fl-cascade also step x and y, but those loops run on the height design, so
    they are tuned through ``height``.)
    """
    if architecture not in SUBSYSTEMS:
        raise ValueError(f"architecture: unknown {architecture!r}; allowed: {list(SUBSYSTEMS)}")
    designed = {s.name for s in SUBSYSTEMS[architecture]}
    return tuple(s for s in STEP_CASES[architecture] if s in designed)


def _spec(architecture: str, subsystem: str) -> SubsystemSpec:
    allowed = tunable_subsystems(architecture)
    if subsystem not in allowed:
        raise ValueError(
            f"subsystem: unknown {subsystem!r} for architecture {architecture!r}; "
            f"allowed: {list(allowed)}"
        )
    return next(s for s in SUBSYSTEMS[architecture] if s.name == subsystem)


def _int_at_least(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int >= {minimum}, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value}")
    return int(value)


# --------------------------------------------------------------------------------------------
# Bryson's rule (quadlab.control.bryson) at Chapter 7's step cases
# --------------------------------------------------------------------------------------------


def bryson_limits(
    architecture: str,
    subsystem: str,
    params: VehicleParams | None = None,
) -> BrysonLimits:
    """Bryson's rule (:func:`quadlab.control.bryson.bryson_limits`) for one subsystem, at the
    step of :data:`~quadlab.studies.step.STEP_SPECS` and the settling limit of
    :func:`~quadlab.analysis.criteria.criteria_for`; an attitude reference may reach the roll
    or pitch step.
    """
    inner = "pitch" if subsystem == "x" else "roll"  # x's outer loop commands θ, y's φ
    return _bryson_limits(
        _spec(architecture, subsystem),
        VehicleParams.ardrone2() if params is None else params,
        amplitude=STEP_SPECS[subsystem].amplitude,
        settling_time_s=criteria_for(subsystem).settling_time_s,
        attitude_step_rad=STEP_SPECS[inner].amplitude,
    )


def bryson_weights(
    architecture: str, subsystem: str, params: VehicleParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's rule (4.16)–(4.17): ``(Q_diag, R_diag)`` from :func:`bryson_limits`."""
    lim = bryson_limits(architecture, subsystem, params)
    return lim.Q, lim.R


# --------------------------------------------------------------------------------------------
# Evaluating candidates on the nonlinear loop (the work-unit function)
# --------------------------------------------------------------------------------------------


def evaluate_candidates(
    *,
    seed: int,
    architecture: str,
    subsystem: str,
    params: VehicleParams,
    Q: Sequence[Sequence[float]],
    R: Sequence[Sequence[float]],
    dt: float = DEFAULT_DT,
) -> list[CandidateRecord]:
    """Design and step every candidate on the nonlinear loop, all in ONE batched simulation.

    The work-unit function of :func:`run_tune`, called as ``fn(seed=..., **kwargs)``; it is
    deterministic (nothing here is random, the seed is unused). Candidate i is vehicle i: the
    controller of ``architecture`` is built for the nominal ``params`` and its gain of
    ``subsystem`` replaced by the ``(N, n)`` stack of the candidates' ``lqrd`` gains (the other
    subsystems keep the thesis design). The step is that of
    :data:`~quadlab.studies.step.STEP_SPECS`, true state fed back, as
    :func:`~quadlab.studies.step.run_step_case` runs and measures it.

    Parameters
    ----------
    seed : int
        Unit seed (unused).
    architecture, subsystem : str
    params : VehicleParams
        Nominal vehicle, and the plant.
    Q, R : sequences of diagonals
        One Q diagonal (n,) and one R diagonal (1,) per candidate.
    dt : float
        Control period, s.

    Returns
    -------
    list of CandidateRecord, one per candidate
        ``K`` (1, n); discrete closed-loop ``eigenvalues`` of the design ([re, im] pairs);
        ``overshoot_percent`` (%); ``settling_time_s`` (s, None if never settled);
        ``steady_state_error`` (mean over the last 0.5 s, output units);
        ``final_error_fraction``; ``effort`` (RMS over the run of the applied channel input
        minus hover trim, N or N·m) and ``effort_peak`` (its largest |value|);
        ``noise_sensitivity`` (:func:`~quadlab.analysis.sampled_loop.noise_sensitivity`);
        ``diverged``;
        ``saturated_fraction`` (of samples with a rotor saturated); ``fl_fallback``;
        ``meets_criteria`` (Chapter 7, :func:`judge_step` with ``margin=0``). A candidate whose
        design fails has ``designed`` False and the reason in ``error``.
    """
    del seed
    spec = _spec(architecture, subsystem)
    if len(Q) != len(R):
        raise ValueError(f"Q and R must list the same candidates, got {len(Q)} and {len(R)}")
    case = STEP_SPECS[subsystem]
    nominal = design_architecture(architecture, params, dt)[subsystem]
    base = spec.model(params)
    sigma = noise_std(base.state_labels, dt)

    out: list[CandidateRecord] = [CandidateRecord.failed("not evaluated")] * len(Q)
    designs = []
    for i, (q, r) in enumerate(zip(Q, R, strict=True)):
        try:
            K, _, E = lqrd(nominal.sys.A, nominal.sys.B, np.diag(q), np.diag(r), dt)
        except DesignError as exc:
            out[i] = CandidateRecord.failed(str(exc))
            continue
        # Ordered as design_architecture orders them.
        E = np.asarray(sorted(E, key=lambda z: (round(z.real, 12), z.imag)), dtype=complex)
        designs.append((i, K, E))
    if not designs:
        return out

    ctrl = make_controller(architecture, params, dt)
    ctrl = ctrl.with_gains({subsystem: np.stack([K[0] for _, K, _ in designs])})
    ctrl, target = set_up_step(ctrl, case)
    n = len(designs)
    res = simulate(
        ctrl, params, step_reference(target.tolist()), case.duration_s, x0=np.zeros((n, 12))
    )
    y = step_outputs(res, case)
    info = step_metrics(res.time, y, case.amplitude, initial=0.0)
    sse = np.asarray(tail_error(res.time, y, case.amplitude))
    j = _CHANNEL[subsystem]
    du = res.u_applied[:, :, j] - (params.m * params.g if j == 0 else 0.0)
    effort = np.sqrt(np.mean(du**2, axis=1))
    peak = np.max(np.abs(du), axis=1)
    flags = res.controller_flags.get("fl_fallback")
    for v, (i, K, E) in enumerate(designs):
        ts = settled_or_none(np.asarray(info.settling_time_s)[v])
        record = CandidateRecord(
            designed=True,
            error=None,
            K=K.tolist(),
            eigenvalues=[[float(z.real), float(z.imag)] for z in E],
            overshoot_percent=float(np.asarray(info.overshoot_percent)[v]),
            settling_time_s=ts,
            steady_state_error=float(sse[v]),
            final_error_fraction=float(abs(case.amplitude - y[v, -1]) / abs(case.amplitude)),
            effort=float(effort[v]),
            effort_peak=float(peak[v]),
            noise_sensitivity=noise_sensitivity(base, K, sigma, integral=spec.integral, dt=dt),
            diverged=bool(res.diverged[v]),
            saturated_fraction=float(res.saturated[v].any(axis=-1).mean()),
            fl_fallback=bool(flags is not None and np.any(flags[v])),
        )
        record = dataclasses.replace(record, meets_criteria=_judge(subsystem, record, 0.0)[0])
        out[i] = record
    return out


def _judge(subsystem: str, v: CandidateRecord, margin: float) -> tuple[bool, float]:
    """:func:`~quadlab.analysis.step_metrics.judge_step` of one candidate record."""
    case = STEP_SPECS[subsystem]
    return judge_step(
        criteria_for(subsystem),
        case.amplitude,
        v.overshoot_percent,
        v.settling_time_s,
        v.steady_state_error,
        diverged=v.diverged,
        margin=margin,
        duration_s=case.duration_s,
        final_error_fraction=v.final_error_fraction,
    )


# --------------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Strategy:
    """State of the elitist (1+λ) evolution strategy, with the success rule for its step.

    The parent is the best candidate evaluated so far, so the best design is never lost; each
    generation samples children ``parent + step · N(0, I)`` in ``log10 Q``. The step follows the
    smoothed success rule of the (1+λ)-CMA-ES (Igel, Hansen and Roth, Evolutionary Computation
    15(1), 2007): with ``p_s`` the fraction of children better than the parent,
    ``p̄ ← (1 − c_p) p̄ + c_p p_s`` and ``step ← step · exp((p̄ − p_t) / (d (1 − p_t)))``, where
    ``p_t = 1/(5 + √λ/2)``, ``c_p = p_t λ/(2 + p_t λ)`` and ``d = 1 + n/(2λ)``. The step grows
    while children keep improving (a ridge: every gain can still be lowered) and shrinks near an
    optimum; it never falls below :data:`MIN_STEP_DECADES`.
    """

    parent: np.ndarray
    step: float
    success: float

    @staticmethod
    def constants(n: int, population: int) -> tuple[float, float, float]:
        p_t = 1.0 / (5.0 + math.sqrt(population) / 2.0)
        return p_t, p_t * population / (2.0 + p_t * population), 1.0 + n / (2.0 * population)

    @classmethod
    def start(cls, parent: np.ndarray, population: int) -> _Strategy:
        return cls(parent, INITIAL_STEP_DECADES, cls.constants(parent.size, population)[0])

    def tell(self, parent: np.ndarray, success_fraction: float, population: int) -> _Strategy:
        """Next state: the best design so far as parent, and this generation's success rate."""
        p_t, c_p, d = self.constants(self.parent.size, population)
        success = (1.0 - c_p) * self.success + c_p * success_fraction
        step = self.step * math.exp((success - p_t) / (d * (1.0 - p_t)))
        return _Strategy(parent, max(step, MIN_STEP_DECADES), success)


class _SpanningProgress:
    """Forwards the unit events of several ``run_units`` calls to one sink, started once."""

    def __init__(self, sink: ProgressSink, total: int) -> None:
        self.sink = sink
        sink.start(total)

    def start(self, total: int) -> None:
        pass

    def advance(self, unit_id: str, ok: bool) -> None:
        self.sink.advance(unit_id, ok)

    def retry(self, unit_id: str, reason: str) -> None:
        self.sink.retry(unit_id, reason)

    def stop(self) -> None:
        pass


def _snap(log_q: np.ndarray) -> np.ndarray:
    """``10**log_q`` to :data:`SIGNIFICANT_DIGITS` significant digits (exact in TOML)."""
    return np.array([float(f"{10.0**v:.{SIGNIFICANT_DIGITS}g}") for v in log_q])


def _input_unit(label: str, r: int) -> str:
    """Unit of a design model's input (what the noise sensitivity is an RMS of)."""
    if label == "u_z":
        return "N"
    if label.startswith("tau_"):
        return "N*m"
    if label in ("theta", "phi"):
        return "rad"
    if label == "v_z":
        return f"m/s^{r}"
    return "rad/s^2"  # v_phi, v_theta, v_psi, v_dphi, v_dtheta: angular accelerations


def run_tune(
    architecture: str,
    subsystem: str,
    params: VehicleParams | None = None,
    *,
    seed: int = 0,
    generations: int = DEFAULT_GENERATIONS,
    population: int = DEFAULT_POPULATION,
    margin: float = DEFAULT_MARGIN,
    config: ExecutionConfig | None = None,
    progress: ProgressSink | None = None,
) -> TuneResult:
    """Search Q from Bryson's rule for the cheapest design that meets Chapter 7 (module doc).

    Parameters
    ----------
    architecture : str
        One of :data:`~quadlab.control.designs.SUBSYSTEMS`.
    subsystem : str
        One of :func:`tunable_subsystems` ``(architecture)``.
    params : VehicleParams, optional
        Nominal vehicle and plant (default AR.Drone 2.0).
    seed : int
        Root of every random draw, ``>= 0``: same seed, same result, on any executor.
    generations : int
        Generations of the search, ``>= 1``.
    population : int
        Candidates per generation, ``>= 2`` (generation 0: Bryson's point and its children).
    margin : float
        Fraction in ``[0, 0.5]`` by which the search tightens every Chapter 7 limit
        (:func:`judge_step`); the result also says whether the untightened criteria are met.
    config : ExecutionConfig, optional
        Where the work units run; default in this process. Each generation is
        ``ceil(population / CANDIDATES_PER_UNIT)`` units, one batched simulation each; the
        thesis design is one more unit beside generation 0.
    progress : ProgressSink, optional
        One bar over every unit of every generation.

    Returns
    -------
    TuneResult
        The best candidate (feasible ones by cost, else the least violating), the thesis design
        and Bryson's point, evaluated the same way; ``evaluations`` = ``generations ×
        population`` candidates (the thesis design not counted).

    Raises
    ------
    ValueError, TypeError
        Unknown architecture or subsystem, or a bad ``seed``, ``generations``, ``population``
        or ``margin``: the message names the argument and what is allowed.
    quadlab.executor.SweepIncomplete
        If a work unit failed.
    """
    spec = _spec(architecture, subsystem)
    seed = _int_at_least("seed", seed, 0)
    generations = _int_at_least("generations", generations, 1)
    population = _int_at_least("population", population, 2)
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not 0 <= margin <= 0.5:
        raise ValueError(f"margin must be a number in [0, 0.5], got {margin!r}")
    margin = float(margin)
    params = VehicleParams.ardrone2() if params is None else params
    config = config if config is not None else ExecutionConfig(workers=1)
    dt = DEFAULT_DT

    limits = bryson_limits(architecture, subsystem, params)
    R_b = [float(f"{v:.{SIGNIFICANT_DIGITS}g}") for v in limits.R]
    start = np.log10(_snap(np.log10(limits.Q)))
    lo, hi = start - SEARCH_HALF_WIDTH_DECADES, start + SEARCH_HALF_WIDTH_DECADES
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    chunks = [
        range(i, min(i + CANDIDATES_PER_UNIT, population))
        for i in range(0, population, CANDIDATES_PER_UNIT)
    ]
    sink = progress if progress is not None else NullProgress()
    spanning = _SpanningProgress(sink, 1 + generations * len(chunks))
    common = {"architecture": architecture, "subsystem": subsystem, "params": params, "dt": dt}

    def judged(Q, R, v, thesis, order) -> CandidateMetrics:
        feasible, violation = _judge(subsystem, v, margin)
        return CandidateMetrics(
            tuple(float(x) for x in Q),
            tuple(float(x) for x in R),
            v,
            candidate_cost(v, thesis),
            feasible,
            violation,
            order,
        )

    es = _Strategy.start(start, population)
    archive: list[CandidateMetrics] = []
    thesis_values = CandidateRecord.failed("not evaluated")
    history = []
    try:
        for g in range(generations):
            # Generation 0 evaluates Bryson's point itself, then its children.
            n_children = population - 1 if g == 0 else population
            draws = rng.standard_normal((n_children, es.parent.size))
            logs = np.clip(es.parent + es.step * draws, lo, hi)
            if g == 0:
                logs = np.vstack([es.parent, logs])
            Qs = [_snap(row) for row in logs]
            kwargs = {
                f"gen{g:03d}-part{c}": {
                    **common,
                    "Q": [Qs[i].tolist() for i in rows],
                    "R": [R_b] * len(rows),
                }
                for c, rows in enumerate(chunks)
            }
            if g == 0:
                kwargs[_THESIS_UNIT] = {**common, "Q": [list(spec.Q)], "R": [list(spec.R)]}
            units = make_units(evaluate_candidates, kwargs, study_seed=seed)
            values = run_units(units, config, progress=spanning).require_complete()
            if g == 0:
                thesis_values = values[_THESIS_UNIT][0]
            vals = [v for c in range(len(chunks)) for v in values[f"gen{g:03d}-part{c}"]]
            parent = min(archive, key=lambda c: c.rank_key) if archive else None
            new = [
                judged(Q, R_b, v, thesis_values, len(archive) + i)
                for i, (Q, v) in enumerate(zip(Qs, vals, strict=True))
            ]
            archive.extend(new)
            children = new[1:] if g == 0 else new
            ref = new[0] if g == 0 or parent is None else parent
            improved = sum(c.rank_key[:2] < ref.rank_key[:2] for c in children)
            best = min(archive, key=lambda c: c.rank_key)
            es = es.tell(np.log10(np.array(best.Q)), improved / len(children), population)
            history.append(
                {
                    "generation": g,
                    "feasible": sum(c.feasible for c in new),
                    "improved": improved,
                    "best_feasible": best.feasible,
                    "best_cost": best.cost,
                    "best_violation": best.violation,
                    "step_decades": es.step,
                }
            )
    finally:
        sink.stop()

    best = min(archive, key=lambda c: c.rank_key)
    base = spec.model(params)
    return TuneResult(
        architecture=architecture,
        subsystem=subsystem,
        seed=seed,
        generations=generations,
        population=population,
        margin=margin,
        evaluations=len(archive),
        best=best,
        thesis=judged(spec.Q, spec.R, thesis_values, thesis_values, -1),
        bryson=archive[0],
        limits=limits,
        effort_unit=_CHANNEL_UNIT[_CHANNEL[subsystem]],
        noise_unit=_input_unit(base.input_labels[0], base.nstates),
        vehicle=params.name,
        dt=dt,
        history=tuple(history),
    )
