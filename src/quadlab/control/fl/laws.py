"""Checked, batched feedback-linearization laws of Section 5.2 (eqs. 5.12–5.97).

Each law is ``u = α + β v`` with ``α = -Λ⁻¹ b`` and ``β = Λ⁻¹`` (eq. 4.40), evaluated by the code
in :mod:`quadlab.control.fl._generated`, which :mod:`quadlab.control.fl.generate` writes from the
symbolic derivation of :mod:`quadlab.control.fl.derive`. This module adds what the generated code
leaves out: shape and finiteness checks, the vehicle parameters per row, broadcasting of the
batch, and the singularity guard.

Singularities
-------------
A law divides by ``cos φ``, ``cos θ`` or ``ε`` where its derivation does (the generated
``SINGULAR`` table, read off the denominators). A row is *singular* when

* ``|cos φ| < COS_MARGIN`` (1e-6: φ within 1e-6 rad of ±π/2), or
* ``|cos θ| < COS_MARGIN`` (θ within 1e-6 rad of ±π/2), or
* ``|ε| < EPS_MARGIN`` (1e-9 N of thrust in the compensator state),

for the factors that law divides by: static ``cos φ, cos θ``; dynamic ``cos φ, cos θ, ε``; rate
``cos θ``; translational ``cos φ, ε`` and ``cos θ`` (the latter from ψ̇ of eq. 3.4). The margins
only keep the arithmetic finite; they say nothing about whether the commanded inputs are feasible.
With ``check=True`` (default) a singular row raises :class:`FLSingularityError`, naming the
condition and the batch indices. With ``check=False`` those rows are returned as zeros (without
floating-point warnings) and ``*_singular_rows`` gives the mask, so a controller can substitute a
fallback. A non-finite input raises ``ValueError`` naming the argument, whatever ``check`` is.

Shapes and parameters
---------------------
States are ``(..., 12)`` (eq. 3.9) or ``(..., 14)`` for the dynamic law (eq. 5.41); ``v`` is
``(..., m)``; ``eps`` is ``(...)``. Leading axes broadcast against each other. ``params`` is one
:class:`~quadlab.model.params.VehicleParams` for every row or a
:class:`~quadlab.model.params.VehicleBatch` with one vehicle per row of the (C-order flattened)
batch.
"""

from __future__ import annotations

import numpy as np

from quadlab.constants import STATE_NAMES
from quadlab.control.fl import _generated as _gen
from quadlab.model.dynamics import param_rows
from quadlab.model.params import VehicleBatch, VehicleParams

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

Params = VehicleParams | VehicleBatch

#: A row is singular where |cos φ| or |cos θ| is below this (dimensionless).
COS_MARGIN = 1e-6
#: A row is singular where the thrust state |ε| is below this, N.
EPS_MARGIN = 1e-9

#: The extended state of the dynamic law, eq. (5.41): ε = T (N), χ = ε̇ (N/s).
DYNAMIC_STATE_NAMES = (*STATE_NAMES[:9], "eps", "chi", *STATE_NAMES[9:])

#: Vector relative degree found by the derivation: static (5.17), dynamic, rate (5.70),
#: translational.
RELATIVE_DEGREE = dict(_gen.RELATIVE_DEGREE)

_CONDITIONS = {
    "cos_phi": f"|cos φ| < {COS_MARGIN:g} (roll φ at ±π/2)",
    "cos_theta": f"|cos θ| < {COS_MARGIN:g} (pitch θ at ±π/2)",
    "eps": f"|ε| < {EPS_MARGIN:g} N (thrust state ε at 0)",
}
# Values that keep every denominator away from 0 on rows about to be discarded.
_SAFE = {"phi": 0.0, "theta": 0.0, "eps": 1.0}
_MAX_LISTED = 10


class FLSingularityError(ValueError):
    """A feedback-linearization law was evaluated where it is undefined.

    Attributes
    ----------
    function : str
        The public function that was called.
    conditions : dict of str to list
        For each violated condition (``"cos_phi"``, ``"cos_theta"``, ``"eps"``), the batch
        indices where it holds: ints for a 1-D batch, tuples for more axes, ``()`` for a single
        state.
    """

    def __init__(self, function: str, conditions: dict[str, list]):
        self.function = function
        self.conditions = conditions
        parts = []
        for cond, idx in conditions.items():
            shown = ", ".join(str(i) for i in idx[:_MAX_LISTED])
            more = f" and {len(idx) - _MAX_LISTED} more" if len(idx) > _MAX_LISTED else ""
            parts.append(f"{_CONDITIONS[cond]} at batch index [{shown}]{more}")
        super().__init__(f"{function} is singular: " + "; ".join(parts))


