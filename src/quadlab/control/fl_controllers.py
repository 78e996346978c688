"""The three feedback-linearization architectures of Section 5.2.

``fl-static`` (Fig. 5.5): static linearization of altitude and attitude (5.20)–(5.29), LQR
with integral action on each chain of two integrators (5.32), and the LQR outer loop (5.5),
(5.8) that stabilizes the zero dynamics (5.30)–(5.31). ``fl-static-noint`` is the same without
integrators (Table 7.26): the reference then enters as an error in the state.

``fl-dynamic`` (Fig. 5.8): two integrators on the thrust (ε = T, χ = ε̇), the 14-state
extended system (5.41), the dynamic law (5.54)–(5.63) and LQR with integral action on the
chains of four (x, y, z) and two (ψ) integrators (5.65). The compensator state (ε, χ) lives in
the controller.

``fl-cascade`` (Fig. 5.10): the translational dynamics linearized with one thrust integrator
(5.82)–(5.96) produce angle-rate commands for a static linearization of the angle-rate and yaw
dynamics (5.72)–(5.77); integral action on both loops (5.98), (5.100).

Safe fallback (issue item 5): the laws are singular at |φ| or |θ| = π/2 and at ε = 0. Before
that, outside the controller's *safe domain* (|φ| or |θ| > :data:`ANGLE_LIMIT_RAD`, or
ε < :data:`THRUST_MIN_N`), a vehicle gets a level-and-hover command instead — nominal hover
thrust and a PD on the attitude with the gains of Table 7.26 — its compensator is reset to hover,
and ``last_flags["fl_fallback"]`` marks it. No NaN or inf ever leaves the controller.
"""

from __future__ import annotations

import numpy as np

from quadlab.constants import DEFAULT_DT
from quadlab.control import fl
from quadlab.control._common import (
    bumpless,
    check_inputs,
    euler_rates,
    gain_row,
    heading_rotate,
    heading_unrotate,
)
from quadlab.control.base import StateEstimate
from quadlab.control.designs import design_architecture
from quadlab.control.lqr_controllers import _body_velocity
from quadlab.model.params import VehicleParams

__all__ = ["FLStatic", "FLStaticNoInt", "FLDynamic", "FLCascade", "ANGLE_LIMIT_RAD",
           "THRUST_MIN_N"]

#: Beyond this roll or pitch (80°) the FL controllers fall back to level-and-hover.
ANGLE_LIMIT_RAD = np.deg2rad(80.0)
#: Below this compensator thrust ε (N) the dynamic laws fall back (ε = 0 is singular).
THRUST_MIN_N = 1e-3


