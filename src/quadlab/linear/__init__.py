"""Linear models: hover subsystems, outer loops, integrator chains, integral augmentation."""

from quadlab.linear.augment import augment_integral
from quadlab.linear.subsystems import (
    double_integrator,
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

__all__ = [
    "augment_integral",
    "double_integrator",
    "height",
    "integrator_chain",
    "pitch",
    "roll",
    "x_inertial",
    "x_outer",
    "y_inertial",
    "y_outer",
    "yaw",
]
