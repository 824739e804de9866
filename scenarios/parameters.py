"""The parameters a scenario may set on the plant and on the controller, from the FMUs' own tables.

There is one source of truth: the variable tables the FMUs are generated from
(``fmu_src/<Model>/variables.toml``). :data:`PLANT_PARAMETERS` holds every parameter of
``HydraulicBrake``, :data:`CONTROLLER_PARAMETERS` every parameter of ``BrakeController``
(array elements by their FMI names, ``"K[1]"``, ``"Phi[2,3]"``) except ``mode`` (the
``[controller] mode`` key) and ``Ts`` (fixed by the design; the communication step is a
whole multiple of it). Each entry knows its type, unit, range and start value, so the
pydantic models of ``[plant.parameters]`` and ``[controller.parameters]`` report an unknown
name, a wrong unit or a value out of the FMU's range at its own key, and the runner hands
the values to the FMU as they are.

A plain number is in the variable's own unit (SI for the plant; the controller's design
arrays are in the paper's units, MPa and V); a string with a unit is converted to it.

``[controller.design]`` holds the inputs of a controller design computed for the scenario
(:data:`DESIGN_INPUTS`, SI), turned into :class:`smartbrake.controller.design.DesignInputs`
by :func:`design_inputs`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cache
from types import MappingProxyType
from typing import TYPE_CHECKING, Annotated, Any, Final, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from smartbrake.fmu_src.build import table_of
from smartbrake.fmu_src.controller_defaults import design_table
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_names
from smartbrake.fmu_src.vartable import Table

from .units import (
    ANGLE,
    ANGULAR_SPEED,
    DIMENSIONLESS,
    DURATION,
    FREQUENCY,
    PRESSURE,
    PRESSURE_PER_VOLT,
    RATE,
    TORQUE,
    TORQUE_PER_PRESSURE,
    VOLTAGE,
    Dimension,
    quantity_type,
    to_si,
)

__all__ = [
    "Parameter",
    "ParameterTable",
    "CONTROLLER_TS",
    "U_V_MIN",
    "U_V_MAX",
    "NOMINAL_PLANT",
    "PLANT_PARAMETERS",
    "CONTROLLER_PARAMETERS",
    "DESIGN_INPUTS",
    "PARAMETER_SETS",
    "PlantParameters",
    "ControllerParameters",
    "DesignTable",
    "design_inputs",
    "plant_values",
    "max_reference_pressure",
]

ParameterValue = float | int | bool

#: Dimensions of the FMU units that scenarios write most, with their examples.
_KNOWN_UNITS: Final = {
    "Pa": PRESSURE,
    "rad/s": ANGULAR_SPEED,
    "s": DURATION,
    "V": VOLTAGE,
    "1/s": RATE,
    "Pa/V": PRESSURE_PER_VOLT,
    "N.m": TORQUE,
    "N.m/Pa": TORQUE_PER_PRESSURE,
    "rad": ANGLE,
    "1": DIMENSIONLESS,
}


def _dimension(unit: str | None) -> Dimension:
    """The :class:`Dimension` whose plain numbers are in the FMU unit ``unit``."""
    if not unit or unit in _KNOWN_UNITS:
        return _KNOWN_UNITS[unit or "1"]
    pint_unit = unit.replace(".", "*")
    angle = 1 if "rad" in unit else 0
    return Dimension(f"quantity in {unit}", pint_unit, angle, f"1 {unit}")


@dataclass(frozen=True)
class Parameter:
    """One parameter of an FMU, as a scenario may set it.

    Parameters
    ----------
    name : str
        The FMI name (``"k_pc"``, ``"K[1]"``).
    type : {"Real", "Integer", "Boolean"}
    dimension : Dimension
        What a Real holds and the unit its plain numbers are in; DIMENSIONLESS otherwise.
    start : float, int or bool
        The FMU's start value.
    min, max : float or None
        The FMU's range.
    description : str
    """

    name: str
    type: Literal["Real", "Integer", "Boolean"]
    dimension: Dimension
    start: ParameterValue
    min: float | None
    max: float | None
    description: str

    def field_type(self) -> Any:
        """The pydantic type of a value for this parameter, with the FMU's range."""
        bounds = Field(ge=self.min, le=self.max)
        if self.type == "Boolean":
            return bool
        if self.type == "Integer":
            return Annotated[int, Field(strict=True), bounds]
        return Annotated[quantity_type(self.dimension), bounds]

    def convert(self, value: Any) -> ParameterValue:
        """Convert a raw scenario value; raises ValueError (with the reason) if it does not fit."""
        if self.type == "Boolean":
            if not isinstance(value, bool):
                raise ValueError(f"{self.name} is a Boolean: write true or false, not {value!r}")
            return value
        if self.type == "Integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{self.name} is an Integer, not {value!r}")
            number: float = value
        else:
            number = to_si(value, self.dimension)
        if (self.min is not None and number < self.min) or (self.max is not None and number > self.max):
            low = "-inf" if self.min is None else f"{self.min:g}"
            high = "inf" if self.max is None else f"{self.max:g}"
            raise ValueError(f"{self.name} = {number:g} is outside the FMU's range [{low}, {high}]")
        return number


