"""Controller design for the smart brake: augmented model, current estimator, LQR,
w1 low-pass, the design file (contract with the C FMU) and a reference tick.

Public API::

    design(...) -> Design                  complete design at one shaft speed
    design_grid(speeds_rad_s, **inputs)    Phi, Gamma, L_c over a speed grid
    interpolate_grid(grid, speed)          the grid interpolation the C FMU uses
    Design.to_json(path) / Design.from_json(path)
    load_default_design()                  the shipped controller/default_design.json
    ControllerReference(design).tick(r, p_c, p_o) -> u_v
"""

from .design import (
    DEFAULT_ESTIMATOR_POLES,
    DESIGN_FORMAT,
    Design,
    DesignInputs,
    default_design_path,
    default_speed_grid,
    design,
    design_from_inputs,
    design_grid,
    interpolate_grid,
    load_default_design,
    rpm_to_rad_s,
)
from .reference import ControllerReference

__all__ = [
    "DEFAULT_ESTIMATOR_POLES",
    "DESIGN_FORMAT",
    "ControllerReference",
    "Design",
    "DesignInputs",
    "default_design_path",
    "default_speed_grid",
    "design",
    "design_from_inputs",
    "design_grid",
    "interpolate_grid",
    "load_default_design",
    "rpm_to_rad_s",
]
