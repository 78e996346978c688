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

from quadlab.control.fl.laws import (
    COS_MARGIN,
    DYNAMIC_STATE_NAMES,
    EPS_MARGIN,
    RELATIVE_DEGREE,
    FLSingularityError,
    dynamic_alpha_beta,
    dynamic_coordinates,
    dynamic_decoupling_det,
    dynamic_decoupling_matrix,
    dynamic_law,
    dynamic_singular_rows,
    dynamic_state,
    rate_alpha_beta,
    rate_coordinates,
    rate_decoupling_det,
    rate_decoupling_matrix,
    rate_law,
    rate_singular_rows,
    static_alpha_beta,
    static_coordinates,
    static_decoupling_det,
    static_decoupling_matrix,
    static_law,
    static_singular_rows,
    translational_alpha_beta,
    translational_coordinates,
    translational_decoupling_det,
    translational_decoupling_matrix,
    translational_law,
    translational_singular_rows,
)

__all__ = [
    "COS_MARGIN",
    "DYNAMIC_STATE_NAMES",
    "EPS_MARGIN",
    "FLSingularityError",
    "RELATIVE_DEGREE",
    "dynamic_alpha_beta",
    "dynamic_coordinates",
    "dynamic_decoupling_det",
    "dynamic_decoupling_matrix",
    "dynamic_law",
    "dynamic_singular_rows",
    "dynamic_state",
    "rate_alpha_beta",
    "rate_coordinates",
    "rate_decoupling_det",
    "rate_decoupling_matrix",
    "rate_law",
    "rate_singular_rows",
    "static_alpha_beta",
    "static_coordinates",
    "static_decoupling_det",
    "static_decoupling_matrix",
    "static_law",
    "static_singular_rows",
    "translational_alpha_beta",
    "translational_coordinates",
    "translational_decoupling_det",
    "translational_decoupling_matrix",
    "translational_law",
    "translational_singular_rows",
]