#: A parameter table: name -> :class:`Parameter`.
ParameterTable = Mapping[str, Parameter]


def _parameters(table: Table, exclude: frozenset[str] = frozenset()) -> ParameterTable:
    return MappingProxyType(
        {
            v.name: Parameter(v.name, v.type, _dimension(v.unit), v.start, v.min, v.max, v.description)  # type: ignore[arg-type]
            for v in table.variables
            if v.causality == "parameter" and v.name not in exclude
        }
    )


_CONTROLLER_TABLE = design_table()

#: Every parameter of the ``HydraulicBrake`` FMU.
PLANT_PARAMETERS: Final[ParameterTable] = _parameters(table_of("HydraulicBrake"))
#: Every parameter of the ``BrakeController`` FMU but ``mode`` and ``Ts``.
CONTROLLER_PARAMETERS: Final[ParameterTable] = _parameters(_CONTROLLER_TABLE, frozenset({"mode", "Ts"}))

#: The controller's sample time Ts (s) of the shipped design. Communication steps are
#: whole multiples of it.
CONTROLLER_TS: Final = float(_CONTROLLER_TABLE.by_name("Ts").start)  # type: ignore[arg-type]
#: Valve voltage limits (V): the plant clips its command to them.
U_V_MIN: Final = 0.0
U_V_MAX: Final = 10.0

#: The plant FMU's start values: the paper's identified plant.
NOMINAL_PLANT: Final = MappingProxyType({name: p.start for name, p in PLANT_PARAMETERS.items()})

#: Named parameter sets of the plant FMU.
PARAMETER_SETS: Final = tuple(parameter_set_names("HydraulicBrake"))

#: Inputs of a controller design (``[controller.design]``), SI: the model it is designed
#: for, the paper's LQR weights (Q = diag(q_pc, q_po), R = r; dimensionless, in the paper's
#: scaling), the w1 low-pass and the valve limits. Missing ones take the design's defaults.
DESIGN_INPUTS: Final[Mapping[str, Dimension]] = MappingProxyType(
    {
        "k_pc": RATE,
        "k_po": RATE,
        "k_dc": PRESSURE_PER_VOLT,
        "design_speed": ANGULAR_SPEED,
        "w2_order": DIMENSIONLESS,
        "u_zero": VOLTAGE,
        "u_v_min": VOLTAGE,
        "u_v_max": VOLTAGE,
        "q_pc": DIMENSIONLESS,
        "q_po": DIMENSIONLESS,
        "r": DIMENSIONLESS,
        "w1_filter_cutoff": FREQUENCY,
        "w1_filter_order": DIMENSIONLESS,
    }
)


