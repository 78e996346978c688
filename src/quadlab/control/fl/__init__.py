"""Feedback-linearization laws of Section 5.2, derived symbolically and run as batched NumPy.

Four laws, each ``u = α + β v`` (eq. 4.40) with the decoupling matrix, its determinant, ``(α, β)``,
the linearizing coordinates ξ and a singular-row mask exposed for controllers and checks:

* ``static_law(x, v, params)`` — altitude and attitude, outputs ``[z, φ, θ, ψ]`` (5.20)–(5.29);
* ``dynamic_law(xe, v, params)`` — position and yaw through two thrust integrators (5.39)–(5.64);
* ``rate_law(x, v, params)`` — fl-cascade inner loop, outputs ``[φ̇, θ̇, ψ]`` (5.67)–(5.78);
* ``translational_law(x, eps, v, params)`` — fl-cascade outer loop, outputs ``[x, y, z]``
  with inputs ``[ε̇, φ̇, θ̇]`` (5.79)–(5.97).

See :mod:`quadlab.control.fl.laws` for shapes, parameters and the singularity margins, and
``docs/feedback-linearization.md`` for the derivation. Importing this package does not import
SymPy; :mod:`quadlab.control.fl.derive` and :mod:`quadlab.control.fl.generate` do.
"""

from quadlab.control.fl import laws as _laws
from quadlab.control.fl.laws import *  # noqa: F403 — the package's API is the laws module's

__all__ = list(_laws.__all__)
