"""Pieces the architectures share: Euler rates from the state, the heading frame, gains, and
the explicit controller state with the compiled/NumPy step behind every architecture."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from quadlab.constants import DEFAULT_DT
from quadlab.control import kernels
from quadlab.control.designs import ArchitectureDesign, SubsystemDesign, design_architecture
from quadlab.estimate import StateEstimate
from quadlab.model.params import VehicleParams

__all__ = [
    "euler_rates",
    "heading_rotate",
    "heading_unrotate",
    "gain_row",
    "check_inputs",
    "bumpless",
    "IntegratorBank",
    "INTEGRATOR_RULES",
    "ControllerState",
    "ControllerSpec",
    "control_step",
    "check_gain_batch",
    "BACKENDS",
    "tilt_references",
    "ControllerBase",
]


def euler_rates(x: np.ndarray) -> np.ndarray:
    """``[φ̇, θ̇, ψ̇]`` from the state by eq. (3.4), shape (N, 3). Needs ``|θ| < π/2``."""
    sf, cf = np.sin(x[:, 3]), np.cos(x[:, 3])
    tt, ct = np.tan(x[:, 4]), np.cos(x[:, 4])
    p, q, r = x[:, 9], x[:, 10], x[:, 11]
    a = q * sf + r * cf
    return np.column_stack([p + a * tt, q * cf - r * sf, a / ct])


def heading_rotate(vx: np.ndarray, vy: np.ndarray, psi: np.ndarray):
    """Rotate an inertial x–y vector into the heading (yaw-only) frame: ``Rz(ψ)ᵀ v``.

    The linear x and y subsystems (3.38), (3.50) of lqr-single are written in the body-fixed
    orientation (they include θ, θ̇ and φ, φ̇), so that controller rotates the inertial position
    *and its integrator* into this frame and then applies each loop's gains. (5.2) as printed
    rotates the already gained terms instead; since the y loop's gains have the opposite sign to
    the x loop's, that mixes the loops wrongly once ψ ≠ 0 and diverges on the yaw ramp of
    Section 7.2. At ψ = 0 both forms agree. The pure outer loops (5.5), (5.8) of the cascaded
    architectures are closed on the inertial axes instead (:func:`tilt_references`).
    """
    c, s = np.cos(psi), np.sin(psi)
    return c * vx + s * vy, -s * vx + c * vy


def tilt_references(
    theta_x: np.ndarray, phi_y: np.ndarray, psi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Map inertial-axis outer-loop outputs to body pitch and roll references, ``(θ_ref, φ_ref)``.

    The outer models (5.5) and (5.8) are ``ẍ = g θ`` and ``ÿ = −g φ`` at ψ = 0. Each is closed
    on its own *inertial* axis — ``theta_x`` is the x loop's output (it asks ``ẍ = g θ_x``) and
    ``phi_y`` the y loop's (``ÿ = −g φ_y``) — and the asked accelerations are produced at the
    current heading by inverting the small-angle zero dynamics (5.30)–(5.31),
    ``ẍ = g(θ cψ + φ sψ)``, ``ÿ = g(θ sψ − φ cψ)``. At ψ = 0 this is exactly (5.11). At any
    constant heading the x and y responses are then the same as at ψ = 0; while the vehicle
    turns (the 0.1 rad/s yaw ramp of Section 7.2) the outer loops add no coupling of their own,
    and what remains comes from the attitude loop lagging the rotating tilt command
    (docs/step-and-robustness.md measures it).
    """
    c, s = np.cos(psi), np.sin(psi)
    ax, ay = theta_x, -phi_y  # accelerations asked of each axis, in units of g
    return c * ax + s * ay, s * ax - c * ay


def heading_unrotate(bx: np.ndarray, by: np.ndarray, psi: np.ndarray):
    """Inverse of :func:`heading_rotate`: ``Rz(ψ) v``."""
    c, s = np.cos(psi), np.sin(psi)
    return c * bx - s * by, s * bx + c * by