class _ParameterModel(BaseModel):
    """Base of the generated parameter tables: every field optional, unknown keys rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    def values(self) -> dict[str, Any]:
        """Return the parameters that are set, by name (SI floats, ints, bools)."""
        return {name: value for name, value in self.model_dump(by_alias=True).items() if value is not None}


def _python_name(name: str) -> str:
    return name.replace("[", "_").replace("]", "").replace(",", "_")


def _table_model(name: str, table: ParameterTable, doc: str) -> type[_ParameterModel]:
    fields: dict[str, Any] = {
        _python_name(key): (parameter.field_type() | None, Field(default=None, alias=key))
        for key, parameter in table.items()
    }
    model = create_model(name, __base__=_ParameterModel, __doc__=doc, **fields)
    model.__module__ = __name__
    return model


if TYPE_CHECKING:
    # The tables are made at run time from the parameter tables above; what a type checker
    # can know of them is that they are parameter models.
    class PlantParameters(_ParameterModel): ...

    class ControllerParameters(_ParameterModel): ...

else:
    PlantParameters = _table_model("PlantParameters", PLANT_PARAMETERS, "Plant parameter values set by a scenario.")
    ControllerParameters = _table_model(
        "ControllerParameters", CONTROLLER_PARAMETERS, "Controller parameter overrides set by a scenario."
    )


def _design_model() -> type[_ParameterModel]:
    fields: dict[str, Any] = {key: (quantity_type(dim) | None, None) for key, dim in DESIGN_INPUTS.items()}
    fields["w1_filter_order"] = (Annotated[int, Field(strict=True, ge=1, le=8)] | None, None)
    model = create_model(
        "DesignTable", __base__=_ParameterModel, __doc__="Inputs of a controller design for the scenario (SI).", **fields
    )
    model.__module__ = __name__
    return model


if TYPE_CHECKING:

    class DesignTable(_ParameterModel): ...

else:
    DesignTable = _design_model()


def design_inputs(values: Mapping[str, Any], base: Any = None) -> Any:
    """The :class:`smartbrake.controller.design.DesignInputs` for ``[controller.design]`` values.

    Parameters
    ----------
    values : mapping
        Design inputs by scenario key, SI (``DesignTable.values()``, or a sweep's).
    base : smartbrake.controller.design.DesignInputs, optional
        What the missing inputs are taken from (default: the design's defaults).

    Returns
    -------
    smartbrake.controller.design.DesignInputs
        In the design's units (MPa/V for ``k_dc``).
    """
    from smartbrake.controller.design import DesignInputs

    base = base if base is not None else DesignInputs()
    changes: dict[str, Any] = {}
    if "q_pc" in values or "q_po" in values:
        q_pc, q_po = values.get("q_pc", base.Q[0][0]), values.get("q_po", base.Q[1][1])
        changes["Q"] = ((float(q_pc), 0.0), (0.0, float(q_po)))
    if "r" in values:
        changes["R"] = float(values["r"])
    renamed = {"w1_filter_cutoff": "filter_cutoff_hz", "w1_filter_order": "filter_order"}
    for key, value in values.items():
        if key not in ("q_pc", "q_po", "r"):
            changes[renamed.get(key, key)] = value * 1e-6 if key == "k_dc" else value
    return replace(base, **changes)


@cache
def _parameter_set(name: str) -> Mapping[str, ParameterValue]:
    return MappingProxyType(load_parameter_set(name, "HydraulicBrake"))


def plant_values(parameter_set: str | None, overrides: Mapping[str, ParameterValue]) -> dict[str, ParameterValue]:
    """The plant parameters a scenario sets: its named set, then its overrides."""
    values = dict(_parameter_set(parameter_set)) if parameter_set is not None else {}
    values.update(overrides)
    return values


def max_reference_pressure(plant: Mapping[str, ParameterValue]) -> float:
    """Highest caliper pressure the valve can hold in steady state: k_dc * (10 V - u_zero).

    Parameters
    ----------
    plant : mapping of str to value
        Plant parameter values set by the scenario (SI); missing ones take the FMU's start
        values (:data:`NOMINAL_PLANT`).

    Returns
    -------
    float
        Pressure in Pa (1.05 MPa for the nominal plant).
    """
    k_dc = float(plant.get("k_dc", NOMINAL_PLANT["k_dc"]))
    u_zero = float(plant.get("u_zero", NOMINAL_PLANT["u_zero"]))
    return k_dc * (U_V_MAX - u_zero)
