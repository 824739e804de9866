"""The parameters a scenario may set on the plant and on the controller, from the FMUs' own tables.

There is one source of truth: the variable tables the FMUs are generated from
(``fmu_src/<Model>/variables.toml``). :data:`PLANT_PARAMETERS` holds every parameter of
``HydraulicBrake``, :data:`CONTROLLER_PARAMETERS` every parameter of ``BrakeController``
(array elements by their FMI names, ``"K[1]"``, ``"Phi[2,3]"``) except ``mode`` (the
``[controller] mode`` key) and ``Ts`` (fixed by the design; the communication step is a
whole multiple of it). Each entry knows its type, unit, range and start value, so the
tables (:class:`KeyedTable`) of ``[plant.parameters]`` and ``[controller.parameters]`` report an unknown
name, a wrong unit or a value out of the FMU's range at its own key, and the runner hands
the values to the FMU as they are.

A plain number is in the variable's own unit (SI for the plant; the controller's design
arrays are in the paper's units, MPa and V); a string with a unit is converted to it.

``[controller.design]`` holds the inputs of a controller design computed for the scenario
(:data:`DESIGN_INPUTS`, SI), turned into :class:`smartbrake.controller.design.DesignInputs`
by :func:`smartbrake.scenarios.runner.design_inputs`.

Cheap to import: the tables are read for names, types, units and ranges, without the
start values that the controller design computes (the FMU's own start values are its
business; a scenario that sets nothing keeps them).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from types import MappingProxyType
from typing import TYPE_CHECKING, Annotated, Any, Final, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainSerializer,
    PlainValidator,
    TypeAdapter,
    ValidationError,
    WithJsonSchema,
    create_model,
)

from smartbrake.controller.design_file import default_sample_time
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_names
from smartbrake.fmu_src.plant_defaults import U_V_MAX, U_V_MIN, max_reference_pressure
from smartbrake.fmu_src.vartable import ParameterValue, Table, load_table, table_path
from smartbrake.units import (
    ANGULAR_SPEED,
    DIMENSIONLESS,
    FREQUENCY,
    PRESSURE_PER_VOLT,
    RATE,
    VOLTAGE,
    Dimension,
    dimension_for,
    quantity_type,
    to_si,
)

__all__ = [
    "Parameter",
    "ParameterTable",
    "KeyedTable",
    "keyed_table",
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
    "plant_values",
    "max_reference_pressure",
]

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
    start : float, int, bool or None
        The FMU's start value (None for the controller's design parameters, whose start
        values the design computes at build time).
    min, max : float or None
        The FMU's range.
    description : str
    """

    name: str
    type: Literal["Real", "Integer", "Boolean"]
    dimension: Dimension
    start: ParameterValue | None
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
            v.name: Parameter(v.name, v.type, dimension_for(v.unit), v.start, v.min, v.max, v.description)  # type: ignore[arg-type]
            for v in table.variables
            if v.causality == "parameter" and v.name not in exclude
        }
    )


#: Every parameter of the ``HydraulicBrake`` FMU.
PLANT_PARAMETERS: Final[ParameterTable] = _parameters(load_table(table_path("HydraulicBrake")))
#: Every parameter of the ``BrakeController`` FMU but ``mode`` and ``Ts``.
CONTROLLER_PARAMETERS: Final[ParameterTable] = _parameters(
    load_table(table_path("BrakeController"), require_starts=False), frozenset({"mode", "Ts"})
)

#: The controller's sample time Ts (s) of the shipped design. Communication steps are
#: whole multiples of it.
CONTROLLER_TS: Final = default_sample_time()

#: The plant FMU's start values: the paper's identified plant.
NOMINAL_PLANT: Final[Mapping[str, ParameterValue]] = MappingProxyType(
    {name: p.start for name, p in PLANT_PARAMETERS.items() if p.start is not None}
)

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

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)

    def values(self) -> dict[str, Any]:
        """Return the parameters that are set, by name (SI floats, ints, bools)."""
        return {name: value for name, value in self.model_dump(by_alias=True).items() if value is not None}


