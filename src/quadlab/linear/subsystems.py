"""Hover linearization (Section 3.4), outer-loop models (5.5), (5.8), and the integrator chains
that feedback linearization produces ((5.32), (5.65), (5.98), (5.100)).

Every model is a python-control :class:`control.StateSpace` built from a
:class:`~quadlab.model.params.VehicleParams`, with named states, input and output. Models are
continuous-time; the sampled-data design happens in :mod:`quadlab.control.lqr`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from quadlab.model.params import VehicleParams

if TYPE_CHECKING:  # pragma: no cover - python-control (with SciPy's signal, 0.8 s) is
    import control  # imported where a model is built: a report reads designs without it

__all__ = [
    "double_integrator",
    "height",
    "pitch",
    "roll",
    "yaw",
    "x_inertial",
    "y_inertial",
    "x_outer",
    "y_outer",
    "integrator_chain",
]


def _ss(A, B, C, states, inp, out) -> control.StateSpace:
    import control

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    C = np.asarray(C, dtype=float).reshape(1, A.shape[0])
    D = np.zeros((1, B.shape[1]))
    return control.ss(A, B, C, D, states=list(states), inputs=[inp], outputs=[out])


def double_integrator(gain: float, states, inp: str, out: str) -> control.StateSpace:
    """``ẋ1 = x2, ẋ2 = gain·u``, output x1: the shape of (3.23), (3.32), (3.45), (3.57), (5.5)."""
    return _ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [gain]], [[1.0, 0.0]], states, inp, out)


def height(p: VehicleParams) -> control.StateSpace:
    """Eq. (3.23): ``x_z = [z, ż]``, ``u_z = T − m g`` (N), output z (m)."""
    return double_integrator(1.0 / p.m, ("z", "vz"), "u_z", "z")


def pitch(p: VehicleParams) -> control.StateSpace:
    """Eq. (3.32): ``x_θ = [θ, θ̇]``, ``u_θ = τθ`` (N·m), output θ (rad)."""
    return double_integrator(1.0 / p.Iy, ("theta", "dtheta"), "tau_theta", "theta")


def roll(p: VehicleParams) -> control.StateSpace:
    """Eq. (3.45): ``x_φ = [φ, φ̇]``, ``u_φ = τφ`` (N·m), output φ (rad)."""
    return double_integrator(1.0 / p.Ix, ("phi", "dphi"), "tau_phi", "phi")


def yaw(p: VehicleParams) -> control.StateSpace:
    """Eq. (3.57): ``x_ψ = [ψ, ψ̇]``, ``u_ψ = τψ`` (N·m), output ψ (rad)."""
    return double_integrator(1.0 / p.Iz, ("psi", "dpsi"), "tau_psi", "psi")


def _inertial(sign: float, inertia: float, g: float, names, inp: str) -> control.StateSpace:
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, 2] = sign * g
    A[2, 3] = 1.0
    B = np.zeros((4, 1))
    B[3, 0] = 1.0 / inertia
    C = np.zeros((1, 4))
    C[0, 0] = 1.0
    return _ss(A, B, C, names, inp, names[0])


def x_inertial(p: VehicleParams) -> control.StateSpace:
    """Eq. (3.39): ``x_x = [ᴮx_I, u, θ, θ̇]``, ``u_x = τθ``; ``u̇ = g θ`` (3.37)."""
    return _inertial(+1.0, p.Iy, p.g, ("x_b", "u_b", "theta", "dtheta"), "tau_theta")


def y_inertial(p: VehicleParams) -> control.StateSpace:
    """Eq. (3.51): ``x_y = [ᴮy_I, v, φ, φ̇]``, ``u_y = τφ``; ``v̇ = −g φ`` (3.49)."""
    return _inertial(-1.0, p.Ix, p.g, ("y_b", "v_b", "phi", "dphi"), "tau_phi")


def x_outer(p: VehicleParams) -> control.StateSpace:
    """Eq. (5.5): ``x_x° = [ᴮx_I, u]``, input θ (rad) as a command to the inner loop."""
    return double_integrator(p.g, ("x_b", "u_b"), "theta", "x_b")


def y_outer(p: VehicleParams) -> control.StateSpace:
    """Eq. (5.8): ``x_y° = [ᴮy_I, v]``, input φ (rad) as a command to the inner loop."""
    return double_integrator(-p.g, ("y_b", "v_b"), "phi", "y_b")


def integrator_chain(r: int, name: str = "y") -> control.StateSpace:
    """A chain of ``r`` integrators ``y⁽ʳ⁾ = v``: what feedback linearization leaves.

    (5.32) uses r = 2 (altitude and attitude), (5.65) r = 4 (position) and 2 (yaw),
    (5.98) r = 1 (angle rates) and 2 (yaw), (5.100) r = 3 (position).
    """
    if int(r) != r or r < 1:
        raise ValueError(f"integrator_chain: r must be an integer >= 1, got {r!r}")
    r = int(r)
    A = np.eye(r, k=1)
    B = np.zeros((r, 1))
    B[-1, 0] = 1.0
    C = np.zeros((1, r))
    C[0, 0] = 1.0
    states = [name] + [f"d{k}_{name}" for k in range(1, r)]
    return _ss(A, B, C, states, f"v_{name}", name)