class _FLBase:
    name = ""
    integrators: tuple[str, ...] = ()

    def __init__(self, params: VehicleParams, dt: float = DEFAULT_DT, weights=None):
        self.params = params
        self.dt = float(dt)
        self.design = design_architecture(self.name, params, dt, weights)
        self.K = {s: gain_row(d) for s, d in self.design.subsystems.items()}
        # Fallback attitude PD: Table 7.26's chains (no integrator), v = −k_p e − k_d ė.
        noint = design_architecture("fl-static-noint", params, dt)
        self._fallback_K = {s: gain_row(noint[s]) for s in ("roll", "pitch", "yaw")}
        self.zeta = np.zeros((0, len(self.integrators)))
        self.last_flags: dict[str, np.ndarray] = {}
        #: Inner-loop step mode: a constant reference replaces an outer-loop output —
        #: ``"phi"``/``"theta"`` (rad) for fl-static, ``"dphi"``/``"dtheta"`` (rad/s) for
        #: fl-cascade (the inner-loop step responses of Tables 7.12 and 7.21).
        self.inner_override: dict[str, float] = {}

    # -- state -------------------------------------------------------------------------
    def reset(self, estimate: StateEstimate, reference: np.ndarray) -> None:
        """Set the compensator and integrators for ``N`` vehicles, bumplessly (see
        :func:`~quadlab.control._common.bumpless`): at the initial state every loop commands
        hover trim."""
        x, _ = check_inputs(estimate, reference)
        n = x.shape[0]
        self.zeta = np.zeros((n, len(self.integrators)))
        self.last_flags = {"fl_fallback": np.zeros(n, dtype=bool)}
        self._reset_state(x, euler_rates(np.where(self._unsafe(x)[:, None], 0.0, x)))

    def _reset_state(self, x: np.ndarray, rates: np.ndarray) -> None:
        raise NotImplementedError

    def _set(self, name: str, value: np.ndarray) -> None:
        self.zeta[:, self.integrators.index(name)] = value

    def _reset_outer_xy(self, x: np.ndarray) -> None:
        vb = _body_velocity(x)
        px, py = heading_rotate(x[:, 0], x[:, 1], x[:, 5])
        zx = bumpless(self.K["x"], px, vb[:, 0])
        zy = bumpless(self.K["y"], py, vb[:, 1])
        ix, iy = heading_unrotate(zx, zy, x[:, 5])
        self._set("x", ix)
        self._set("y", iy)

    def _z(self, name: str) -> np.ndarray:
        return self.zeta[:, self.integrators.index(name)]

    def _advance(self, **rates: np.ndarray) -> None:
        d = np.column_stack([rates[k] for k in self.integrators])
        self.zeta = self.zeta + self.dt * d

    # -- safety -------------------------------------------------------------------------
    def _unsafe(self, x: np.ndarray, eps: np.ndarray | None = None) -> np.ndarray:
        bad = (np.abs(x[:, 3]) > ANGLE_LIMIT_RAD) | (np.abs(x[:, 4]) > ANGLE_LIMIT_RAD)
        if eps is not None:
            bad |= eps < THRUST_MIN_N
        return bad

    def _fallback(self, x: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """Level-and-hover command for every row (used where :meth:`_unsafe`)."""
        p = self.params
        Kf, Kt, Kp = self._fallback_K["roll"], self._fallback_K["pitch"], self._fallback_K["yaw"]
        tau_phi = -p.Ix * (Kf[0] * x[:, 3] + Kf[1] * rates[:, 0])
        tau_theta = -p.Iy * (Kt[0] * x[:, 4] + Kt[1] * rates[:, 1])
        tau_psi = -p.Iz * Kp[1] * rates[:, 2]
        T = np.full(x.shape[0], p.m * p.g)
        return np.column_stack([T, tau_phi, tau_theta, tau_psi])

    def _outer_attitude(self, x: np.ndarray, ref: np.ndarray, integral: bool):
        """LQR outer loop on the zero dynamics, (5.5) and (5.8): ``(θ_ref, φ_ref)``."""
        vb = _body_velocity(x)
        Kx, Ky = self.K["x"], self.K["y"]
        if integral:
            px, py = heading_rotate(x[:, 0], x[:, 1], x[:, 5])
            zx, zy = heading_rotate(self._z("x"), self._z("y"), x[:, 5])
            return (-(Kx[0] * px + Kx[1] * vb[:, 0] + Kx[2] * zx),
                    -(Ky[0] * py + Ky[1] * vb[:, 1] + Ky[2] * zy))
        ex, ey = heading_rotate(x[:, 0] - ref[:, 0], x[:, 1] - ref[:, 1], x[:, 5])
        return -(Kx[0] * ex + Kx[1] * vb[:, 0]), -(Ky[0] * ey + Ky[1] * vb[:, 1])


class FLStatic(_FLBase):
    """``fl-static``: Section 5.2.1 with integral action (Tables 7.11, 7.14)."""

    name = "fl-static"
    integrators = ("x", "y", "z", "phi", "theta", "psi")
    integral = True

    def _reset_state(self, x, rates):
        if not self.integral:
            return
        self._reset_outer_xy(x)
        self._set("z", bumpless(self.K["height"], x[:, 2], x[:, 8]))
        self._set("phi", bumpless(self.K["roll"], x[:, 3], rates[:, 0]))
        self._set("theta", bumpless(self.K["pitch"], x[:, 4], rates[:, 1]))
        self._set("psi", bumpless(self.K["yaw"], x[:, 5], rates[:, 2]))

    def step(self, t: float, estimate: StateEstimate, reference: np.ndarray) -> np.ndarray:
        x, ref = check_inputs(estimate, reference, self.zeta.shape[0])
        rates = euler_rates(np.where(self._unsafe(x)[:, None], 0.0, x))
        theta_ref, phi_ref = self._outer_attitude(x, ref, self.integral)
        theta_ref = np.full_like(theta_ref, self.inner_override.get("theta", theta_ref))
        phi_ref = np.full_like(phi_ref, self.inner_override.get("phi", phi_ref))
        outs = {"z": (x[:, 2], x[:, 8], ref[:, 2]), "roll": (x[:, 3], rates[:, 0], phi_ref),
                "pitch": (x[:, 4], rates[:, 1], theta_ref), "yaw": (x[:, 5], rates[:, 2], ref[:, 3])}
        keys = {"z": "height", "roll": "roll", "pitch": "pitch", "yaw": "yaw"}
        zname = {"z": "z", "roll": "phi", "pitch": "theta", "yaw": "psi"}
        v = np.empty((x.shape[0], 4))
        for col, (k, (y, dy, r)) in enumerate(outs.items()):
            K = self.K[keys[k]]
            if self.integral:
                v[:, col] = -(K[0] * y + K[1] * dy + K[2] * self._z(zname[k]))
            else:
                v[:, col] = -(K[0] * (y - r) + K[1] * dy)
        u = self._apply(x, v, rates)
        if self.integral:
            self._advance(x=ref[:, 0] - x[:, 0], y=ref[:, 1] - x[:, 1], z=ref[:, 2] - x[:, 2],
                          phi=phi_ref - x[:, 3], theta=theta_ref - x[:, 4],
                          psi=ref[:, 3] - x[:, 5])
        return u

    def _apply(self, x, v, rates):
        bad = self._unsafe(x)
        u = self._fallback(x, rates)
        ok = ~bad
        if ok.any():
            u[ok] = fl.static_law(x[ok], v[ok], self.params)  # (5.23)
        self.last_flags = {"fl_fallback": bad}
        return u


class FLStaticNoInt(FLStatic):
    """``fl-static-noint``: Section 5.2.1 without integrators (Table 7.26)."""

    name = "fl-static-noint"
    integrators = ()
    integral = False


def _model_acceleration(x: np.ndarray, eps: np.ndarray, params: VehicleParams) -> np.ndarray:
    """``[ẍ, ÿ, z̈]`` of (5.42)–(5.44) for thrust ε (N): what the law believes, (N, 3)."""
    sf, cf = np.sin(x[:, 3]), np.cos(x[:, 3])
    st, ct = np.sin(x[:, 4]), np.cos(x[:, 4])
    sp, cp = np.sin(x[:, 5]), np.cos(x[:, 5])
    a = eps / params.m
    return np.column_stack([
        (cf * st * cp + sf * sp) * a,
        (cf * st * sp - sf * cp) * a,
        cf * ct * a - params.g,
    ])


class FLDynamic(_FLBase):
    """``fl-dynamic``: Section 5.2.2 (Tables 7.11 yaw, 7.17 position).

    Compensator state: ``eps`` = ε = T (N) and ``chi`` = χ = ε̇ (N/s), one per vehicle,
    reset to hover (ε = m g, χ = 0) so the law starts away from the ε = 0 singularity.
    The transformed coordinates ``[p, ṗ, p̈, p⁽³⁾]`` come from the estimate's ``acc`` and
    ``jerk`` when the feedback provides them (the filters of Section 6.1.1, as the thesis does),
    otherwise from the model with the compensator state (5.42)–(5.44) and its derivative.
    """

    name = "fl-dynamic"
    integrators = ("x", "y", "z", "psi")

    def _reset_state(self, x, rates):
        n = x.shape[0]
        self.eps = np.full(n, self.params.m * self.params.g)
        self.chi = np.zeros(n)
        xe = np.column_stack([x[:, :9], self.eps, self.chi, x[:, 9:]])
        acc, jerk = self._acc_jerk(StateEstimate(x), xe)
        Kh = self.K["height"]
        for i, name in enumerate(("x", "y", "z")):
            self._set(name, bumpless(Kh, x[:, i], x[:, 6 + i], acc[:, i], jerk[:, i]))
        self._set("psi", bumpless(self.K["yaw"], x[:, 5], rates[:, 2]))

    def step(self, t: float, estimate: StateEstimate, reference: np.ndarray) -> np.ndarray:
        x, ref = check_inputs(estimate, reference, self.zeta.shape[0])
        bad = self._unsafe(x, self.eps)
        xs = np.where(bad[:, None], 0.0, x)
        rates = euler_rates(xs)
        xe = np.column_stack([xs[:, :9], np.where(bad, self.params.m * self.params.g, self.eps),
                              np.where(bad, 0.0, self.chi), xs[:, 9:]])
        acc, jerk = self._acc_jerk(estimate, xe)
        Kh, Kp = self.K["height"], self.K["yaw"]
        v = np.empty((x.shape[0], 4))
        for i, name in enumerate(("x", "y", "z")):
            v[:, i] = -(Kh[0] * x[:, i] + Kh[1] * x[:, 6 + i] + Kh[2] * acc[:, i]
                        + Kh[3] * jerk[:, i] + Kh[4] * self._z(name))
        v[:, 3] = -(Kp[0] * x[:, 5] + Kp[1] * rates[:, 2] + Kp[2] * self._z("psi"))
        u = self._fallback(x, rates)
        ok = ~bad
        chidot = np.zeros(x.shape[0])
        if ok.any():
            ubar = fl.dynamic_law(xe[ok], v[ok], self.params)  # (5.54)
            chidot[ok] = ubar[:, 0]
            u[ok, 0] = self.eps[ok]
            u[ok, 1:] = ubar[:, 1:]
        # The compensator integrates exactly over the period for a held χ̇.
        self.eps = np.where(ok, self.eps + self.chi * self.dt + 0.5 * chidot * self.dt**2,
                            self.params.m * self.params.g)
        self.chi = np.where(ok, self.chi + chidot * self.dt, 0.0)
        self._advance(x=ref[:, 0] - x[:, 0], y=ref[:, 1] - x[:, 1], z=ref[:, 2] - x[:, 2],
                      psi=ref[:, 3] - x[:, 5])
        self.last_flags = {"fl_fallback": bad}
        return u

    def _acc_jerk(self, estimate: StateEstimate, xe: np.ndarray):
        if estimate.acc is not None and estimate.jerk is not None:
            return np.asarray(estimate.acc, float), np.asarray(estimate.jerk, float)
        xi = fl.dynamic_coordinates(xe, self.params)  # (5.64): [x, ẋ, ẍ, x⁽³⁾, y, …, ψ, ψ̇]
        acc = xi[:, [2, 6, 10]]
        jerk = xi[:, [3, 7, 11]]
        return acc, jerk


class FLCascade(_FLBase):
    """``fl-cascade``: Section 5.2.3 (Tables 7.11 yaw, 7.20 rates, 7.23 position).

    Compensator state: ``eps`` = ε = T (N), reset to hover. The accelerations ``[ẍ, ÿ, z̈]`` of
    the outer chains come from the estimate's ``acc`` when provided, else from (5.42)–(5.44).
    """

    name = "fl-cascade"
    integrators = ("x", "y", "z", "dphi", "dtheta", "psi")

    def _reset_state(self, x, rates):
        self.eps = np.full(x.shape[0], self.params.m * self.params.g)
        acc = _model_acceleration(x, self.eps, self.params)
        Kh = self.K["height"]
        for i, name in enumerate(("x", "y", "z")):
            self._set(name, bumpless(Kh, x[:, i], x[:, 6 + i], acc[:, i]))
        self._set("dphi", bumpless(self.K["roll-rate"], rates[:, 0]))
        self._set("dtheta", bumpless(self.K["pitch-rate"], rates[:, 1]))
        self._set("psi", bumpless(self.K["yaw"], x[:, 5], rates[:, 2]))

    def step(self, t: float, estimate: StateEstimate, reference: np.ndarray) -> np.ndarray:
        x, ref = check_inputs(estimate, reference, self.zeta.shape[0])
        bad = self._unsafe(x, self.eps)
        xs = np.where(bad[:, None], 0.0, x)
        rates = euler_rates(xs)
        if estimate.acc is not None:
            acc = np.asarray(estimate.acc, float)
        else:
            acc = _model_acceleration(xs, self.eps, self.params)
        Kh = self.K["height"]
        vp = np.empty((x.shape[0], 3))
        for i, name in enumerate(("x", "y", "z")):
            vp[:, i] = -(Kh[0] * x[:, i] + Kh[1] * x[:, 6 + i] + Kh[2] * acc[:, i]
                         + Kh[3] * self._z(name))
        u = self._fallback(x, rates)
        ok = ~bad
        eps_dot = np.zeros(x.shape[0])
        rate_cmd = np.zeros((x.shape[0], 2))
        if ok.any():
            up = fl.translational_law(xs[ok], self.eps[ok], vp[ok], self.params)  # (5.90)
            eps_dot[ok] = up[:, 0]
            rate_cmd[ok] = up[:, 1:]
        for j, key in enumerate(("dphi", "dtheta")):
            if key in self.inner_override:
                rate_cmd[:, j] = self.inner_override[key]
        Kr, Kq, Kp = self.K["roll-rate"], self.K["pitch-rate"], self.K["yaw"]
        var = np.column_stack([
            -(Kr[0] * rates[:, 0] + Kr[1] * self._z("dphi")),
            -(Kq[0] * rates[:, 1] + Kq[1] * self._z("dtheta")),
            -(Kp[0] * x[:, 5] + Kp[1] * rates[:, 2] + Kp[2] * self._z("psi")),
        ])
        if ok.any():
            u[ok, 0] = self.eps[ok]
            u[ok, 1:] = fl.rate_law(xs[ok], var[ok], self.params)  # (5.75)
        self.eps = np.where(ok, self.eps + eps_dot * self.dt, self.params.m * self.params.g)
        self._advance(x=ref[:, 0] - x[:, 0], y=ref[:, 1] - x[:, 1], z=ref[:, 2] - x[:, 2],
                      dphi=rate_cmd[:, 0] - rates[:, 0], dtheta=rate_cmd[:, 1] - rates[:, 1],
                      psi=ref[:, 3] - x[:, 5])
        self.last_flags = {"fl_fallback": bad}
        return u
