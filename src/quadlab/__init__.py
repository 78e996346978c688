"""quadlab: model, design, estimate, simulate and fly quadrotor controllers.

Conventions (fixed project-wide):

* state ``x = [x, y, z, φ, θ, ψ, ẋ, ẏ, ż, p, q, r]`` (eq. 3.9), SI units, radians;
* input ``u = [T, τφ, τθ, τψ]`` (eq. 3.10) in N and N·m;
* Z-Y-X Euler angles, z up, rotors numbered as in Fig. 1.2;
* quaternions scalar-first ``[w, x, y, z]``;
* arrays are batch-first: shape ``(..., n)``; a single vehicle is a batch of one.
"""

__version__ = "0.1.0"
