"""Physical constants and project-wide defaults. Each number lives here once."""

#: Standard gravity, m/s² (docs/errata.md item 2: reproduces the hover PWM of (A.5)).
STANDARD_GRAVITY = 9.80665

#: Control and estimation sampling period, s (Chapter 7).
DEFAULT_DT = 0.01

#: Plant integration substep, s (fixed-step RK4 inside each control period).
DEFAULT_SUBSTEP = 0.001

#: Agreement required of a designed closed-loop eigenvalue with the thesis's printed one (the
#: tables print four decimals); ``quadlab.control.designs`` and the report read it here.
EIGENVALUE_TOLERANCE = 1e-4

#: Architecture names, in the order the thesis presents them.
ARCHITECTURES = (
    "lqr-single",
    "lqr-cascade",
    "fl-static",
    "fl-static-noint",
    "fl-dynamic",
    "fl-cascade",
)

#: Index of each state in the 12-vector of eq. (3.9).
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "p", "q", "r")
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
INPUT_NAMES = ("T", "tau_phi", "tau_theta", "tau_psi")
INPUT_UNITS = ("N", "N*m", "N*m", "N*m")

#: Shipped configuration presets (``--config NAME``): the designs flown in Chapter 8.
PRESETS = ("table-8.1", "table-8.3")

# -- defaults of the studies, read by the library and the CLI (whose --help must not import the
# -- numerical stack, so they live here and not in the study modules)

#: Section 7.2's robustness grid: plant mass and inertia factors (``quadlab robustness``).
ROBUSTNESS_MASS_SCALES = (0.5, 1.0, 1.5)
ROBUSTNESS_INERTIA_SCALES = (0.25, 0.5, 1.0, 1.5, 2.0, 4.0)

#: ``quadlab tune``: generations of the search and candidates per generation (docs/tuning.md).
TUNE_GENERATIONS = 20
TUNE_POPULATION = 32

#: Subsystems ``quadlab tune`` can tune, per architecture: those with both a design and a step
#: case, in step order (:func:`quadlab.studies.tune.tunable_subsystems` derives the same from the
#: designs; tests/test_cli_errors.py checks that the two agree).
TUNABLE_SUBSYSTEMS = {
    "lqr-single": ("height", "x", "y", "yaw"),
    "lqr-cascade": ("height", "yaw", "roll", "pitch", "x", "y"),
    "fl-static": ("height", "roll", "pitch", "yaw", "x", "y"),
    "fl-static-noint": ("height", "roll", "pitch", "yaw", "x", "y"),
    "fl-dynamic": ("height", "yaw"),
    "fl-cascade": ("roll-rate", "pitch-rate", "yaw", "height"),
}
