"""The parameters a scenario may set on the plant and on the controller, with units.

One table per target maps a parameter name to its :class:`~.units.Dimension`; the
pydantic models for ``[plant.parameters]``, ``[controller.parameters]`` and
``[controller.design]`` are generated from these tables, so an unknown name or a
value of the wrong dimension is reported at its own key. Add a parameter here when
the FMU gains one.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

from pydantic import BaseModel, ConfigDict, create_model

from .units import (
    ANGLE,
    ANGULAR_SPEED,
    DIMENSIONLESS,
    DURATION,
    FREQUENCY,
    PRESSURE,
    PRESSURE_PER_VOLT,
    RATE,
    TORQUE_PER_PRESSURE,
    VOLTAGE,
    Dimension,
    quantity_type,
)

__all__ = [
    "CONTROLLER_TS",
    "U_V_MIN",
    "U_V_MAX",
    "NOMINAL_PLANT",
    "PLANT_PARAMETERS",
    "CONTROLLER_PARAMETERS",
    "DESIGN_INPUTS",
    "PARAMETER_SETS",
    "ParameterTable",
    "PlantParameters",
    "ControllerParameters",
    "DesignInputs",
    "max_reference_pressure",
]

#: The controller's sample time Ts (s). Communication steps are whole multiples of it.
CONTROLLER_TS: Final = 1e-3
#: Valve voltage limits (V).
U_V_MIN: Final = 0.0
U_V_MAX: Final = 10.0

#: The paper's identified plant (SI): k_pc = 40 1/s, k_po = 70 1/s,
#: k_dc = 0.35 MPa/V, operating point u = u_v - 7 V, dead time 0.02 s.
NOMINAL_PLANT: Final = MappingProxyType(
    {"k_pc": 40.0, "k_po": 70.0, "k_dc": 0.35e6, "u_zero": 7.0, "dead_time": 0.02}
)

#: Named parameter sets of the plant FMU.
PARAMETER_SETS: Final = ("rig-fit",)

#: A parameter table: name -> what it holds.
ParameterTable = Mapping

#: Tunable parameters of the ``HydraulicBrake`` FMU.
PLANT_PARAMETERS: Final[ParameterTable[str, Dimension]] = MappingProxyType(
    {
        "k_pc": RATE,
        "k_po": RATE,
        "k_dc": PRESSURE_PER_VOLT,
        "u_zero": VOLTAGE,
        "dead_time": DURATION,
        "w1": VOLTAGE,
        "w2_amplitude": PRESSURE,
        "w2_phase": ANGLE,
        "w2_order": DIMENSIONLESS,
        "w2_modulation": DIMENSIONLESS,
        "torque_gain": TORQUE_PER_PRESSURE,
        "p_c_start": PRESSURE,
        "p_o_start": PRESSURE,
    }
)

#: Parameters of the ``BrakeController`` FMU a scenario may override.
CONTROLLER_PARAMETERS: Final[ParameterTable[str, Dimension]] = MappingProxyType(
    {
        "k_pc": RATE,
        "k_po": RATE,
        "k_dc": PRESSURE_PER_VOLT,
        "u_zero": VOLTAGE,
        "dead_time": DURATION,
        "design_speed": ANGULAR_SPEED,
        "w2_order": DIMENSIONLESS,
        "w1_filter_cutoff": FREQUENCY,
    }
)

#: Inputs of the controller design (``[controller.design]``): the model it is designed
#: for, plus the paper's LQR weights (Q = diag(q_pc, q_po), R = r; dimensionless, in
#: the paper's scaling) and the w1 low-pass filter order.
DESIGN_INPUTS: Final[ParameterTable[str, Dimension]] = MappingProxyType(
    {
        **CONTROLLER_PARAMETERS,
        "q_pc": DIMENSIONLESS,
        "q_po": DIMENSIONLESS,
        "r": DIMENSIONLESS,
        "w1_filter_order": DIMENSIONLESS,
    }
)


class _ParameterModel(BaseModel):
    """Base of the generated parameter tables: every field optional, unknown keys rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    def values(self) -> dict[str, float]:
        """Return the parameters that are set, as SI floats by name."""
        return {name: value for name, value in self.model_dump().items() if value is not None}


def _table_model(name: str, table: ParameterTable[str, Dimension], doc: str) -> type[_ParameterModel]:
    fields: dict[str, Any] = {key: (quantity_type(dim) | None, None) for key, dim in table.items()}
    model = create_model(name, __base__=_ParameterModel, __doc__=doc, **fields)
    model.__module__ = __name__
    return model


PlantParameters = _table_model(
    "PlantParameters", PLANT_PARAMETERS, "Plant parameter values (SI) set by a scenario."
)
ControllerParameters = _table_model(
    "ControllerParameters", CONTROLLER_PARAMETERS, "Controller parameter overrides (SI)."
)
DesignInputs = _table_model(
    "DesignInputs", DESIGN_INPUTS, "Inputs of a controller design computed for the scenario (SI)."
)


def max_reference_pressure(plant: dict[str, float]) -> float:
    """Highest caliper pressure the valve can hold in steady state: k_dc * (10 V - u_zero).

    Parameters
    ----------
    plant : dict of str to float
        Plant parameter values set by the scenario (SI); missing ones take the
        nominal values of :data:`NOMINAL_PLANT`.

    Returns
    -------
    float
        Pressure in Pa (1.05 MPa for the nominal plant).
    """
    k_dc = plant.get("k_dc", NOMINAL_PLANT["k_dc"])
    u_zero = plant.get("u_zero", NOMINAL_PLANT["u_zero"])
    return k_dc * (U_V_MAX - u_zero)
