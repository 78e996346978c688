"""The result of a closed-loop simulation and its files.

:class:`SimResult` holds every sampled signal batch-first, ``(N vehicles, K samples, ...)``,
with the provenance needed to reproduce the run (plant parameters, controller and feedback names,
seed, period, substep, divergence bounds).

On disk it is a long table, one row per (vehicle, sample), whose column names carry their units
(``x_m``, ``phi_rad``, ``vx_m_s``, ``T_N``, ``tau_phi_Nm``, ``pwm1_percent`` ...), readable by
pandas as is. The provenance is JSON: in the Parquet schema metadata under the key
``quadlab.sim``, or in a sidecar ``<stem>.json`` next to a CSV file.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from quadlab.constants import INPUT_NAMES, INPUT_UNITS, STATE_NAMES, STATE_UNITS
from quadlab.model.params import VehicleBatch, VehicleParams, stack_params

if TYPE_CHECKING:  # pragma: no cover - imported where a table is made: the workers that
    import pandas as pd  # simulate never make one, and pandas takes 0.3 s to import

__all__ = [
    "SimResult",
    "ParamRecords",
    "STATE_COLUMNS",
    "REFERENCE_COLUMNS",
    "COMMAND_COLUMNS",
    "APPLIED_COLUMNS",
    "PWM_COLUMNS",
    "SATURATION_COLUMNS",
    "FLAG_PREFIX",
    "METADATA_KEY",
]


def _unit_tag(unit: str) -> str:
    # "m/s" -> "m_s", "rad/s" -> "rad_s", "N*m" -> "Nm": safe in column names.
    return unit.replace("/", "_").replace("*", "")


#: Column names of the 12 states (eq. 3.9), with units.
STATE_COLUMNS = tuple(f"{n}_{_unit_tag(u)}" for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True))
_REF_STATES = (0, 1, 2, 5)  # x, y, z, psi
#: Column names of the reference ``[x_ref, y_ref, z_ref, ψ_ref]``.
REFERENCE_COLUMNS = tuple(f"{STATE_NAMES[i]}_ref_{_unit_tag(STATE_UNITS[i])}" for i in _REF_STATES)
#: Commanded ``[T, τφ, τθ, τψ]`` (controller output).
COMMAND_COLUMNS = tuple(
    f"{n}_cmd_{_unit_tag(u)}" for n, u in zip(INPUT_NAMES, INPUT_UNITS, strict=True)
)
#: Applied ``[T, τφ, τθ, τψ]`` (after mixing, saturation and the PWM curves).
APPLIED_COLUMNS = tuple(
    f"{n}_{_unit_tag(u)}" for n, u in zip(INPUT_NAMES, INPUT_UNITS, strict=True)
)
#: PWM command per rotor, %.
PWM_COLUMNS = tuple(f"pwm{i}_percent" for i in range(1, 5))
#: Saturation flag per rotor (bool).
SATURATION_COLUMNS = tuple(f"sat{i}" for i in range(1, 5))
#: Prefix of controller-flag columns (bool), e.g. ``flag_singular``.
FLAG_PREFIX = "flag_"
#: Key of the provenance JSON in the Parquet schema metadata.
METADATA_KEY = b"quadlab.sim"
_FORMAT = "quadlab.sim-result"
_VERSION = 1


class ParamRecords(Sequence):
    """The plant parameters of a run as :meth:`VehicleParams.to_dict` records, built on first
    access (a run of 10,000 vehicles would otherwise spend longer building these dicts than
    simulating). A read-only sequence of dicts, equal to any sequence of the same dicts."""

    __slots__ = ("_members", "_dicts")

    def __init__(self, members: Sequence[VehicleParams]):
        self._members = tuple(members)
        self._dicts: tuple[dict, ...] | None = None

    def _all(self) -> tuple[dict, ...]:
        if self._dicts is None:
            self._dicts = tuple(p.to_dict() for p in self._members)
        return self._dicts

    def __len__(self) -> int:
        return len(self._members)

    def __getitem__(self, i):
        return self._all()[i]

    def __eq__(self, other) -> bool:
        if isinstance(other, Sequence) and not isinstance(other, str | bytes):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # equal by value: unhashable

    def __repr__(self) -> str:
        return f"ParamRecords({len(self)} vehicles)"

    @property
    def members(self) -> tuple[VehicleParams, ...]:
        return self._members


@dataclass(frozen=True, eq=False)
class SimResult:
    """Sampled signals of a closed-loop run of N vehicles over K control instants.

    Arrays are batch first; those returned by :func:`~quadlab.sim.simulate.simulate` are views
    of time-major buffers (not C-contiguous; ``references`` is read-only) — take
    ``np.ascontiguousarray`` where a kernel needs contiguous memory.

    Sample ``k`` is at ``time[k] = k·dt``. At each sample the controller acted on what it
    observed, its command was actuated, and the applied input was held until sample ``k + 1``
    (so row k of the inputs drives the plant from ``time[k]`` to ``time[k+1]``).

    Attributes
    ----------
    time : ndarray (K,)
        Sample times, s.
    states : ndarray (N, K, 12)
        True plant state of eq. (3.9) (m, rad, m/s, rad/s).
    references : ndarray (N, K, 4)
        ``[x_ref, y_ref, z_ref, ψ_ref]`` (m, rad).
    u_commanded : ndarray (N, K, 4)
        Controller output ``[T, τφ, τθ, τψ]`` (N, N·m).
    u_applied : ndarray (N, K, 4)
        What the rotors actually produced, eq. (3.8) of the saturated thrusts (N, N·m).
    pwm_percent : ndarray (N, K, 4)
        PWM command per rotor, % (eq. A.3).
    saturated : ndarray (N, K, 4) bool
        Rotor asked for thrust outside its PWM range.
    diverged : ndarray (N,) bool
        Vehicle left the divergence bounds or went non-finite and was frozen.
    diverged_time : ndarray (N,)
        Sample time at which it was detected, s; ``inf`` if it never diverged.
    diverged_cause : tuple of str
        One of :data:`~quadlab.sim.integrate.DIVERGENCE_CAUSES` per vehicle (``""`` if fine).
    controller_flags : dict of str to ndarray (N, K) bool
        Flags the controller reported each period (``last_flags``), e.g. a singularity fallback.
    params : sequence of dict
        Plant parameters of each vehicle (:meth:`VehicleParams.to_dict`): a tuple, or from
        :func:`~quadlab.sim.simulate.simulate` a :class:`ParamRecords` (the same, built lazily).
    controller_name, feedback_name : str
        Names of the controller and of the feedback path.
    seed : int or None
        Entropy of the ``numpy.random.SeedSequence`` that seeded the run's Generator.
    dt, substep : float
        Control period and RK4 substep, s.
    bounds : dict
        The :class:`~quadlab.sim.integrate.DivergenceBounds` used.
    """

    time: np.ndarray
    states: np.ndarray
    references: np.ndarray
    u_commanded: np.ndarray
    u_applied: np.ndarray
    pwm_percent: np.ndarray
    saturated: np.ndarray
    diverged: np.ndarray
    diverged_time: np.ndarray
    diverged_cause: tuple[str, ...]
    controller_flags: dict[str, np.ndarray]
    params: Sequence[dict]
    controller_name: str
    feedback_name: str
    seed: int | None
    dt: float
    substep: float
    bounds: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        K = np.shape(self.time)[0] if np.ndim(self.time) == 1 else -1
        if K < 1:
            raise ValueError(f"time must be a non-empty 1-D array, got shape {np.shape(self.time)}")
        N = np.shape(self.states)[0]
        expect = {
            "states": (N, K, 12),
            "references": (N, K, 4),
            "u_commanded": (N, K, 4),
            "u_applied": (N, K, 4),
            "pwm_percent": (N, K, 4),
            "saturated": (N, K, 4),
            "diverged": (N,),
            "diverged_time": (N,),
        }
        for name, shape in expect.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"SimResult.{name} must have shape {shape}, got {np.shape(getattr(self, name))}"
                )
        for name, arr in self.controller_flags.items():
            if np.shape(arr) != (N, K):
                raise ValueError(f"controller flag {name!r} must have shape {(N, K)}")
        if len(self.diverged_cause) != N or len(self.params) != N:
            raise ValueError(f"diverged_cause and params must have one entry per vehicle ({N})")

    # -- views --------------------------------------------------------------------------------
    @property
    def n_vehicles(self) -> int:
        return self.states.shape[0]

    @property
    def n_samples(self) -> int:
        return self.time.shape[0]

    def state(self, name: str) -> np.ndarray:
        """One state of :data:`~quadlab.constants.STATE_NAMES` over time, shape (N, K)."""
        if name not in STATE_NAMES:
            raise KeyError(f"unknown state {name!r}; states are {STATE_NAMES}")
        return self.states[:, :, STATE_NAMES.index(name)]

    def plant(self) -> VehicleBatch:
        """The plant parameters as a :class:`~quadlab.model.params.VehicleBatch`."""
        if isinstance(self.params, ParamRecords):
            return stack_params(self.params.members)
        return stack_params([VehicleParams(**d) for d in self.params])

    # -- tables -------------------------------------------------------------------------------
    def to_frame(self) -> pd.DataFrame:
        """Long table: one row per (vehicle, sample), columns with units (see module doc)."""
        import pandas as pd

        N, K = self.n_vehicles, self.n_samples
        cols: dict[str, np.ndarray] = {
            "vehicle": np.repeat(np.arange(N, dtype=np.int64), K),
            "t_s": np.tile(self.time, N),
        }
        for names, arr in (
            (STATE_COLUMNS, self.states),
            (REFERENCE_COLUMNS, self.references),
            (COMMAND_COLUMNS, self.u_commanded),
            (APPLIED_COLUMNS, self.u_applied),
            (PWM_COLUMNS, self.pwm_percent),
            (SATURATION_COLUMNS, self.saturated),
        ):
            flat = arr.reshape(N * K, len(names))
            for j, name in enumerate(names):
                cols[name] = flat[:, j]
        for name, arr in self.controller_flags.items():
            cols[FLAG_PREFIX + name] = arr.reshape(N * K)
        return pd.DataFrame(cols)

    def metadata(self) -> dict:
        """Provenance as plain JSON-ready Python (never-diverged times are ``None``)."""
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "n_vehicles": self.n_vehicles,
            "n_samples": self.n_samples,
            "dt_s": self.dt,
            "substep_s": self.substep,
            "seed": self.seed,
            "controller": self.controller_name,
            "feedback": self.feedback_name,
            "controller_flags": list(self.controller_flags),
            "diverged": [bool(v) for v in self.diverged],
            "diverged_time_s": [float(v) if math.isfinite(v) else None for v in self.diverged_time],
            "diverged_cause": list(self.diverged_cause),
            "bounds": dict(self.bounds),
            "params": [dict(p) for p in self.params],
        }

    @classmethod
    def from_frame(cls, frame: pd.DataFrame, metadata: dict) -> SimResult:
        """Rebuild from :meth:`to_frame` and :meth:`metadata` (inverse of both)."""
        if metadata.get("format") != _FORMAT:
            raise ValueError(f"not a quadlab simulation result (format {metadata.get('format')!r})")
        if metadata.get("version") != _VERSION:
            raise ValueError(f"unsupported result version {metadata.get('version')!r}")
        N, K = int(metadata["n_vehicles"]), int(metadata["n_samples"])
        if len(frame) != N * K:
            raise ValueError(f"table has {len(frame)} rows, metadata says {N}×{K}")
        frame = frame.sort_values(["vehicle", "t_s"], kind="stable")

        def block(names, dtype=float):
            missing = [n for n in names if n not in frame.columns]
            if missing:
                raise ValueError(f"result table lacks columns {missing}")
            return frame[list(names)].to_numpy(dtype=dtype).reshape(N, K, len(names))

        flags = {
            name: frame[FLAG_PREFIX + name].to_numpy(dtype=bool).reshape(N, K)
            for name in metadata["controller_flags"]
        }
        return cls(
            time=frame["t_s"].to_numpy(dtype=float)[:K].copy(),
            states=block(STATE_COLUMNS),
            references=block(REFERENCE_COLUMNS),
            u_commanded=block(COMMAND_COLUMNS),
            u_applied=block(APPLIED_COLUMNS),
            pwm_percent=block(PWM_COLUMNS),
            saturated=block(SATURATION_COLUMNS, bool),
            diverged=np.array(metadata["diverged"], dtype=bool),
            diverged_time=np.array(
                [math.inf if v is None else v for v in metadata["diverged_time_s"]], dtype=float
            ),
            diverged_cause=tuple(metadata["diverged_cause"]),
            controller_flags=flags,
            params=tuple(metadata["params"]),
            controller_name=metadata["controller"],
            feedback_name=metadata["feedback"],
            seed=metadata["seed"],
            dt=float(metadata["dt_s"]),
            substep=float(metadata["substep_s"]),
            bounds=dict(metadata["bounds"]),
        )

