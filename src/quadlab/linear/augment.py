"""Integral augmentation of a linear model, eqs. (4.18)–(4.23)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - python-control (with SciPy's signal, 0.8 s) is
    import control  # imported where a model is built: a report reads designs without it

__all__ = ["augment_integral"]


def augment_integral(sys: control.StateSpace) -> control.StateSpace:
    """Append the integrator ``ζ̇ = ref − C x`` of (4.18) as the last state.

    Returns the model ``Ā = [[A, 0], [−C, 0]]``, ``B̄ = [B; 0]`` of (4.21)–(4.22) with the same
    output. The reference input of (4.20) is not part of the design model. The LQR gain of this
    model is ``K̄ = [K, −k₁]`` (4.23), so the control law is ``u = −K x + k₁ ζ`` (4.19).
    """
    import control

    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    if C.shape[0] != 1:
        raise ValueError("augment_integral needs a single-output model")
    n, m = B.shape
    Ab = np.zeros((n + 1, n + 1))
    Ab[:n, :n] = A
    Ab[n, :n] = -C[0]
    Bb = np.vstack([B, np.zeros((1, m))])
    Cb = np.hstack([C, np.zeros((1, 1))])
    states = list(sys.state_labels) + [f"int_{sys.output_labels[0]}"]
    return control.ss(
        Ab,
        Bb,
        Cb,
        np.zeros((1, m)),
        states=states,
        inputs=list(sys.input_labels),
        outputs=list(sys.output_labels),
    )
