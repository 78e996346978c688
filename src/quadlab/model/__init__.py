"""The vehicle: parameters, rigid-body dynamics, rotations, mixing and PWM curves (pure math)."""

from quadlab.model.actuation import (
    Actuation,
    HoverInfeasible,
    actuate,
    hover,
    mix,
    pwm_to_thrust,
    thrust_limits,
    thrust_to_pwm,
    unmix,
)
from quadlab.model.dynamics import dynamics
from quadlab.model.params import (
    ParameterError,
    VehicleBatch,
    VehicleParams,
    as_batch,
    stack_params,
)
from quadlab.model.rotations import R_BI, R_IB, euler_rate_matrix, euler_rate_matrix_inv

__all__ = [
    "Actuation",
    "HoverInfeasible",
    "ParameterError",
    "R_BI",
    "R_IB",
    "VehicleBatch",
    "VehicleParams",
    "actuate",
    "as_batch",
    "dynamics",
    "euler_rate_matrix",
    "euler_rate_matrix_inv",
    "hover",
    "mix",
    "pwm_to_thrust",
    "stack_params",
    "thrust_limits",
    "thrust_to_pwm",
    "unmix",
]