class KeyedTable:
    """The values of a table whose keys are an FMU's variable names, SI once validated.

    ``[plant.parameters]``, ``[controller.parameters]`` and a sweep's ``plant`` and
    ``controller`` axes. The controller has over a thousand parameters (array elements by
    their FMI names): a pydantic model with a field for each takes seconds to build at
    import, so these tables are validated key by key, when a file has them (see
    :func:`keyed_table`). A problem is still reported at its own key.
    """

    def __init__(self, items: Mapping[str, Any] | None = None) -> None:
        self._items = dict(items or {})

    def values(self) -> dict[str, Any]:
        """The values that are set, by name (SI floats, ints, bools; lists or distributions for sweeps)."""
        return dict(self._items)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, KeyedTable) and other._items == self._items

    __hash__ = None  # type: ignore[assignment]  # mutable values (lists): not hashable

    def __repr__(self) -> str:
        return f"KeyedTable({self._items!r})"


def keyed_table(type_of: Mapping[str, Callable[[], Any]], what: str) -> Any:
    """The pydantic type of a :class:`KeyedTable` with the keys of ``type_of``.

    Parameters
    ----------
    type_of : mapping of str to callable
        Key -> a function returning the pydantic type of its value (called on first use
        of the key; keys in the order a table lists them).
    what : str
        What the table holds, for the JSON schema.

    Returns
    -------
    typing.Annotated
        A field type: an unknown key is an ``extra_forbidden`` error at that key, a bad
        value the error of its type at that key, as for a model with ``extra="forbid"``.
    """
    adapters: dict[str, TypeAdapter[Any]] = {}

    def adapter(key: str) -> TypeAdapter[Any]:
        if key not in adapters:
            adapters[key] = TypeAdapter(type_of[key]())
        return adapters[key]

    def validate(raw: Any) -> KeyedTable:
        if isinstance(raw, KeyedTable):
            return raw
        if not isinstance(raw, dict):
            raise ValidationError.from_exception_data(what, [{"type": "dict_type", "loc": (), "input": raw}])
        errors: list[Any] = []
        values: dict[str, Any] = {}
        for key, value in raw.items():
            if key not in type_of:
                errors.append({"type": "extra_forbidden", "loc": (key,), "input": value})
                continue
            try:
                values[key] = adapter(key).validate_python(value)
            except ValidationError as exc:
                errors += [{**error, "loc": (key, *error["loc"])} for error in exc.errors(include_url=False)]
        if errors:
            raise ValidationError.from_exception_data(what, errors)
        return KeyedTable({key: values[key] for key in type_of if key in values})

    return Annotated[
        KeyedTable,
        PlainValidator(validate),
        PlainSerializer(lambda table: table.values()),
        WithJsonSchema({"type": "object", "description": what}),
    ]


def _parameter_types(table: ParameterTable) -> dict[str, Callable[[], Any]]:
    return {name: parameter.field_type for name, parameter in table.items()}


if TYPE_CHECKING:
    # The tables are made at run time from the parameter tables above.
    PlantParameters = KeyedTable
    ControllerParameters = KeyedTable
else:
    #: ``[plant.parameters]``: values of HydraulicBrake's parameters, by name.
    PlantParameters = keyed_table(_parameter_types(PLANT_PARAMETERS), "plant parameter values set by a scenario")
    #: ``[controller.parameters]``: values of BrakeController's parameters, by FMI name.
    ControllerParameters = keyed_table(_parameter_types(CONTROLLER_PARAMETERS),
                                       "controller parameter overrides set by a scenario")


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


@cache
def _parameter_set(name: str) -> Mapping[str, ParameterValue]:
    return MappingProxyType(load_parameter_set(name, "HydraulicBrake"))


def plant_values(parameter_set: str | None, overrides: Mapping[str, ParameterValue]) -> dict[str, ParameterValue]:
    """The plant parameters a scenario sets: its named set, then its overrides."""
    values = dict(_parameter_set(parameter_set)) if parameter_set is not None else {}
    values.update(overrides)
    return values


