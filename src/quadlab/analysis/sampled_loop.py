"""The sampled closed loops of one LQR subsystem with integral action (4.18)–(4.23), as the
controllers run them: one model of the integral law shared by the frequency responses of
Fig. 7.7 (:mod:`quadlab.analysis.bode`) and the noise sensitivity of the tuning
(:mod:`quadlab.studies.tune`).

The law is ``u_k = −K_s s_k − K_ζ ζ_k`` on the measured state ``s`` with the integrator of
:class:`~quadlab.control.IntegratorBank`: ``ζ_k = ζ_{k−1} + dt (r_{k−1} − y_k)``
(``"backward"``, the default) or ``… − y_{k−1}`` (``"forward"``). With the backward rule the
newest output enters ``u_k`` directly: :func:`integral_read_out` gives that feed-through, once,
for both users.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from quadlab.constants import DEFAULT_DT
from quadlab.control import INTEGRATOR_RULES
from quadlab.sensors.defaults import (
    ACCEL_VARIANCE,
    GYRO_VARIANCE,
    MOCAP_ATTITUDE_VARIANCE,
    MOCAP_POSITION_VARIANCE,
)

if TYPE_CHECKING:  # pragma: no cover - python-control (with SciPy's signal, 0.8 s) is
    import control  # imported where a model is built: a report reads designs without it

__all__ = [
    "integral_loop_controller",
    "integral_read_out",
    "noise_loop",
    "noise_sensitivity",
    "noise_std",
    "zoh_full_state",
]


def integral_read_out(Kx, Kz, C, dt: float, rule: str = "backward") -> np.ndarray:
    """The gain ``G`` of ``u_k = G x̃_k − K_ζ q_k`` on the current measurement.

    With ``q_k = ζ_{k−1} (+ dt r_{k−1})`` the state the integrator carries into sample k, the
    backward rule ``ζ_k = q_k − dt C x̃_k`` gives ``G = −K_x + dt K_ζ C``; the forward rule
    (``ζ_k`` known before ``y_k``) ``G = −K_x``.

    Parameters
    ----------
    Kx : ndarray (m, n)
        State-feedback part of the gain.
    Kz : ndarray (m, 1)
        Integrator gain.
    C : ndarray (1, n)
        The regulated output ``y = C x``.
    dt : float
        Controller period, s.
    rule : {"backward", "forward"}

    Returns
    -------
    ndarray (m, n)
    """
    if rule not in INTEGRATOR_RULES:
        raise ValueError(f"integrator rule must be one of {INTEGRATOR_RULES}, got {rule!r}")
    Kx = np.asarray(Kx, dtype=float)
    if rule == "forward":
        return -Kx
    return -Kx + dt * np.asarray(Kz, dtype=float) @ np.asarray(C, dtype=float)


def integral_loop_controller(
    K: np.ndarray, dt: float, rule: str = "backward", name: str = "ctrl", noise: bool = True
) -> control.StateSpace:
    """One LQR loop with integral action (4.18)–(4.23) as a discrete state-space block.

    The law is ``u_k = −K_s s_k − K_ζ ζ_k`` on the loop's measured sub-state ``s`` (first entry
    the regulated output ``y``), ``K = [K_s, K_ζ]`` (``K_ζ = −k₁``), with the integrator of
    :class:`~quadlab.control.IntegratorBank`: the reference is held over the period
    and ``ζ_k = ζ_{k−1} + dt (r_{k−1} − y_k)`` (``"backward"``) or ``… − y_{k−1}``
    (``"forward"``). The block's state is ``q_k = ζ_{k−1} + dt r_{k−1}`` (backward; then
    ``ζ_k = q_k − dt y_k``) or ``q_k = ζ_k`` (forward).

    Parameters
    ----------
    K : ndarray (n + 1,)
        The gain row of the integral-augmented design.
    dt : float
        Controller period, s.
    rule : {"backward", "forward"}
    name : str
        Prefix of the block's signal names.
    noise : bool
        Add an input ``{name}.n`` added to the measured ``y`` (feedback and integrator).

    Returns
    -------
    control.StateSpace
        Discrete (``dt``), named ``name``; inputs ``[r, s0 … s{n-1}, (n)]``, output ``u``.
    """
    import control

    if rule not in INTEGRATOR_RULES:
        raise ValueError(f"integrator rule must be one of {INTEGRATOR_RULES}, got {rule!r}")
    K = np.asarray(K, dtype=float).reshape(-1)
    Ks, Kz = K[:-1], float(K[-1])
    n = Ks.size
    # State update q⁺ = q + dt·r − dt·y_meas (both rules); only ζ's read-out differs.
    B = np.concatenate([[dt, -dt], np.zeros(n - 1), [-dt] if noise else []])[None, :]
    # ζ_k = q_k − dt·y_k (backward) feeds y_k straight through: the read-out of the loop law.
    e0 = np.eye(1, n)
    G = integral_read_out(Ks[None, :], np.array([[Kz]]), e0, dt, rule)[0]
    D = np.concatenate([[0.0], G, [G[0]] if noise else []])[None, :]
    inputs = ["r"] + [f"s{i}" for i in range(n)] + (["n"] if noise else [])
    return control.ss(
        [[1.0]],
        B,
        [[-Kz]],
        D,
        dt,
        inputs=inputs,
        outputs=["u"],
        states=["q"],
        name=name,
    )


def zoh_full_state(sys_c: control.StateSpace, dt: float, prefix: str) -> control.StateSpace:
    """ZOH discretization with every state as an output (the loops measure full state)."""
    import control

    n = sys_c.nstates
    full = control.ss(sys_c.A, sys_c.B, np.eye(n), np.zeros((n, sys_c.ninputs)))
    sys_d = control.c2d(full, dt, "zoh")
    return control.ss(
        sys_d.A,
        sys_d.B,
        sys_d.C,
        sys_d.D,
        dt,
        inputs=["u"],
        outputs=[f"x{i}" for i in range(n)],
        states=[f"s{i}" for i in range(n)],
        name=prefix,
    )


def noise_std(labels: Sequence[str], dt: float = DEFAULT_DT) -> np.ndarray:
    """Standard deviation of the measurement noise on each fed-back state, per control sample.

    From the thesis's measured sensor noise (Tables 7.27–7.29, :mod:`quadlab.sensors.defaults`):
    positions from motion capture, angles from the mocap attitude (1 mrad, chosen there),
    angle rates from the gyroscope, vertical acceleration from the accelerometer. A state no
    sensor measures is taken as the backward difference of the one below it at the control
    period, ``σ_v = √2 σ / dt`` (velocities from positions, jerk from acceleration).

    Parameters
    ----------
    labels : sequence of str
        State labels of a subsystem model (:mod:`quadlab.linear`), without the integrator.
    dt : float
        Control period, s.

    Returns
    -------
    ndarray (n,)
        In the units of each state.
    """
    sp = np.sqrt(MOCAP_POSITION_VARIANCE)
    sa = np.sqrt(MOCAP_ATTITUDE_VARIANCE)
    sg = np.sqrt(GYRO_VARIANCE)
    sacc = np.sqrt(ACCEL_VARIANCE)
    diff = math.sqrt(2.0) / dt
    table = {
        "x_b": sp[0],
        "u_b": diff * sp[0],
        "y_b": sp[1],
        "v_b": diff * sp[1],
        "z": sp[2],
        "vz": diff * sp[2],
        "d1_z": diff * sp[2],
        "d2_z": sacc[2],
        "d3_z": diff * sacc[2],
        "phi": sa[0],
        "theta": sa[1],
        "psi": sa[2],
        "dphi": sg[0],
        "d1_phi": sg[0],
        "dtheta": sg[1],
        "d1_theta": sg[1],
        "dpsi": sg[2],
        "d1_psi": sg[2],
    }
    unknown = [s for s in labels if s not in table]
    if unknown:
        raise ValueError(f"no measurement-noise level for state(s) {unknown}; known: {list(table)}")
    return np.array([float(table[s]) for s in labels])


def noise_loop(base: control.StateSpace, K, integral: bool, dt: float):
    """``(A, B, C, D)`` of one subsystem's sampled loop from state-measurement noise to its input.

    The plant is sampled with zero-order hold at ``dt``; the control law is the one the
    controllers run, ``u_k = −K_x x̃_k − K_ζ ζ_k`` with ``x̃ = x + n`` and the backward
    integrator ``ζ_k = ζ_{k−1} − dt C x̃_k`` of (4.18) (reference zero;
    :class:`~quadlab.control.IntegratorBank`). Loop state ``[x_k; ζ_{k−1}]``, input
    ``n_k``, output ``u_k``. Without integral action ``u_k = −K x̃_k``.
    """
    import control

    d = control.c2d(base, dt, method="zoh")
    Ad, Bd, C = np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    n = Ad.shape[0]
    if not integral:
        return Ad - Bd @ K, -Bd @ K, -K, -K
    Kx, Kz = K[:, :n], K[:, n:]
    G = integral_read_out(Kx, Kz, C, dt, "backward")  # u_k = G x̃_k − K_ζ ζ_{k−1}
    A_cl = np.block([[Ad + Bd @ G, -Bd @ Kz], [-dt * C, np.eye(1)]])
    B_cl = np.vstack([Bd @ G, -dt * C])
    return A_cl, B_cl, np.hstack([G, -Kz]), G


def noise_sensitivity(
    base: control.StateSpace,
    K,
    sigma,
    *,
    integral: bool = True,
    dt: float = DEFAULT_DT,
) -> float:
    """H2 norm of the discrete closed loop from measurement noise to the subsystem's input.

    With white noise of standard deviation ``sigma[i]`` on each fed-back state (and none on the
    integrator, which lives in the controller), this is the RMS of the input ``u`` it causes in
    steady state, in the input's units (:func:`noise_loop` gives the loop; python-control's
    ``norm(sys, p=2)`` the norm). ``inf`` if the sampled loop is unstable.

    Parameters
    ----------
    base : control.StateSpace
        The continuous subsystem model without integrator (:mod:`quadlab.linear`).
    K : array_like (1, n) or (1, n + 1)
        Gain of ``u = −K x̄`` (4.23), integrator last if ``integral``.
    sigma : array_like (n,)
        Noise standard deviation per state and sample (:func:`noise_std`).
    integral : bool
        Whether ``K`` carries the integrator gain.
    dt : float
        Control period, s.
    """
    import control

    A_cl, B_cl, C_cl, D_cl = noise_loop(base, K, integral, dt)
    if np.max(np.abs(np.linalg.eigvals(A_cl))) >= 1.0:
        return math.inf
    S = np.diag(np.asarray(sigma, dtype=float))
    sys = control.ss(A_cl, B_cl @ S, C_cl, D_cl @ S, dt)
    return float(control.norm(sys, p=2))
