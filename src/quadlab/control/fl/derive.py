"""Symbolic derivation of the four feedback-linearization laws of Section 5.2 (SymPy).

Every law follows Section 4.2: for outputs ``h_j`` of an input-affine system ``ẋ = f + g u``,
differentiate along ``f`` (Lie derivatives, eq. 4.27) until an input appears; that order is the
relative degree ``r_j`` (found here, not assumed). Then

* decoupling matrix ``Λ_ji = L_{g_i} L_f^{r_j-1} h_j`` (eq. 4.31),
* ``b_j = L_f^{r_j} h_j`` (eq. 4.39),
* ``β = Λ⁻¹``, ``α = -Λ⁻¹ b`` (eq. 4.40), so that ``u = α + β v`` gives ``y_j^{(r_j)} = v_j``,
* transformed coordinates ``ξ_j = [h_j, L_f h_j, …, L_f^{r_j-1} h_j]`` (eqs. 4.32–4.34, 4.45).

The four systems are built from the one symbolic model :func:`quadlab.model.symbolic.
quadrotor_model` (eqs. 3.11–3.13):

``static``         outputs ``[z, φ, θ, ψ]`` of the 12-state model, eqs. (5.12)–(5.29);
``dynamic``        two integrators on thrust (5.39), 14-state ``xe`` of (5.41), outputs
                   ``[x, y, z, ψ]``, eqs. (5.39)–(5.64);
``rate``           outputs ``[φ̇, θ̇, ψ]`` with inputs ``[τφ, τθ, τψ]``, eqs. (5.67)–(5.78);
``translational``  one integrator on thrust (5.82), inputs ``[ε̇, φ̇, θ̇]`` (5.83), ψ̇ a known
                   signal, outputs ``[x, y, z]``, eqs. (5.79)–(5.97).

To keep the results short and comparable, every expression is put in a canonical form: the
trigonometric functions are replaced by symbols (``sin_phi``, ``cos_phi``, …, with
``tan = sin/cos``), the rational function is cancelled, and its numerator is reduced modulo
``sin² + cos² = 1`` for each angle (those three polynomials are a Gröbner basis, so the remainder
is unique). Two expressions are equal as functions exactly when their canonical forms are equal,
which is how the tests compare results with the thesis's printed equations.

This module imports SymPy and is used only by :mod:`quadlab.control.fl.generate` and the tests;
the laws themselves run from the generated NumPy module.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from quadlab.model.symbolic import SymbolicModel, quadrotor_model

__all__ = [
    "ANGLE_NAMES",
    "AffineSystem",
    "FLDesign",
    "canonical",
    "derive_all",
    "io_linearize",
    "lie_derivative",
    "systems",
    "trig_symbols",
    "yaw_rate",
]

#: The Euler angles whose sine and cosine become symbols in the canonical form.
ANGLE_NAMES = ("phi", "theta", "psi")


@dataclass(frozen=True)
class AffineSystem:
    """An input-affine system ``ṡ = f(s) + g(s) u`` (eq. 4.24).

    Attributes
    ----------
    name : str
        Law name (``static``, ``dynamic``, ``rate``, ``translational``).
    states : tuple of sympy.Symbol
        State symbols, in the order of the law's state vector.
    f : sympy.Matrix, shape (n, 1)
        Drift.
    g : sympy.Matrix, shape (n, m)
        Input vector fields, one column per input.
    inputs : tuple of str
        Input names, in the column order of ``g``.
    signals : tuple of sympy.Symbol
        Known exogenous signals appearing in ``f`` (held constant by the differentiation), e.g.
        ψ̇ for the translational law.
    params : dict of str to sympy.Symbol
        Vehicle parameter symbols.
    """

    name: str
    states: tuple[sp.Symbol, ...]
    f: sp.Matrix
    g: sp.Matrix
    inputs: tuple[str, ...]
    signals: tuple[sp.Symbol, ...]
    params: dict[str, sp.Symbol]


@dataclass(frozen=True)
class FLDesign:
    """The input-output linearization of an :class:`AffineSystem`, in canonical form.

    Attributes
    ----------
    system : AffineSystem
    outputs : tuple of sympy.Expr
        The output functions ``h_j`` (in the system's own variables).
    relative_degree : tuple of int
        ``r_j`` as found by differentiation.
    xi : sympy.Matrix, shape (Σ r_j, 1)
        Transformed coordinates ``[h_1, L_f h_1, …, L_f^{r_1-1} h_1, h_2, …]`` (eq. 4.44).
    Lambda : sympy.Matrix, shape (m, m)
        Decoupling matrix (eq. 4.31).
    b : sympy.Matrix, shape (m, 1)
        ``L_f^{r_j} h_j`` (eq. 4.39).
    det : sympy.Expr
        ``det Λ``.
    alpha : sympy.Matrix, shape (m, 1)
        ``-Λ⁻¹ b`` (eq. 4.40).
    beta : sympy.Matrix, shape (m, m)
        ``Λ⁻¹`` (eq. 4.40).
    """

    system: AffineSystem
    outputs: tuple[sp.Expr, ...]
    relative_degree: tuple[int, ...]
    xi: sp.Matrix
    Lambda: sp.Matrix
    b: sp.Matrix
    det: sp.Expr
    alpha: sp.Matrix
    beta: sp.Matrix

    @property
    def name(self) -> str:
        return self.system.name


# -- canonical form ----------------------------------------------------------------------------


@cache
def trig_symbols() -> dict[str, sp.Symbol]:
    """Real symbols ``sin_phi, cos_phi, sin_theta, …`` standing for the trigonometric functions."""
    out = {}
    for a in ANGLE_NAMES:
        out[f"sin_{a}"] = sp.Symbol(f"sin_{a}", real=True)
        out[f"cos_{a}"] = sp.Symbol(f"cos_{a}", real=True)
    return out


def _trig_replacements(angles: dict[str, sp.Symbol]) -> dict[sp.Expr, sp.Expr]:
    ts = trig_symbols()
    rep: dict[sp.Expr, sp.Expr] = {}
    for name, ang in angles.items():
        s, c = ts[f"sin_{name}"], ts[f"cos_{name}"]
        rep[sp.sin(ang)] = s
        rep[sp.cos(ang)] = c
        rep[sp.tan(ang)] = s / c
        rep[sp.sec(ang)] = 1 / c
    return rep


def _groebner_basis() -> list[sp.Expr]:
    ts = trig_symbols()
    return [ts[f"sin_{a}"] ** 2 + ts[f"cos_{a}"] ** 2 - 1 for a in ANGLE_NAMES]


def _trig_gens() -> list[sp.Symbol]:
    # Lex order with each sine before its cosine: the remainder has every sine to degree <= 1.
    ts = trig_symbols()
    return [ts[f"{fn}_{a}"] for a in ANGLE_NAMES for fn in ("sin", "cos")]


def canonical(expr: sp.Expr, angles: dict[str, sp.Symbol]) -> sp.Expr:
    """Canonical form of ``expr``: trig functions of ``angles`` as symbols, reduced modulo
    ``sin² + cos² = 1``, as one cancelled fraction.

    Parameters
    ----------
    expr : sympy.Expr
        A rational function of the states, the sines, cosines and tangents of the angles, and the
        parameters.
    angles : dict of str to sympy.Symbol
        The angle symbols by name (keys from :data:`ANGLE_NAMES`).
    """
    e = sp.sympify(expr).xreplace(_trig_replacements(angles))
    leftover = e.atoms(sp.sin, sp.cos, sp.tan, sp.sec)
    if leftover:
        raise ValueError(f"trigonometric terms not in canonical form: {sorted(map(str, leftover))}")
    num, den = sp.fraction(sp.cancel(sp.together(e)))
    num = sp.reduced(sp.expand(num), _groebner_basis(), *_trig_gens(), order="lex")[1]
    # The remainder has sines to degree 1 only, so any cosine factor shared with the
    # denominator is now a polynomial factor and cancels here.
    return sp.cancel(num / den)


# -- Lie derivatives and the linearization ---------------------------------------------------


def lie_derivative(h: sp.Expr, field: sp.Matrix, states) -> sp.Expr:
    """``L_field h = ∇h · field`` (eq. 4.27)."""
    grad = sp.Matrix([h]).jacobian(sp.Matrix(states))
    return sp.expand((grad * field)[0, 0])


def io_linearize(system: AffineSystem, outputs, angles: dict[str, sp.Symbol]) -> FLDesign:
    """Input-output linearization of ``system`` for ``outputs`` (Section 4.2).

    The relative degree of each output is the first order at which some ``L_{g_i} L_f^k h_j``
    is not identically zero (eq. 4.30); Λ must then be square and not identically singular.
    """
    states = system.states
    n, m_in = system.g.shape
    if len(outputs) != m_in:
        raise ValueError(f"{system.name}: {len(outputs)} outputs for {m_in} inputs")
    rel, xi, rows, b = [], [], [], []
    for h in outputs:
        lf = sp.sympify(h)
        for k in range(n):
            xi.append(canonical(lf, angles))
            row = [
                canonical(lie_derivative(lf, system.g[:, i], states), angles) for i in range(m_in)
            ]
            if any(e != 0 for e in row):
                rel.append(k + 1)
                rows.append(row)
                b.append(canonical(lie_derivative(lf, system.f, states), angles))
                break
            lf = lie_derivative(lf, system.f, states)
        else:
            raise ValueError(f"{system.name}: output {h} has no relative degree")
    Lam = sp.Matrix(rows)
    det = sp.factor(canonical(Lam.det(method="berkowitz"), angles))
    if det == 0:
        raise ValueError(f"{system.name}: the decoupling matrix is singular everywhere")
    adj = Lam.adjugate(method="berkowitz")
    beta = Lam.applyfunc(lambda _: 0)
    for i in range(m_in):
        for j in range(m_in):
            beta[i, j] = canonical(adj[i, j] / det, angles)
    bvec = sp.Matrix(b)
    alpha = (-beta * bvec).applyfunc(lambda e: canonical(e, angles))
    return FLDesign(
        system=system,
        outputs=tuple(sp.sympify(h) for h in outputs),
        relative_degree=tuple(rel),
        xi=sp.Matrix(xi),
        Lambda=Lam,
        b=bvec,
        det=det,
        alpha=alpha,
        beta=beta,
    )


# -- the four systems ---------------------------------------------------------------------------


def _angles(model: SymbolicModel) -> dict[str, sp.Symbol]:
    return {a: model.sym(a) for a in ANGLE_NAMES}


def systems() -> dict[str, tuple[AffineSystem, tuple[sp.Expr, ...]]]:
    """The four input-affine systems of Section 5.2 with their outputs, by law name."""
    M = quadrotor_model()
    X = tuple(M.x)
    par = M.params
    s = M.sym
    phi, theta, psi = s("phi"), s("theta"), s("psi")
    eps = sp.Symbol("eps", real=True)  # ε = T, N (5.39, 5.82)
    chi = sp.Symbol("chi", real=True)  # χ = ε̇, N/s (5.39)
    psi_dot = sp.Symbol("psi_dot", real=True)  # ψ̇, known signal of the outer loop, rad/s

    # Eqs. (5.18)–(5.29): the 12-state model as it is.
    static = AffineSystem("static", X, M.f, M.g, ("T", "tau_phi", "tau_theta", "tau_psi"), (), par)

    # Eqs. (5.39)–(5.41): ε = T, ε̇ = χ, χ̇ = ū₁; xe = [x y z φ θ ψ ẋ ẏ ż ε χ p q r].
    Xe = X[:9] + (eps, chi) + X[9:]
    fe = sp.Matrix([*M.f[:6], *(M.f[6:9, 0] + M.g[6:9, 0] * eps), chi, 0, *M.f[9:]])
    ge = sp.zeros(14, 4)
    ge[10, 0] = 1
    ge[11:14, 1:4] = M.g[9:12, 1:4]
    dynamic = AffineSystem(
        "dynamic", Xe, fe, ge, ("chi_dot", "tau_phi", "tau_theta", "tau_psi"), (), par
    )

    # Eqs. (5.67)–(5.69): the 12-state model driven by the torques only (T enters no output here).
    rate = AffineSystem("rate", X, M.f, M.g[:, 1:4], ("tau_phi", "tau_theta", "tau_psi"), (), par)

    # Eqs. (5.79)–(5.84): position, velocity, attitude and ε, with [ε̇, φ̇, θ̇] as inputs and ψ̇
    # a known signal. The attitude is a state here (the thesis's ẍ, ÿ of (5.84) are functions
    # of it and ε), so ψ̇ drives ψ through the drift.
    Xp = (*X[0:3], *X[6:9], phi, theta, psi, eps)
    fp = sp.Matrix([*X[6:9], *(M.f[6:9, 0] + M.g[6:9, 0] * eps), 0, 0, psi_dot, 0])
    gp = sp.zeros(10, 3)
    gp[9, 0] = 1
    gp[6, 1] = 1
    gp[7, 2] = 1
    translational = AffineSystem(
        "translational", Xp, fp, gp, ("eps_dot", "phi_dot", "theta_dot"), (psi_dot,), par
    )
    return {
        "static": (static, (s("z"), phi, theta, psi)),
        "dynamic": (dynamic, (s("x"), s("y"), s("z"), psi)),
        "rate": (rate, (lie_derivative(phi, M.f, X), lie_derivative(theta, M.f, X), psi)),
        "translational": (translational, (s("x"), s("y"), s("z"))),
    }


@cache
def derive_all() -> dict[str, FLDesign]:
    """Derive the four laws (a few seconds; cached for the process)."""
    M = quadrotor_model()
    angles = _angles(M)
    return {
        name: io_linearize(system, outputs, angles) for name, (system, outputs) in systems().items()
    }


def yaw_rate() -> sp.Expr:
    """ψ̇ = L_f ψ of the 12-state model (third row of eq. 3.4), in canonical form."""
    M = quadrotor_model()
    return canonical(lie_derivative(M.sym("psi"), M.f, tuple(M.x)), _angles(M))
