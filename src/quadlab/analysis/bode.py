"""Fig. 7.7: frequency responses of lqr-cascade's outer loops, from the discrete closed loops.

For the height, x and y subsystems of ``lqr-cascade`` (Section 5.1.2) we build the linear
sampled-data closed loop exactly as the controller runs it — zero-order-hold plant, the discrete
``lqrd`` gains of Tables 7.2 and 7.8, and the integrator rule of
:class:`~quadlab.control.IntegratorBank` — and evaluate three transfer functions on the
unit circle, ``z = e^{jω dt}``:

* **reference → output** ``r → y`` (m/m),
* **noise → output** ``n → y`` (m/m), ``n`` added to the position measurement that both the
  state feedback and the integrator see,
* **reference → actuation** ``r → u`` (N/m for height, where ``u = T − m g``; rad/m for x and
  y, where ``u`` is the attitude reference θ_ref / φ_ref the outer loop sends to the inner loop).

Each loop is a python-control discrete state-space block
(:func:`~quadlab.analysis.sampled_loop.integral_loop_controller`),
joined to the ZOH plant by :func:`control.interconnect`. Two plants are offered for x and y:

* ``"design"`` — the outer model (5.5)/(5.8) the gains were designed on (inner loop ideal,
  θ = θ_ref): what Fig. 7.7 shows;
* ``"cascade"`` — the four-state model (3.39)/(3.51) with the inner attitude loop (Table 7.5
  gains, its own integrator) closed, i.e. what the lqr-cascade controller really commands.

Magnitudes are in dB (``20 log10 |G|``), frequencies in rad/s, up to the Nyquist frequency
``π/dt``. The thesis states a 0 dB static gain of ``r → y`` (integral action) and a bandwidth of
"roughly 1 rad/s"; :class:`BodeStudy` reports both from the computed responses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from scipy.optimize import brentq

from quadlab.analysis.sampled_loop import integral_loop_controller, zoh_full_state
from quadlab.constants import DEFAULT_DT
from quadlab.control import gain_row
from quadlab.control.designs import design_architecture
from quadlab.linear import height, x_inertial, x_outer, y_inertial, y_outer
from quadlab.model.params import VehicleParams

if TYPE_CHECKING:  # pragma: no cover - python-control (with SciPy's signal, 0.8 s) is
    import control  # imported where a model is built: a report reads designs without it

__all__ = [
    "BODE_SUBSYSTEMS",
    "BODE_CHANNELS",
    "BodeResponse",
    "BodeStudy",
    "outer_loop",
    "run_bode",
]

#: The outer-loop subsystems of Fig. 7.7, in its order.
BODE_SUBSYSTEMS = ("height", "x", "y")
#: The three transfer functions of each subsystem: (key, input, output), in Fig. 7.7's order.
BODE_CHANNELS = (("ref-output", "r", "y"), ("noise-output", "n", "y"), ("ref-actuation", "r", "u"))

Plant = Literal["design", "cascade"]

#: A DC gain below this fraction of the peak gain is a transmission zero at z = 1 (−∞ dB).
_ZERO_DC = 1e-9


def outer_loop(
    subsystem: str,
    params: VehicleParams | None = None,
    dt: float = DEFAULT_DT,
    *,
    plant: Plant = "design",
    rule: str = "backward",
    weights=None,
) -> control.StateSpace:
    """The discrete closed loop of one lqr-cascade outer subsystem.

    Parameters
    ----------
    subsystem : {"height", "x", "y"}
    params : VehicleParams, optional
        Nominal vehicle (default AR.Drone 2.0); the gains are designed on it.
    dt : float
        Controller period, s.
    plant : {"design", "cascade"}
        x and y only: the outer model (5.5)/(5.8) with an ideal inner loop, or the four-state
        model (3.39)/(3.51) with the inner attitude loop closed. Height has no inner loop.
    rule : {"backward", "forward"}
        Integrator discretization (as the controller's ``integrator``).
    weights : optional ``{subsystem: {"Q":…, "R":…}}`` for lqr-cascade (as ``make_controller``).

    Returns
    -------
    control.StateSpace
        Discrete, inputs ``["r", "n"]`` (reference, m; position-measurement noise, m), outputs
        ``["y", "u"]`` (position, m; outer-loop actuation: ``T − m g`` in N for height,
        θ_ref/φ_ref in rad for x/y).
    """
    import control

    if subsystem not in BODE_SUBSYSTEMS:
        raise ValueError(f"subsystem must be one of {BODE_SUBSYSTEMS}, got {subsystem!r}")
    if plant not in ("design", "cascade"):
        raise ValueError(f"plant must be 'design' or 'cascade', got {plant!r}")
    p = VehicleParams.ardrone2() if params is None else params
    design = design_architecture("lqr-cascade", p, dt, weights)
    outer = integral_loop_controller(gain_row(design[subsystem]), dt, rule, "outer")
    if subsystem == "height" or plant == "design":
        model = {"height": height, "x": x_outer, "y": y_outer}[subsystem](p)
        G = zoh_full_state(model, dt, "plant")
        connections = [
            ["outer.s0", "plant.x0"],
            ["outer.s1", "plant.x1"],
            ["plant.u", "outer.u"],
        ]
        blocks = [G, outer]
    else:
        # (3.39)/(3.51): [position, velocity, angle, angle rate] with the moment as input. The
        # outer loop sees position and velocity, the inner loop angle and angle rate; the outer
        # output is the inner loop's reference (5.11), held for a period by its integrator.
        model = (x_inertial if subsystem == "x" else y_inertial)(p)
        inner_sub = "pitch" if subsystem == "x" else "roll"
        inner = integral_loop_controller(
            gain_row(design[inner_sub]), dt, rule, "inner", noise=False
        )
        G = zoh_full_state(model, dt, "plant")
        connections = [
            ["outer.s0", "plant.x0"],
            ["outer.s1", "plant.x1"],
            ["inner.r", "outer.u"],
            ["inner.s0", "plant.x2"],
            ["inner.s1", "plant.x3"],
            ["plant.u", "inner.u"],
        ]
        blocks = [G, outer, inner]
    return control.interconnect(
        blocks,
        connections=connections,
        inplist=["outer.r", "outer.n"],
        inputs=["r", "n"],
        outlist=["plant.x0", "outer.u"],
        outputs=["y", "u"],
        name=f"lqr-cascade-{subsystem}-{plant}",
    )


@dataclass(frozen=True)
class BodeResponse:
    """One transfer function's frequency response.

    Attributes
    ----------
    subsystem, channel : str
        e.g. ``"x"``, ``"ref-actuation"`` (see :data:`BODE_CHANNELS`).
    plant : {"design", "cascade"}
    unit : str
        Unit of the gain before taking dB, e.g. ``"m/m"``, ``"N/m"``, ``"rad/m"``.
    omega_rad_s, magnitude_db, phase_deg : ndarray (F,)
    dc_gain_db : float
        ``20 log10 |G(z = 1)|`` (``-inf`` for a zero at DC).
    bandwidth_rad_s : float or None
        First frequency at which the gain is 3 dB below its DC gain (``r → y`` only).
    peak_db, peak_rad_s : float
        Largest gain on the grid and where it is.
    """

    subsystem: str
    channel: str
    plant: str
    unit: str
    omega_rad_s: np.ndarray = field(repr=False)
    magnitude_db: np.ndarray = field(repr=False)
    phase_deg: np.ndarray = field(repr=False)
    dc_gain_db: float
    bandwidth_rad_s: float | None
    peak_db: float
    peak_rad_s: float

    def summary(self) -> dict:
        """The scalars, JSON-ready (``-inf`` dB as ``None``)."""
        dc = self.dc_gain_db if math.isfinite(self.dc_gain_db) else None
        return {
            "subsystem": self.subsystem,
            "channel": self.channel,
            "plant": self.plant,
            "unit": self.unit,
            "dc_gain_db": dc,
            "bandwidth_rad_s": self.bandwidth_rad_s,
            "peak_db": self.peak_db,
            "peak_rad_s": self.peak_rad_s,
        }


@dataclass(frozen=True)
class BodeStudy:
    """Every response of Fig. 7.7, for each plant variant computed."""

    dt: float
    rule: str
    responses: tuple[BodeResponse, ...]

    def get(self, subsystem: str, channel: str, plant: str = "design") -> BodeResponse:
        for r in self.responses:
            if (r.subsystem, r.channel, r.plant) == (subsystem, channel, plant):
                return r
        raise KeyError(f"no response {subsystem}/{channel}/{plant}")

    def to_dict(self) -> dict:
        return {
            "architecture": "lqr-cascade",
            "dt_s": self.dt,
            "integrator": self.rule,
            "responses": [r.summary() for r in self.responses],
        }

    def to_frame(self):
        """Long table: one row per (subsystem, channel, plant, frequency), units in names."""
        import pandas as pd

        parts = [
            pd.DataFrame(
                {
                    "subsystem": r.subsystem,
                    "channel": r.channel,
                    "plant": r.plant,
                    "gain_unit": r.unit,
                    "omega_rad_s": r.omega_rad_s,
                    "magnitude_db": r.magnitude_db,
                    "phase_deg": r.phase_deg,
                }
            )
            for r in self.responses
        ]
        return pd.concat(parts, ignore_index=True)


def _unit(subsystem: str, channel: str) -> str:
    if channel != "ref-actuation":
        return "m/m"
    return "N/m" if subsystem == "height" else "rad/m"


def _gain_db(sys: control.StateSpace, omega: float) -> float:
    return float(20 * np.log10(abs(complex(np.squeeze(sys(np.exp(1j * omega * sys.dt)))))))


def _bandwidth(sys: control.StateSpace, omega: np.ndarray, mag_db: np.ndarray, dc_db: float):
    """First frequency where the gain is 3 dB below the DC gain, refined by Brent's method.

    (``control.bandwidth`` brackets its search beyond the Nyquist frequency of a discrete
    system and fails there, so the crossing is bracketed on the grid instead.)
    """
    below = np.nonzero(mag_db < dc_db - 3.0)[0]
    if not math.isfinite(dc_db) or below.size == 0 or below[0] == 0:
        return None
    lo, hi = omega[below[0] - 1], omega[below[0]]
    return float(brentq(lambda w: _gain_db(sys, w) - (dc_db - 3.0), lo, hi, xtol=1e-10))


def run_bode(
    params: VehicleParams | None = None,
    dt: float = DEFAULT_DT,
    *,
    plants: Sequence[Plant] = ("design", "cascade"),
    rule: str = "backward",
    weights=None,
    n_points: int = 400,
    omega_min_rad_s: float = 1e-2,
) -> BodeStudy:
    """Frequency responses of Fig. 7.7 on a log grid from ``omega_min_rad_s`` to 0.98·π/dt.

    ``plants`` picks the loop variants (see :func:`outer_loop`); height is computed once (it has
    no inner loop) and labelled ``"design"``.
    """
    import control

    omega = np.logspace(np.log10(omega_min_rad_s), np.log10(0.98 * math.pi / dt), n_points)
    out = []
    for sub in BODE_SUBSYSTEMS:
        for plant in plants if sub != "height" else ("design",):
            loop = outer_loop(sub, params, dt, plant=plant, rule=rule, weights=weights)
            for key, inp, outp in BODE_CHANNELS:
                siso = loop[outp, inp]
                # plain ndarrays: python-control's NamedSignal arrays do not survive pickling
                # (a unit's value travels back from a worker process)
                G = np.array(control.frequency_response(siso, omega).complex, dtype=complex)
                mag = np.abs(G).reshape(-1)
                phase = np.unwrap(np.angle(G).reshape(-1))
                # A double-integrator plant needs no steady actuation: r → u has a zero at
                # z = 1, which evaluates to round-off (~1e-16); call it what it is.
                dc_abs = abs(complex(np.squeeze(siso.dcgain())))
                dc = 20 * math.log10(dc_abs) if dc_abs > _ZERO_DC * mag.max() else -math.inf
                mag_db = 20 * np.log10(mag)
                j = int(np.argmax(mag_db))
                out.append(
                    BodeResponse(
                        subsystem=sub,
                        channel=key,
                        plant=plant,
                        unit=_unit(sub, key),
                        omega_rad_s=omega,
                        magnitude_db=mag_db,
                        phase_deg=np.rad2deg(phase),
                        dc_gain_db=dc,
                        bandwidth_rad_s=(
                            _bandwidth(siso, omega, mag_db, dc) if key == "ref-output" else None
                        ),
                        peak_db=float(mag_db[j]),
                        peak_rad_s=float(omega[j]),
                    )
                )
    return BodeStudy(float(dt), rule, tuple(out))
