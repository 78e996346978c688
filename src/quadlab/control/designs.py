"""The thesis's LQR designs for every architecture (Chapter 7), and the machinery to redo them.

Each subsystem couples a linear model (from :mod:`quadlab.linear`), diagonal weights Q and R
from the thesis's tables, and the discrete closed-loop eigenvalues the thesis prints. The design
is ``lqrd`` at dt = 0.01 s on the integral-augmented model, integrator state last
(docs/errata.md item 6). Q and R can be overridden per subsystem from a TOML file::

    [design.lqr-cascade.height]
    Q = [5, 1, 3]          # the diagonal, or a full matrix [[...], ...]
    R = [3]
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from quadlab.constants import ARCHITECTURES, DEFAULT_DT, EIGENVALUE_TOLERANCE
from quadlab.control.lqr import DesignError, lqrd
from quadlab.linear import (
    augment_integral,
    height,
    integrator_chain,
    pitch,
    roll,
    x_inertial,
    x_outer,
    y_inertial,
    y_outer,
    yaw,
)
from quadlab.model.params import VehicleParams

if TYPE_CHECKING:  # pragma: no cover - python-control (with SciPy's signal, 0.8 s) is
    import control  # imported where a model is built: a report reads designs without it

__all__ = [
    "SubsystemSpec",
    "SubsystemDesign",
    "ArchitectureDesign",
    "SUBSYSTEMS",
    "EIGENVALUE_TOLERANCE",
    "design_architecture",
    "design_all",
    "weights_from_config",
]


def _pm(re: float, im: float) -> tuple[complex, complex]:
    return (complex(re, im), complex(re, -im))


@dataclass(frozen=True)
class SubsystemSpec:
    """One subsystem of one architecture, as the thesis designs it."""

    name: str
    model: Callable[[VehicleParams], control.StateSpace]
    model_ref: str
    Q: tuple[float, ...]
    R: tuple[float, ...]
    weights_table: str
    integral: bool = True
    thesis_eigenvalues: tuple[complex, ...] | None = None
    eigenvalues_table: str | None = None
    #: Why a printed value does not reproduce (docs/errata.md item 7), if it does not.
    errata: str | None = None


def _chain(r: int, name: str):
    def build(_p: VehicleParams) -> control.StateSpace:
        return integrator_chain(r, name)

    build.__name__ = f"chain{r}_{name}"
    return build


_LQR_HEIGHT = SubsystemSpec(
    "height",
    height,
    "(3.23)",
    (5, 1, 3),
    (3,),
    "7.2",
    thesis_eigenvalues=(*_pm(0.9875, 0.0104), 0.9920),
    eigenvalues_table="7.4",
)
_LQR_YAW = SubsystemSpec(
    "yaw",
    yaw,
    "(3.57)",
    (7, 1, 15),
    (1,),
    "7.2",
    thesis_eigenvalues=(0.0938, *_pm(0.9810, 0.0042)),
    eigenvalues_table="7.4",
)
_FLS_YAW = SubsystemSpec(
    "yaw",
    _chain(2, "psi"),
    "(5.32)",
    (7.5e3, 20, 2e5),
    (1,),
    "7.11",
    thesis_eigenvalues=(*_pm(0.9350, 0.0630), 0.9502),
    eigenvalues_table="7.13",
)
_FLS_ATT: dict[str, Any] = dict(
    Q=(6e4, 7.5e2, 2e6),
    R=(1,),
    weights_table="7.11",
    thesis_eigenvalues=(0.7722, *_pm(0.9322, 0.0228)),
    eigenvalues_table="7.13",
)
_FLS_OUTER: dict[str, Any] = dict(
    Q=(5, 1, 30),
    R=(2e3,),
    weights_table="7.14",
    thesis_eigenvalues=(0.9897, *_pm(0.9943, 0.0091)),
    eigenvalues_table="7.16",
)
_CASCADE_OUTER: dict[str, Any] = dict(
    Q=(15, 1, 10),
    R=(1e3,),
    weights_table="7.8",
    thesis_eigenvalues=(0.9925, *_pm(0.9927, 0.0087)),
    eigenvalues_table="7.10",
)
_RATE: dict[str, Any] = dict(
    Q=(6e2, 5e4),
    R=(1,),
    weights_table="7.20",
    thesis_eigenvalues=(0.7992, 0.9048),
    eigenvalues_table="7.22",
)
_NOINT_ATT: dict[str, Any] = dict(Q=(3e5, 9e3), R=(1,), weights_table="7.26", integral=False)
_NOINT_OUTER: dict[str, Any] = dict(Q=(12, 4), R=(1200,), weights_table="7.26", integral=False)

#: Every architecture's subsystems, in the order ``quadlab design`` reports them.
SUBSYSTEMS: dict[str, tuple[SubsystemSpec, ...]] = {
    "lqr-single": (
        _LQR_HEIGHT,
        SubsystemSpec(
            "x",
            x_inertial,
            "(3.39)",
            (3, 1, 1, 10, 2),
            (25,),
            "7.2",
            thesis_eigenvalues=(0.0402, *_pm(0.9887, 0.0153), *_pm(0.9892, 0.0006)),
            eigenvalues_table="7.4",
        ),
        SubsystemSpec(
            "y",
            y_inertial,
            "(3.51)",
            (3, 1, 1, 10, 2),
            (25,),
            "7.2",
            thesis_eigenvalues=(0.0151, *_pm(0.9887, 0.0153), *_pm(0.9892, 0.0006)),
            eigenvalues_table="7.4",
            errata="Table 7.4 prints the real pole 0.0151; with Ix = 2.24e-3 (Table 7.1) it is "
            "-0.0450. 0.0151 is what Ix = 2.70e-3 gives: the thesis likely used another "
            "inertia here (docs/errata.md item 7).",
        ),
        _LQR_YAW,
    ),
    "lqr-cascade": (
        _LQR_HEIGHT,
        _LQR_YAW,
        SubsystemSpec(
            "roll",
            roll,
            "(3.45)",
            (25, 1, 1500),
            (200,),
            "7.5",
            thesis_eigenvalues=(0.7309, *_pm(0.9500, 0.0350)),
            eigenvalues_table="7.7",
            errata="Table 7.7 prints the real pole 0.7309; Table 7.1's parameters give 0.7311 "
            "(docs/errata.md item 7).",
        ),
        SubsystemSpec(
            "pitch",
            pitch,
            "(3.32)",
            (25, 1, 1500),
            (200,),
            "7.5",
            thesis_eigenvalues=(0.7869, *_pm(0.9500, 0.0355)),
            eigenvalues_table="7.7",
        ),
        SubsystemSpec("x", x_outer, "(5.5)", **_CASCADE_OUTER),
        SubsystemSpec("y", y_outer, "(5.8)", **_CASCADE_OUTER),
    ),
    "fl-static": (
        SubsystemSpec(
            "height",
            _chain(2, "z"),
            "(5.32)",
            (15, 1, 15),
            (1,),
            "7.11",
            thesis_eigenvalues=(*_pm(0.9861, 0.0137), 0.990),
            eigenvalues_table="7.13",
        ),
        SubsystemSpec("roll", _chain(2, "phi"), "(5.32)", **_FLS_ATT),
        SubsystemSpec("pitch", _chain(2, "theta"), "(5.32)", **_FLS_ATT),
        _FLS_YAW,
        SubsystemSpec("x", x_outer, "(5.5)", **_FLS_OUTER),
        SubsystemSpec("y", y_outer, "(5.8)", **_FLS_OUTER),
    ),
    "fl-static-noint": (
        SubsystemSpec("height", _chain(2, "z"), "(5.29)", (8, 7), (1,), "7.26", integral=False),
        SubsystemSpec("roll", _chain(2, "phi"), "(5.29)", **_NOINT_ATT),
        SubsystemSpec("pitch", _chain(2, "theta"), "(5.29)", **_NOINT_ATT),
        SubsystemSpec(
            "yaw", _chain(2, "psi"), "(5.29)", (2.9e5, 1.3e4), (1,), "7.26", integral=False
        ),
        SubsystemSpec("x", x_outer, "(5.5)", **_NOINT_OUTER),
        SubsystemSpec("y", y_outer, "(5.8)", **_NOINT_OUTER),
    ),
    "fl-dynamic": (
        SubsystemSpec(
            "height",
            _chain(4, "z"),
            "(5.65)",
            (1200, 300, 100, 1, 2000),
            (1,),
            "7.17",
            thesis_eigenvalues=(0.9072, 0.9771, 0.9870, *_pm(0.9930, 0.0117)),
            eigenvalues_table="7.19",
            errata="Table 7.19 does not reproduce with the Q of Table 7.17: no ordering of the "
            "five weights, and neither lqrd, dlqr on the ZOH model nor the continuous design, "
            "comes within 4e-3 of it (docs/errata.md item 7); we report our eigenvalues beside it.",
        ),
        _FLS_YAW,
    ),
    "fl-cascade": (
        SubsystemSpec("roll-rate", _chain(1, "dphi"), "(5.98)", **_RATE),
        SubsystemSpec("pitch-rate", _chain(1, "dtheta"), "(5.98)", **_RATE),
        _FLS_YAW,
        SubsystemSpec(
            "height",
            _chain(3, "z"),
            "(5.100)",
            (200, 1, 20, 300),
            (1,),
            "7.23",
            thesis_eigenvalues=(0.9558, 0.9887, *_pm(0.9887, 0.0143)),
            eigenvalues_table="7.25",
        ),
    ),
}
assert tuple(SUBSYSTEMS) == ARCHITECTURES


@dataclass(frozen=True)
class SubsystemDesign:
    """A designed subsystem: model, weights, gain, closed-loop eigenvalues, thesis comparison.

    ``K`` is the gain of ``u = −K x̄`` on the (augmented) model's state; with integral action
    ``K = [K_x, −k₁]`` (4.23), i.e. ``u = −K_x x + k₁ ζ`` with ``ζ̇ = ref − y`` (4.18)–(4.19).
    """

    architecture: str
    spec: SubsystemSpec
    sys: control.StateSpace
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    S: np.ndarray
    eigenvalues: np.ndarray
    dt: float
    weights_overridden: bool = False
    thesis_matched: np.ndarray | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def max_abs_difference(self) -> float | None:
        """Largest |ours − thesis| over the eigenvalues, paired one-to-one (None if no table)."""
        if self.thesis_matched is None:
            return None
        return float(np.max(np.abs(self.eigenvalues - self.thesis_matched)))

    @property
    def reproduced(self) -> bool | None:
        """Whether every eigenvalue is within :data:`EIGENVALUE_TOLERANCE` of the thesis."""
        d = self.max_abs_difference
        return None if d is None else d <= EIGENVALUE_TOLERANCE

    def to_dict(self) -> dict:
        eig = [[float(z.real), float(z.imag)] for z in self.eigenvalues]
        thesis = (
            None
            if self.thesis_matched is None
            else [[float(z.real), float(z.imag)] for z in self.thesis_matched]
        )
        return {
            "model": self.spec.model_ref,
            "states": list(self.sys.state_labels),
            "integral_action": self.spec.integral,
            "weights_table": None if self.weights_overridden else self.spec.weights_table,
            "weights_overridden": self.weights_overridden,
            "Q": self.Q.tolist(),
            "R": self.R.tolist(),
            "K": self.K.tolist(),
            "eigenvalues": eig,
            "thesis_eigenvalues": thesis,
            "eigenvalues_table": self.spec.eigenvalues_table,
            "max_abs_difference": self.max_abs_difference,
            "reproduced": self.reproduced,
            "errata": self.spec.errata,
        }


@dataclass(frozen=True)
class ArchitectureDesign:
    """All subsystem designs of one architecture, by subsystem name."""

    name: str
    subsystems: dict[str, SubsystemDesign]
    params: VehicleParams
    dt: float

    def __getitem__(self, sub: str) -> SubsystemDesign:
        return self.subsystems[sub]

    def to_dict(self) -> dict:
        return {"subsystems": {k: v.to_dict() for k, v in self.subsystems.items()}}


def _weight_matrix(value, size: int, where: str) -> np.ndarray:
    M = np.asarray(value, dtype=float)
    if M.ndim == 1:
        if M.shape != (size,):
            raise DesignError(f"{where}: expected {size} diagonal weights, got {M.shape[0]}")
        M = np.diag(M)
    elif M.shape != (size, size):
        raise DesignError(f"{where}: expected a {size}x{size} matrix, got shape {M.shape}")
    return M


def _match(ours: np.ndarray, thesis: tuple[complex, ...]) -> np.ndarray:
    """Pair each of our eigenvalues with a distinct printed one, minimising the distances."""
    th = np.asarray(thesis, dtype=complex)
    if th.size != ours.size:
        raise AssertionError("eigenvalue count differs from the table")
    rows, cols = linear_sum_assignment(np.abs(ours[:, None] - th[None, :]))
    out = np.empty_like(ours)
    out[rows] = th[cols]
    return out


def _design(
    arch: str, spec: SubsystemSpec, params: VehicleParams, dt: float, override: Mapping | None
) -> SubsystemDesign:
    base = spec.model(params)
    sys = augment_integral(base) if spec.integral else base
    n, m = sys.B.shape
    where = f"{arch}/{spec.name}"
    Qv, Rv = spec.Q, spec.R
    if override:
        unknown = sorted(set(override) - {"Q", "R"})
        if unknown:
            raise DesignError(f"{where}: unknown design key(s) {unknown}; allowed: ['Q', 'R']")
        Qv = override.get("Q", Qv)
        Rv = override.get("R", Rv)
    Q = _weight_matrix(Qv, n, f"{where} Q")
    R = _weight_matrix(Rv, m, f"{where} R")
    try:
        K, S, E = lqrd(sys.A, sys.B, Q, R, dt)
    except DesignError as exc:
        raise DesignError(f"{where}: {exc}") from None
    E = np.asarray(sorted(E, key=lambda z: (round(z.real, 12), z.imag)), dtype=complex)
    matched = None if spec.thesis_eigenvalues is None else _match(E, spec.thesis_eigenvalues)
    return SubsystemDesign(
        architecture=arch,
        spec=spec,
        sys=sys,
        Q=Q,
        R=R,
        K=K,
        S=S,
        eigenvalues=E,
        dt=dt,
        weights_overridden=bool(override),
        thesis_matched=matched,
    )


def weights_from_config(doc: Mapping) -> dict[str, dict[str, dict]]:
    """The ``[design.ARCH.SUB]`` tables of a parsed TOML config, validated by name."""
    table = doc.get("design", {})
    if not isinstance(table, Mapping):
        raise DesignError("[design] must be a table of architectures")
    for arch, subs in table.items():
        if arch not in SUBSYSTEMS:
            raise DesignError(f"[design.{arch}]: unknown architecture; allowed: {list(SUBSYSTEMS)}")
        names = [s.name for s in SUBSYSTEMS[arch]]
        for sub in subs:
            if sub not in names:
                raise DesignError(f"[design.{arch}.{sub}]: unknown subsystem; allowed: {names}")
    return {a: dict(s) for a, s in table.items()}


def design_architecture(
    name: str,
    params: VehicleParams | None = None,
    dt: float = DEFAULT_DT,
    weights: Mapping[str, Mapping] | None = None,
) -> ArchitectureDesign:
    """Design every subsystem of one architecture.

    Parameters
    ----------
    name : one of :data:`quadlab.constants.ARCHITECTURES`.
    params : the nominal vehicle (default AR.Drone 2.0).
    dt : controller period, s.
    weights : optional ``{subsystem: {"Q": ..., "R": ...}}`` overriding the thesis's tables.
    """
    if name not in SUBSYSTEMS:
        raise DesignError(f"unknown architecture {name!r}; allowed: {list(SUBSYSTEMS)}")
    params = VehicleParams.ardrone2() if params is None else params
    weights = dict(weights or {})
    names = [s.name for s in SUBSYSTEMS[name]]
    unknown = sorted(set(weights) - set(names))
    if unknown:
        raise DesignError(f"{name}: unknown subsystem(s) {unknown}; allowed: {names}")
    subs = {s.name: _design(name, s, params, dt, weights.get(s.name)) for s in SUBSYSTEMS[name]}
    return ArchitectureDesign(name, subs, params, dt)


def design_all(
    params: VehicleParams | None = None,
    dt: float = DEFAULT_DT,
    weights: Mapping[str, Mapping[str, Mapping]] | None = None,
) -> dict[str, ArchitectureDesign]:
    """:func:`design_architecture` for every architecture."""
    weights = weights or {}
    return {a: design_architecture(a, params, dt, weights.get(a)) for a in SUBSYSTEMS}