# -- input handling ---------------------------------------------------------------------------


def _batch_indices(mask_flat: np.ndarray, batch: tuple[int, ...]) -> list:
    flat = np.flatnonzero(mask_flat)
    if batch == ():
        return [()] if flat.size else []
    if len(batch) == 1:
        return [int(i) for i in flat]
    return [tuple(int(j) for j in np.unravel_index(i, batch)) for i in flat]


def _as_array(name: str, value, width: int | None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if width is not None and (a.ndim == 0 or a.shape[-1] != width):
        raise ValueError(f"{name} must have shape (..., {width}), got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        rows = bad.any(axis=-1) if width is not None else bad
        batch = a.shape[:-1] if width is not None else a.shape
        idx = _batch_indices(rows.reshape(-1), batch)
        raise ValueError(f"{name} has non-finite entries at batch index {idx[:_MAX_LISTED]}")
    return a


def _env(
    arrays: list[tuple[np.ndarray, tuple[str, ...] | str]],
    params: Params | None,
    *other_batches: tuple[int, ...],
):
    """Flatten and broadcast the inputs to ``n`` rows; one contiguous column per name.

    ``other_batches`` are batch shapes of further arguments (the commands ``v``) that take part
    in the broadcasting without becoming columns.
    """
    batches = [a.shape[:-1] if isinstance(names, tuple) else a.shape for a, names in arrays]
    batch = np.broadcast_shapes(*batches, *other_batches)
    n = int(np.prod(batch, dtype=int))
    env: dict[str, np.ndarray] = {}
    for a, names in arrays:
        if isinstance(names, tuple):
            cols = np.broadcast_to(a, batch + a.shape[-1:]).reshape(n, len(names)).T
            env.update(zip(names, np.ascontiguousarray(cols), strict=True))
        else:
            env[names] = np.ascontiguousarray(np.broadcast_to(a, batch).reshape(n))
    if params is not None:
        if not isinstance(params, VehicleParams | VehicleBatch):
            raise TypeError(
                f"params must be a VehicleParams or VehicleBatch, got {type(params).__name__}"
            )
        if isinstance(params, VehicleBatch) and params.size != n:
            raise ValueError(
                f"params is a VehicleBatch of {params.size} vehicles but the batch has {n} rows"
            )
        env.update(zip(("m", "Ix", "Iy", "Iz", "g"), param_rows(params, n), strict=True))
    return env, batch, n


def _singular(env: dict[str, np.ndarray], factors) -> dict[str, np.ndarray]:
    masks = {}
    for f in factors:
        if f == "cos_phi":
            masks[f] = np.abs(np.cos(env["phi"])) < COS_MARGIN
        elif f == "cos_theta":
            masks[f] = np.abs(np.cos(env["theta"])) < COS_MARGIN
        elif f == "eps":
            masks[f] = np.abs(env["eps"]) < EPS_MARGIN
        else:  # pragma: no cover - the generator admits only these three
            raise AssertionError(f"unknown singular factor {f}")
    return masks


def _factors(*functions: str) -> tuple[str, ...]:
    found = {f for fn in functions for f in _gen.SINGULAR[fn]}
    return tuple(f for f in ("cos_phi", "cos_theta", "eps") if f in found)


def _guard(caller: str, env, batch, factors, check: bool) -> np.ndarray | None:
    """Raise on singular rows, or (``check=False``) make them safe and return their mask."""
    masks = _singular(env, factors)
    if not any(m.any() for m in masks.values()):
        return None
    if check:
        raise FLSingularityError(
            caller, {f: _batch_indices(m, batch) for f, m in masks.items() if m.any()}
        )
    bad = np.logical_or.reduce(list(masks.values()))
    for name, safe in _SAFE.items():
        if name in env:
            env[name] = np.where(bad, safe, env[name])
    return bad


def _call(fn: str, env: dict[str, np.ndarray]):
    return getattr(_gen, fn)(*(env[a] for a in _gen.ARGUMENTS[fn]))


def _finish(out: np.ndarray, bad: np.ndarray | None, batch: tuple[int, ...]) -> np.ndarray:
    if bad is not None:
        out[bad] = 0.0
    return out.reshape(batch + out.shape[1:])


def _evaluate(caller: str, fn: str, env, batch, check: bool):
    bad = _guard(caller, env, batch, _factors(fn), check)
    res = _call(fn, env)
    if isinstance(res, tuple):
        return tuple(_finish(r, bad, batch) for r in res)
    return _finish(res, bad, batch)


def _apply(alpha: np.ndarray, beta: np.ndarray, v: np.ndarray) -> np.ndarray:
    return alpha + np.einsum("...ij,...j->...i", beta, v)


def _law(caller: str, fn: str, env, batch, v: np.ndarray, check: bool) -> np.ndarray:
    alpha, beta = _evaluate(caller, fn, env, batch, check)
    return _apply(alpha, beta, np.broadcast_to(v, alpha.shape))


def _mask(env, batch, n, factors) -> np.ndarray:
    masks = _singular(env, factors)
    return np.logical_or.reduce([np.zeros(n, bool), *masks.values()]).reshape(batch)


# -- static law, Section 5.2.1 ------------------------------------------------------------------


def static_law(x, v, params: Params, *, check: bool = True) -> np.ndarray:
    """Static feedback-linearizing law of the altitude and attitude, eqs. (5.20)–(5.28).

    ``u = α(x) + β(x) v`` makes ``[z̈, φ̈, θ̈, ψ̈] = v`` exactly for the model (3.11)–(3.13).

    Parameters
    ----------
    x : array_like, shape (..., 12)
        State ``[x, y, z, φ, θ, ψ, ẋ, ẏ, ż, p, q, r]`` (m, rad, m/s, rad/s).
    v : array_like, shape (..., 4)
        Commanded ``[z̈, φ̈, θ̈, ψ̈]`` (m/s², rad/s²).
    params : VehicleParams or VehicleBatch
    check : bool
        Raise :class:`FLSingularityError` at ``|cos φ|`` or ``|cos θ| < COS_MARGIN``; if False,
        return zeros on those rows (see :func:`static_singular_rows`).

    Returns
    -------
    ndarray, shape (..., 4)
        ``u = [T, τφ, τθ, τψ]`` (N, N·m).
    """
    x = _as_array("x", x, 12)
    v = _as_array("v", v, 4)
    env, batch, _ = _env([(x, STATE_NAMES)], params, v.shape[:-1])
    return _law("static_law", "static_alpha_beta", env, batch, v, check)


def static_alpha_beta(x, params: Params, *, check: bool = True):
    """``α(x)`` (..., 4) and ``β(x)`` (..., 4, 4) of eqs. (5.23)–(5.28); ``β = Λ⁻¹``."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], params)
    return _evaluate("static_alpha_beta", "static_alpha_beta", env, batch, check)


def static_decoupling_matrix(x, params: Params, *, check: bool = True) -> np.ndarray:
    """Decoupling matrix ``Λ(x)`` of eq. (5.21), shape (..., 4, 4); divides by ``cos θ``."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], params)
    return _evaluate("static_decoupling_matrix", "static_decoupling_matrix", env, batch, check)


def static_decoupling_det(x, params: Params, *, check: bool = True) -> np.ndarray:
    """``det Λ(x) = cos φ / (Ix Iy Iz m)``, eq. (5.22), shape (...); 1/(kg³·m⁶)."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], params)
    return _evaluate("static_decoupling_det", "static_decoupling_det", env, batch, check)


def static_coordinates(x, *, check: bool = True) -> np.ndarray:
    """Linearizing coordinates ``[z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇]`` of eq. (5.29), shape (..., 8).

    ``η̇ = T(η) ω`` (eq. 3.4), so ``cos θ`` is guarded.
    """
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], None)
    return _evaluate("static_coordinates", "static_coordinates", env, batch, check)


def static_singular_rows(x) -> np.ndarray:
    """Bool mask (...) of the rows where :func:`static_law` is singular."""
    env, batch, n = _env([(_as_array("x", x, 12), STATE_NAMES)], None)
    return _mask(env, batch, n, _factors("static_alpha_beta"))


# -- dynamic law, Section 5.2.2 -----------------------------------------------------------------


def dynamic_state(x, eps, chi) -> np.ndarray:
    """The extended state ``xe`` of eq. (5.41) from ``x`` (..., 12), ``ε`` (N) and ``χ = ε̇`` (N/s).

    Returns shape (..., 14): ``[x, y, z, φ, θ, ψ, ẋ, ẏ, ż, ε, χ, p, q, r]``.
    """
    x = _as_array("x", x, 12)
    eps = _as_array("eps", eps, None)
    chi = _as_array("chi", chi, None)
    batch = np.broadcast_shapes(x.shape[:-1], eps.shape, chi.shape)
    xb = np.broadcast_to(x, batch + (12,))
    tail = np.stack([np.broadcast_to(eps, batch), np.broadcast_to(chi, batch)], axis=-1)
    return np.concatenate([xb[..., :9], tail, xb[..., 9:]], axis=-1)


def dynamic_law(xe, v, params: Params, *, check: bool = True) -> np.ndarray:
    """Dynamic feedback-linearizing law of position and yaw, eqs. (5.39)–(5.63).

    With the compensator ``ε = T, ε̇ = χ, χ̇ = ū₁`` (5.39), ``ū = α(xe) + β(xe) v`` makes
    ``[x⁽⁴⁾, y⁽⁴⁾, z⁽⁴⁾, ψ̈] = v`` exactly.

    Parameters
    ----------
    xe : array_like, shape (..., 14)
        Extended state of eq. (5.41), see :data:`DYNAMIC_STATE_NAMES` and :func:`dynamic_state`.
    v : array_like, shape (..., 4)
        Commanded ``[x⁽⁴⁾, y⁽⁴⁾, z⁽⁴⁾, ψ̈]`` (m/s⁴, m/s⁴, m/s⁴, rad/s²).
    params : VehicleParams or VehicleBatch
    check : bool
        Raise :class:`FLSingularityError` at ``|cos φ|``, ``|cos θ| < COS_MARGIN`` or
        ``|ε| < EPS_MARGIN``; if False, return zeros on those rows.

    Returns
    -------
    ndarray, shape (..., 4)
        ``ū = [χ̇, τφ, τθ, τψ]`` (N/s², N·m), eq. (5.40). The thrust applied is ``T = ε``.
    """
    xe = _as_array("xe", xe, 14)
    v = _as_array("v", v, 4)
    env, batch, _ = _env([(xe, DYNAMIC_STATE_NAMES)], params, v.shape[:-1])
    return _law("dynamic_law", "dynamic_alpha_beta", env, batch, v, check)


def dynamic_alpha_beta(xe, params: Params, *, check: bool = True):
    """``α(xe)`` (..., 4) and ``β(xe)`` (..., 4, 4) of eqs. (5.54)–(5.63)."""
    env, batch, _ = _env([(_as_array("xe", xe, 14), DYNAMIC_STATE_NAMES)], params)
    return _evaluate("dynamic_alpha_beta", "dynamic_alpha_beta", env, batch, check)


def dynamic_decoupling_matrix(xe, params: Params, *, check: bool = True) -> np.ndarray:
    """Decoupling matrix ``Λ(xe)`` of eqs. (5.48)–(5.52), shape (..., 4, 4)."""
    env, batch, _ = _env([(_as_array("xe", xe, 14), DYNAMIC_STATE_NAMES)], params)
    return _evaluate("dynamic_decoupling_matrix", "dynamic_decoupling_matrix", env, batch, check)


def dynamic_decoupling_det(xe, params: Params, *, check: bool = True) -> np.ndarray:
    """``det Λ(xe) = cos φ ε² / (Ix Iy Iz m³ cos θ)``, eq. (5.53), shape (...)."""
    env, batch, _ = _env([(_as_array("xe", xe, 14), DYNAMIC_STATE_NAMES)], params)
    return _evaluate("dynamic_decoupling_det", "dynamic_decoupling_det", env, batch, check)


def dynamic_coordinates(xe, params: Params, *, check: bool = True) -> np.ndarray:
    """Linearizing coordinates of eq. (5.64), shape (..., 14).

    ``[x, ẋ, ẍ, x⁽³⁾, y, ẏ, ÿ, y⁽³⁾, z, ż, z̈, z⁽³⁾, ψ, ψ̇]`` (m, m/s, m/s², m/s³, rad, rad/s).
    """
    env, batch, _ = _env([(_as_array("xe", xe, 14), DYNAMIC_STATE_NAMES)], params)
    return _evaluate("dynamic_coordinates", "dynamic_coordinates", env, batch, check)


def dynamic_singular_rows(xe) -> np.ndarray:
    """Bool mask (...) of the rows where :func:`dynamic_law` is singular."""
    env, batch, n = _env([(_as_array("xe", xe, 14), DYNAMIC_STATE_NAMES)], None)
    return _mask(env, batch, n, _factors("dynamic_alpha_beta"))


# -- fl-cascade inner (angle-rate) law, Section 5.2.3 -----------------------------------------


def rate_law(x, v, params: Params, *, check: bool = True) -> np.ndarray:
    """Angle-rate law of the fl-cascade inner loop, eqs. (5.67)–(5.77).

    ``τ = α(x) + β(x) v`` makes ``[φ̈, θ̈, ψ̈] = v`` exactly (outputs ``[φ̇, θ̇, ψ]``, relative
    degrees [1, 1, 2]).

    Parameters
    ----------
    x : array_like, shape (..., 12)
        State of eq. (3.9).
    v : array_like, shape (..., 3)
        Commanded ``[φ̈, θ̈, ψ̈]``, rad/s².
    params : VehicleParams or VehicleBatch
    check : bool
        Raise :class:`FLSingularityError` at ``|cos θ| < COS_MARGIN``; if False, zeros there.

    Returns
    -------
    ndarray, shape (..., 3)
        ``[τφ, τθ, τψ]``, N·m. The thrust is set by the outer loop.
    """
    x = _as_array("x", x, 12)
    v = _as_array("v", v, 3)
    env, batch, _ = _env([(x, STATE_NAMES)], params, v.shape[:-1])
    return _law("rate_law", "rate_alpha_beta", env, batch, v, check)


def rate_alpha_beta(x, params: Params, *, check: bool = True):
    """``α(x)`` (..., 3) and ``β(x)`` (..., 3, 3) of eqs. (5.75)–(5.77)."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], params)
    return _evaluate("rate_alpha_beta", "rate_alpha_beta", env, batch, check)


def rate_decoupling_matrix(x, params: Params, *, check: bool = True) -> np.ndarray:
    """Decoupling matrix ``Λ(x)`` of eq. (5.72), shape (..., 3, 3)."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], params)
    return _evaluate("rate_decoupling_matrix", "rate_decoupling_matrix", env, batch, check)


def rate_decoupling_det(x, params: Params, *, check: bool = True) -> np.ndarray:
    """``det Λ(x) = 1 / (Ix Iy Iz cos θ)``, eq. (5.74), shape (...)."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], params)
    return _evaluate("rate_decoupling_det", "rate_decoupling_det", env, batch, check)


def rate_coordinates(x, *, check: bool = True) -> np.ndarray:
    """Linearizing coordinates ``[φ̇, θ̇, ψ, ψ̇]`` of eq. (5.78), shape (..., 4)."""
    env, batch, _ = _env([(_as_array("x", x, 12), STATE_NAMES)], None)
    return _evaluate("rate_coordinates", "rate_coordinates", env, batch, check)


def rate_singular_rows(x) -> np.ndarray:
    """Bool mask (...) of the rows where :func:`rate_law` is singular."""
    env, batch, n = _env([(_as_array("x", x, 12), STATE_NAMES)], None)
    return _mask(env, batch, n, _factors("rate_alpha_beta"))


# -- fl-cascade outer (translational) law, Section 5.2.3 ---------------------------------------


def _translational_env(x, eps, params):
    x = _as_array("x", x, 12)
    eps = _as_array("eps", eps, None)
    return _env([(x, STATE_NAMES), (eps, "eps")], params)


_TRANSLATIONAL_FACTORS = _factors("yaw_rate", "translational_alpha_beta")


def _translational_alpha_beta(caller: str, env, batch, check: bool):
    # ψ̇ is the known signal of the outer loop (5.85)–(5.87), here from the state via (3.4).
    bad = _guard(caller, env, batch, _TRANSLATIONAL_FACTORS, check)
    env["psi_dot"] = _call("yaw_rate", env)
    alpha, beta = _call("translational_alpha_beta", env)
    return _finish(alpha, bad, batch), _finish(beta, bad, batch)


def translational_law(x, eps, v, params: Params, *, check: bool = True) -> np.ndarray:
    """Translational law of the fl-cascade outer loop, eqs. (5.79)–(5.96).

    With one integrator on thrust, ``ε = T, ε̇ = ū_p1`` (5.82), and the Euler rates ``φ̇, θ̇`` as
    inputs (5.83), ``ū_p = α + β v`` makes ``[x⁽³⁾, y⁽³⁾, z⁽³⁾] = v`` exactly, with ψ̇ taken from
    the state through eq. (3.4) as a known signal.

    Parameters
    ----------
    x : array_like, shape (..., 12)
        State of eq. (3.9) (its attitude and body rates are used).
    eps : array_like, shape (...)
        Thrust state ε, N.
    v : array_like, shape (..., 3)
        Commanded jerk ``[x⁽³⁾, y⁽³⁾, z⁽³⁾]``, m/s³.
    params : VehicleParams or VehicleBatch
    check : bool
        Raise :class:`FLSingularityError` at ``|cos φ|``, ``|cos θ| < COS_MARGIN`` or
        ``|ε| < EPS_MARGIN``; if False, zeros there.

    Returns
    -------
    ndarray, shape (..., 3)
        ``[ε̇, φ̇_cmd, θ̇_cmd]`` (N/s, rad/s, rad/s).
    """
    x = _as_array("x", x, 12)
    eps = _as_array("eps", eps, None)
    v = _as_array("v", v, 3)
    env, batch, _ = _env([(x, STATE_NAMES), (eps, "eps")], params, v.shape[:-1])
    alpha, beta = _translational_alpha_beta("translational_law", env, batch, check)
    return _apply(alpha, beta, np.broadcast_to(v, alpha.shape))


def translational_alpha_beta(x, eps, params: Params, *, check: bool = True):
    """``α(x, ε)`` (..., 3) and ``β(x, ε)`` (..., 3, 3) of eqs. (5.90)–(5.96), ψ̇ from (3.4)."""
    env, batch, _ = _translational_env(x, eps, params)
    return _translational_alpha_beta("translational_alpha_beta", env, batch, check)


def translational_decoupling_matrix(x, eps, params: Params, *, check: bool = True) -> np.ndarray:
    """Decoupling matrix ``Λ(x, ε)`` of eq. (5.88), shape (..., 3, 3); columns ε̇, φ̇, θ̇."""
    env, batch, _ = _translational_env(x, eps, params)
    return _evaluate(
        "translational_decoupling_matrix", "translational_decoupling_matrix", env, batch, check
    )


def translational_decoupling_det(x, eps, params: Params, *, check: bool = True) -> np.ndarray:
    """``det Λ(x, ε) = cos φ ε² / m³``, eq. (5.89), shape (...)."""
    env, batch, _ = _translational_env(x, eps, params)
    return _evaluate(
        "translational_decoupling_det", "translational_decoupling_det", env, batch, check
    )


def translational_coordinates(x, eps, params: Params, *, check: bool = True) -> np.ndarray:
    """Linearizing coordinates ``[x, ẋ, ẍ, y, ẏ, ÿ, z, ż, z̈]`` of eq. (5.97), shape (..., 9).

    ``ẍ, ÿ, z̈`` follow from the attitude and ε (eqs. 5.42–5.44).
    """
    env, batch, _ = _translational_env(x, eps, params)
    return _evaluate("translational_coordinates", "translational_coordinates", env, batch, check)


def translational_singular_rows(x, eps) -> np.ndarray:
    """Bool mask (...) of the rows where :func:`translational_law` is singular."""
    env, batch, n = _translational_env(x, eps, None)
    return _mask(env, batch, n, _TRANSLATIONAL_FACTORS)