def bumpless(K: np.ndarray, *signals: np.ndarray) -> np.ndarray:
    """Integrator value that zeroes a loop's output ``−K̄ [s; ζ]`` at the given signals.

    Used on ``reset`` so a controller started away from the origin (a vehicle hovering at 1 m,
    a flight taken over mid-air) commands hover trim at its first step instead of a jump:
    with the reference entering only through the integrator (Fig. 4.2), a zero integrator
    would otherwise pull the vehicle towards the origin.
    """
    if len(signals) != K.shape[-1] - 1:
        raise ValueError(f"bumpless: {len(signals)} signals for a gain of {K.shape[-1]} entries")
    acc = sum(K[..., j] * s for j, s in enumerate(signals))
    return -acc / K[..., -1]


def gain_row(design: SubsystemDesign) -> np.ndarray:
    """The single row of ``K̄`` (4.23) as a 1-D array.

    Controllers index gains as ``K[..., i]``, so a ``(N, n)`` array of per-vehicle gains (one
    candidate design per vehicle, as ``quadlab tune`` evaluates them) works the same way.
    """
    K = np.asarray(design.K)
    if K.shape[0] != 1:
        raise ValueError(f"{design.name}: expected a single-input gain, got shape {K.shape}")
    return K[0].copy()


def check_inputs(estimate: StateEstimate, reference: np.ndarray, n: int | None = None):
    """Validate the controller inputs; return ``(x (N, 12), ref (N, 4))``.

    A non-finite state or reference is an error naming which, never a silent NaN command.
    """
    x = np.asarray(estimate.x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 12:
        raise ValueError(f"estimate.x must have shape (N, 12), got {x.shape}")
    ref = np.broadcast_to(np.asarray(reference, dtype=float), (x.shape[0], 4))
    if n is not None and x.shape[0] != n:
        raise ValueError(f"controller was reset for {n} vehicles, got {x.shape[0]}")
    if not np.all(np.isfinite(x)):
        bad = np.unique(np.nonzero(~np.isfinite(x))[0]).tolist()
        raise ValueError(f"state estimate is not finite for vehicle(s) {bad}")
    if not np.all(np.isfinite(ref)):
        bad = np.unique(np.nonzero(~np.isfinite(ref))[0]).tolist()
        raise ValueError(f"reference is not finite for vehicle(s) {bad}")
    return x, ref


INTEGRATOR_RULES = ("backward", "forward")
#: How a controller's step is computed: the compiled kernel or the NumPy reference.
BACKENDS = ("numba", "numpy")


@dataclass(frozen=True)
class ControllerState:
    """Everything a controller carries from one period to the next, for N vehicles.

    One layout for every architecture (unused columns stay 0), so the same compiled kernel
    (:mod:`quadlab.control.kernels`) and the NumPy reference work on it.

    Attributes
    ----------
    zeta : ndarray, shape (N, 6)
        Integrators ζ of (4.18), in the architecture's ``integrators`` order.
    held : ndarray, shape (N, 6)
        The reference each integrator holds over the coming period.
    y_prev : ndarray, shape (N, 6)
        Each integrator's output at the previous instant (the "forward" rule).
    comp : ndarray, shape (N, 2)
        Dynamic-extension state ``[ε, χ]`` (N, N/s): fl-dynamic's two thrust integrators,
        fl-cascade's one (χ unused); 0 for the others.
    started : ndarray, shape (N,), bool
        Whether each vehicle's integrators already hold a reference (false until the first
        step, so the first step integrates nothing).
    """

    zeta: np.ndarray
    held: np.ndarray
    y_prev: np.ndarray
    comp: np.ndarray
    started: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> ControllerState:
        w = kernels.N_STATE_COLUMNS
        return cls(
            np.zeros((n, w)), np.zeros((n, w)), np.zeros((n, w)), np.zeros((n, 2)),
            np.zeros(n, dtype=bool),
        )  # fmt: skip

    @property
    def size(self) -> int:
        return self.zeta.shape[0]

    def copy(self) -> ControllerState:
        return ControllerState(*(getattr(self, f.name).copy() for f in fields(self)))


class IntegratorBank:
    """The integrators ``ζ̇ = ref − y`` of (4.18) for every loop of a controller, batched.

    At each control instant k, *before* the loops run, every integrator adds the error over
    the period that just ended, with the reference that was held over it:

    * ``"backward"`` (default): ``ζ_k = ζ_{k−1} + dt · (r_{k−1} − y_k)`` — the newest
      measurement; this reproduces the outer-loop steps of Table 7.15 (1.80 %, 3.40 s against
      1.80 %, 3.36 s) and lets every subsystem meet the Chapter 7 criteria;
    * ``"forward"``: ``ζ_k = ζ_{k−1} + dt · (r_{k−1} − y_{k−1})`` — Simulink's default
      Discrete-Time Integrator; closer on the inner-loop tables, but fl-static's x step
      overshoots 2.4 %.

    Both are causal first-order rules; ``docs/controllers.md`` lists what each gives. The bank
    is a named view of the first ``len(names)`` columns of a :class:`ControllerState` (the NumPy
    reference path of the controllers); the compiled kernels apply the same rule.
    """

    def __init__(self, names: tuple[str, ...], dt: float, rule: str = "backward"):
        if rule not in INTEGRATOR_RULES:
            raise ValueError(f"integrator rule must be one of {INTEGRATOR_RULES}, got {rule!r}")
        self.names = names
        self.dt = dt
        self.rule = rule
        self.reset(0)

    def reset(self, n: int, state: ControllerState | None = None) -> None:
        """Zero the integrators of ``n`` vehicles, in ``state`` (default a new one)."""
        self.state = ControllerState.zeros(n) if state is None else state

    @property
    def zeta(self) -> np.ndarray:
        """The integrators, (N, len(names)) (a view into the state)."""
        return self.state.zeta[:, : len(self.names)]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.state.zeta[:, self.names.index(name)]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        self.state.zeta[:, self.names.index(name)] = value

    def integrate(self, **outputs: np.ndarray) -> None:
        """Add ``dt·(held reference − output)`` (nothing at the first instant)."""
        if not self.names:
            return
        n = len(self.names)
        st = self.state
        y = np.column_stack([outputs[k] for k in self.names])
        go = st.started
        if go.any():
            measured = y if self.rule == "backward" else st.y_prev[:, :n]
            new = st.zeta[:, :n] + self.dt * (st.held[:, :n] - measured)
            st.zeta[:, :n] = np.where(go[:, None], new, st.zeta[:, :n])
        st.y_prev[:, :n] = y

    def hold(self, **references: np.ndarray) -> None:
        """The references each loop's integrator sees over the coming period."""
        if not self.names:
            return
        n = self.state.size
        st = self.state
        st.held[:, : len(self.names)] = np.column_stack(
            [np.broadcast_to(references[k], (n,)) for k in self.names]
        )
        st.started[:] = True


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller's step needs besides its state: the "params and gains" of
    ``u, state = step(params, gains, state, measurement, reference)`` (read-only arrays).

    Attributes
    ----------
    architecture : str
    kind : int
        :data:`~quadlab.control.kernels.ARCH_KIND` code.
    prm : ndarray (7,) or (8,)
        ``[m, g, Ix, Iy, Iz, dt, backward]`` of the nominal vehicle (SI; backward 1.0 or 0.0);
        fl-static and fl-static-noint append their tilt reading's index in ``TILT_MODES``.
    G : ndarray (NG, 8, 5)
        Gain rows in :data:`~quadlab.control.kernels.GAIN_ROWS` order (NG = 1 shared, or N).
    FB : ndarray (3, 5)
        Fallback attitude PD gains (FL architectures), else zeros.
    ovr : ndarray (4,)
        Inner-loop overrides ``[φ, θ, φ̇, θ̇]`` references (rad, rad/s), NaN where closed.
    needs : frozenset
        Optional measurements the law uses (``{"acc", "jerk"}``).
    """

    architecture: str
    kind: int
    prm: np.ndarray
    G: np.ndarray
    FB: np.ndarray
    ovr: np.ndarray
    needs: frozenset


def control_step(
    spec: ControllerSpec,
    state: ControllerState,
    measurement: StateEstimate,
    reference: np.ndarray,
    *,
    out: ControllerState | None = None,
) -> tuple[np.ndarray, np.ndarray, ControllerState]:
    """One period of the compiled law: ``u, flags, state' = step(spec, state, measurement, ref)``.

    ``state`` is not modified; the new state is written to ``out`` (default a copy; pass
    ``out=state`` to advance in place). ``measurement.acc``/``jerk`` are used where the law
    needs them and they are given (else, as the NumPy reference, the model's values).

    Returns
    -------
    u : ndarray (N, 4)
        Command ``[T, τφ, τθ, τψ]`` (N, N·m).
    fallback : ndarray (N,) bool
        FL safe-fallback flag (always false for the LQR laws).
    state : ControllerState
    """
    x, ref = check_inputs(measurement, reference, state.size)
    n = x.shape[0]
    check_gain_batch(spec, n)
    new = state.copy() if out is None else out
    if out is not None and out is not state:
        for f in fields(state):
            getattr(out, f.name)[...] = getattr(state, f.name)
    acc = _aux(measurement.acc, n)
    jerk = _aux(measurement.jerk, n)
    u = np.empty((n, 4))
    flag = np.zeros(n, dtype=bool)
    kernels.control_rows(
        spec.kind, spec.G, spec.FB, spec.ovr, spec.prm, new.zeta, new.held, new.y_prev,
        new.comp, new.started, np.ascontiguousarray(x), acc, jerk,
        measurement.acc is not None, measurement.jerk is not None, np.ascontiguousarray(ref),
        u, flag,
    )  # fmt: skip
    return u, flag, new


def check_gain_batch(spec: ControllerSpec, n: int) -> None:
    """Per-vehicle gains (``with_gains`` with an (N, n) stack) must match the batch size."""
    if spec.G.shape[0] not in (1, n):
        raise ValueError(
            f"controller {spec.architecture!r} has per-vehicle gains for {spec.G.shape[0]} "
            f"vehicles but the batch has {n}"
        )


_NO_AUX: dict[int, np.ndarray] = {}


def _aux(value, n: int) -> np.ndarray:
    if value is None:
        a = _NO_AUX.get(n)
        if a is None:
            a = _NO_AUX.setdefault(n, np.zeros((n, 3)))
        return a
    a = np.ascontiguousarray(value, dtype=float)
    if a.shape != (n, 3):
        raise ValueError(f"acc/jerk must have shape ({n}, 3), got {a.shape}")
    return a


#: NumPy's float64 dtype: every native float64 array has this one instance (an identity test
#: costs half of ``== np.float64``; an equal dtype of another instance takes the checked path).
_F64 = np.dtype(np.float64)


def _plain(a) -> bool:
    """A float64 C-contiguous ndarray (what the kernels take as is)."""
    return type(a) is np.ndarray and a.dtype is _F64 and a.flags.c_contiguous


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class ControllerBase:
    """What every architecture holds: the nominal vehicle, its period, its designed gains, its
    explicit :class:`ControllerState`, the flags it reports, and the inner-loop step mode.

    Gains and inner-loop overrides are fixed at construction and read-only afterwards; other
    gains or an opened outer loop make a *new* controller (:meth:`with_gains`,
    :meth:`outer_loop_open`). Nothing outside the controller writes into it.

    ``inner_override`` — a constant reference replacing an outer-loop output, for the
    inner-loop step responses (Tables 7.6, 7.12, 7.21): ``"phi"``/``"theta"`` (rad) for the
    attitude loops, ``"dphi"``/``"dtheta"`` (rad/s) for fl-cascade's rate loops.

    ``backend`` — ``"numba"`` (default) steps with the compiled kernel of
    :mod:`quadlab.control.kernels`; ``"numpy"`` with the NumPy reference code of the
    architecture's class. Both give the same numbers (``tests/test_control_kernels.py``).
    """

    name = ""
    integrators: tuple[str, ...] = ()
    #: Optional measurements (beyond the 12 states) the law uses when the feedback gives them.
    needs: frozenset = frozenset()
    #: Inner-loop references :meth:`outer_loop_open` accepts.
    inner_loops: tuple[str, ...] = ()
    #: Names of the per-vehicle flags in ``last_flags``.
    flag_names: tuple[str, ...] = ()

    def __init__(
        self,
        params: VehicleParams,
        dt: float = DEFAULT_DT,
        weights=None,
        design: ArchitectureDesign | None = None,
        integrator: str = "backward",
        *,
        gains=None,
        inner_override=None,
        backend: str = "numba",
    ):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.params = params
        self.dt = float(dt)
        self.backend = backend
        self._weights = weights
        self.design = design or design_architecture(self.name, params, dt, weights)
        K = {s: gain_row(d) for s, d in self.design.subsystems.items()}
        for sub, value in dict(gains or {}).items():
            if sub not in K:
                raise ValueError(f"{self.name} has no subsystem {sub!r}; allowed: {sorted(K)}")
            v = np.asarray(value, dtype=float)
            if v.shape[-1] != K[sub].shape[-1] or v.ndim > 2 or not np.all(np.isfinite(v)):
                raise ValueError(
                    f"gains[{sub!r}] must be finite with shape ({K[sub].shape[-1]},) or "
                    f"(N, {K[sub].shape[-1]}), got {v.shape}"
                )
            K[sub] = v.copy()
        self._K = MappingProxyType({s: _frozen(v) for s, v in K.items()})
        overrides = dict(inner_override or {})
        for key, value in overrides.items():
            if key not in self.inner_loops:
                raise ValueError(
                    f"{self.name}: cannot open the outer loop at {key!r}; allowed: "
                    f"{list(self.inner_loops)}"
                )
            if not math.isfinite(float(value)):
                raise ValueError(f"inner-loop reference {key!r} must be finite, got {value!r}")
        self._override = MappingProxyType({k: float(v) for k, v in overrides.items()})
        self.zeta = IntegratorBank(self.integrators, self.dt, integrator)
        self.last_flags: dict[str, np.ndarray] = {}
        self.spec = self._make_spec()

    # -- public constructors ------------------------------------------------------------
    def _clone(self, params: VehicleParams | None = None, **changes):
        kw: dict[str, Any] = {
            "gains": {s: np.asarray(v) for s, v in self._K.items()},
            "inner_override": dict(self._override),
            "backend": self.backend,
        }
        kw.update(changes)
        return type(self)(
            self.params if params is None else params, self.dt, self._weights,
            design=self.design, integrator=self.zeta.rule, **kw,
        )  # fmt: skip

    def with_gains(self, gains):
        """A new controller of this architecture with ``gains`` replacing the designed ones.

        ``gains`` maps a subsystem to ``K̄`` (n,) or a per-vehicle stack (N, n) — one candidate
        design per vehicle, as ``quadlab tune`` evaluates them; the other subsystems keep
        theirs. The new controller starts unreset.
        """
        merged = {s: np.asarray(v) for s, v in self._K.items()}
        merged.update(gains)
        return self._clone(gains=merged)

    def outer_loop_open(self, **references: float):
        """A new controller whose outer loop is open: each named inner-loop reference (one of
        :attr:`inner_loops`, rad or rad/s) is held constant (the inner-loop steps of Tables
        7.6, 7.12 and 7.21)."""
        return self._clone(inner_override=references)

    def with_params(self, params: VehicleParams):
        """A new controller with these gains (the current design) but the law's model terms —
        hover trim, the FL laws' m, I — from ``params`` (e.g. a feedforward of the true mass)."""
        return self._clone(params=params)

    def with_backend(self, backend: str):
        """The same controller stepped by ``backend`` (``"numba"`` or ``"numpy"``)."""
        return self._clone(backend=backend)

    # -- read-only views -----------------------------------------------------------------
    @property
    def K(self):
        """Gains ``K̄`` per subsystem (read-only mapping of read-only arrays)."""
        return self._K

    @property
    def inner_override(self):
        """The open inner-loop references (read-only mapping)."""
        return self._override

    @property
    def state(self) -> ControllerState:
        """The controller's state after the last reset/step (a copy: the controller owns it)."""
        return self.zeta.state.copy()

    # -- compiled step -------------------------------------------------------------------
    def _fallback_gains(self) -> np.ndarray:
        return np.zeros((3, 5))

    def _make_spec(self) -> ControllerSpec:
        p = self.params
        n_g = max([v.shape[0] for v in self._K.values() if v.ndim == 2], default=1)
        G = np.zeros((n_g, len(kernels.GAIN_ROWS), 5))
        for sub, v in self._K.items():
            if sub in kernels.GAIN_ROWS:
                G[:, kernels.GAIN_ROWS.index(sub), : v.shape[-1]] = v
        ovr = np.full(4, np.nan)
        for j, key in enumerate(("phi", "theta", "dphi", "dtheta")):
            if key in self._override:
                ovr[j] = self._override[key]
        prm = np.array(
            [p.m, p.g, p.Ix, p.Iy, p.Iz, self.dt, 1.0 if self.zeta.rule == "backward" else 0.0]
        )
        prm, G, FB, ovr = (_frozen(a) for a in (prm, G, self._fallback_gains(), ovr))
        return ControllerSpec(self.name, kernels.ARCH_KIND[self.name], prm, G, FB, ovr, self.needs)

    def step(self, t: float, estimate: StateEstimate, reference: np.ndarray) -> np.ndarray:
        """Advance one period: the command ``(N, 4)`` for ``estimate`` and ``reference``."""
        if self.backend == "numpy":
            return self._step_numpy(t, estimate, reference)
        st = self.zeta.state
        u = self._step_fast(st, estimate, reference)
        if u is None:  # inputs of another form, or an error to report: the checked path
            u, flag, _ = control_step(self.spec, st, estimate, reference, out=st)
        else:
            flag = self._flag_buf
        self.last_flags = {"fl_fallback": flag} if self.flag_names else {}
        return u

    def _step_fast(self, st: ControllerState, estimate: StateEstimate, reference):
        """:func:`control_step` in place for inputs already in the kernel's form (float64
        C-contiguous ``x (N, 12)``, ``ref (N, 4)`` or ``(4,)`` for one vehicle, ``acc``/``jerk``
        (N, 3) or None): one compiled call that checks finiteness itself, as a flight software's
        period pays it. None when the inputs need :func:`check_inputs` (other forms, or a
        non-finite entry, whose error that path raises)."""
        x = estimate.x
        n = st.zeta.shape[0]
        if not (_plain(x) and x.shape == (n, 12)) or self.spec.G.shape[0] not in (1, n):
            return None
        ref = reference
        if not _plain(ref) or ref.shape != (n, 4):
            if not (n == 1 and _plain(ref) and ref.shape == (4,)):
                return None
            ref = ref.reshape(1, 4)
        acc, jerk = estimate.acc, estimate.jerk
        if (acc is not None and not (_plain(acc) and acc.shape == (n, 3))) or (
            jerk is not None and not (_plain(jerk) and jerk.shape == (n, 3))
        ):
            return None
        u = np.empty((n, 4))
        flag = np.empty(n, dtype=bool)  # control_row writes every vehicle's flag
        sp = self.spec
        code = kernels.control_rows_checked(
            sp.kind, sp.G, sp.FB, sp.ovr, sp.prm, st.zeta, st.held, st.y_prev, st.comp,
            st.started, x, _aux(acc, n), _aux(jerk, n), acc is not None, jerk is not None, ref,
            u, flag,
        )  # fmt: skip
        if code != kernels.STEP_OK:
            return None
        self._flag_buf = flag
        return u

    def _step_numpy(self, t, estimate, reference):  # pragma: no cover - per architecture
        raise NotImplementedError

    @property
    def compiled(self) -> bool:
        """Whether :attr:`spec` with :func:`quadlab.control.kernels.control_row` is this
        controller's law, so a compiled loop may run it (``quadlab.sim.loop``)."""
        return self.backend == "numba"

    def adopt_state(self, state: ControllerState, flags: dict[str, np.ndarray]) -> None:
        """Continue from ``state`` and ``flags`` (what a compiled loop that ran this law from
        :attr:`state` left), as if :meth:`step` had produced them."""
        self.zeta.reset(state.size, state)
        self.last_flags = {k: flags[k] for k in self.flag_names}
