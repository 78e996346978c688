"""Pieces the architectures share: Euler rates from the state, the heading frame, gains."""

from __future__ import annotations

import numpy as np

from quadlab.constants import DEFAULT_DT
from quadlab.control.base import StateEstimate
from quadlab.control.designs import ArchitectureDesign, SubsystemDesign, design_architecture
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

    Both are causal first-order rules; ``docs/controllers.md`` lists what each gives.
    """

    def __init__(self, names: tuple[str, ...], dt: float, rule: str = "backward"):
        if rule not in INTEGRATOR_RULES:
            raise ValueError(f"integrator rule must be one of {INTEGRATOR_RULES}, got {rule!r}")
        self.names = names
        self.dt = dt
        self.rule = rule
        self.reset(0)

    def reset(self, n: int) -> None:
        self.zeta = np.zeros((n, len(self.names)))
        self._held = np.zeros((n, len(self.names)))
        self._y_prev = np.zeros((n, len(self.names)))
        self._started = False

    def __getitem__(self, name: str) -> np.ndarray:
        return self.zeta[:, self.names.index(name)]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        self.zeta[:, self.names.index(name)] = value

    def integrate(self, **outputs: np.ndarray) -> None:
        """Add ``dt·(held reference − output)`` (nothing at the first instant)."""
        if not self.names:
            return
        y = np.column_stack([outputs[k] for k in self.names])
        if self._started:
            measured = y if self.rule == "backward" else self._y_prev
            self.zeta = self.zeta + self.dt * (self._held - measured)
        self._y_prev = y

    def hold(self, **references: np.ndarray) -> None:
        """The references each loop's integrator sees over the coming period."""
        if not self.names:
            return
        n = self.zeta.shape[0]
        self._held = np.column_stack([np.broadcast_to(references[k], (n,)) for k in self.names])
        self._started = True


class ControllerBase:
    """What every architecture holds: the nominal vehicle, its period, its designed gains
    ``K[subsystem]``, the integrators, the flags it reports, and the inner-loop step mode.

    ``inner_override`` — a constant reference replacing an outer-loop output, for the
    inner-loop step responses (Tables 7.6, 7.12, 7.21): ``"phi"``/``"theta"`` (rad) for the
    attitude loops, ``"dphi"``/``"dtheta"`` (rad/s) for fl-cascade's rate loops.
    """

    name = ""
    integrators: tuple[str, ...] = ()

    def __init__(
        self,
        params: VehicleParams,
        dt: float = DEFAULT_DT,
        weights=None,
        design: ArchitectureDesign | None = None,
        integrator: str = "backward",
    ):
        self.params = params
        self.dt = float(dt)
        self.design = design or design_architecture(self.name, params, dt, weights)
        self.K = {s: gain_row(d) for s, d in self.design.subsystems.items()}
        self.zeta = IntegratorBank(self.integrators, self.dt, integrator)
        self.last_flags: dict[str, np.ndarray] = {}
        self.inner_override: dict[str, float] = {}
