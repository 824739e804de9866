"""Physical quantities in scenario files: one unit registry and the SI conversion.

Every physical field of a scenario accepts either a plain number, taken to be in the
field's SI unit, or a string with a unit that pint understands (``"0.7 MPa"``,
``"400 rpm"``, ``"20 ms"``, ``"7 V"``). The value is converted once, at load time, to
an SI float; nothing downstream sees a unit again.

A string whose dimension does not match the field is an error, never a silent scale.
Angles get one extra check that pint does not make: pint treats the radian as
dimensionless, so ``"1 Hz"`` and ``"1 rad/s"`` convert into each other with a factor
of one, which would be a silent 2*pi error. Angular speeds therefore need a unit that
names an angle (``rpm``, ``rad/s``, ``deg/s``, ``turn/min``), and frequencies must not
name one (``Hz``, ``1/s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Annotated, Any, get_args

import pint
from pydantic import BeforeValidator, WithJsonSchema

__all__ = [
    "Dimension",
    "unit_registry",
    "to_si",
    "quantity_type",
    "dimension_of",
    "PRESSURE",
    "ANGULAR_SPEED",
    "DURATION",
    "VOLTAGE",
    "FREQUENCY",
    "RATE",
    "PRESSURE_PER_VOLT",
    "TORQUE",
    "TORQUE_PER_PRESSURE",
    "ANGLE",
    "DIMENSIONLESS",
    "PERCENT",
    "COUNT",
    "Pressure",
    "AngularSpeed",
    "Duration",
    "Voltage",
    "Frequency",
    "Rate",
    "PressurePerVolt",
    "TorquePerPressure",
    "Angle",
    "Dimensionless",
]


@cache
def unit_registry() -> pint.UnitRegistry:
    """Return the package's single pint unit registry, created on first use.

    Returns
    -------
    pint.UnitRegistry
        The same registry on every call.
    """
    return pint.UnitRegistry()


@dataclass(frozen=True)
class Dimension:
    """What a physical field holds, and how a value for it is converted to SI.

    Parameters
    ----------
    name : str
        Human name used in error messages ("pressure").
    si_unit : str
        The unit that plain numbers are taken to be in, and that strings are converted
        to (a pint unit expression, e.g. ``"Pa"``, ``"rad/s"``).
    angle_exponent : int or None
        Required power of the radian in the unit of a string value: 1 for angles and
        angular speeds, 0 for quantities that must not name an angle. None accepts
        either (unused so far, kept for dimensionless ratios).
    example : str
        A valid string value, quoted in error messages.
    """

    name: str
    si_unit: str
    angle_exponent: int | None
    example: str

    @property
    def symbol(self) -> str:
        """The SI unit as written in docs and messages ("Pa", "rad/s", "-")."""
        return self.si_unit if self.si_unit != "dimensionless" else "-"


PRESSURE = Dimension("pressure", "Pa", 0, "0.7 MPa")
ANGULAR_SPEED = Dimension("angular speed", "rad/s", 1, "400 rpm")
DURATION = Dimension("time", "s", 0, "20 ms")
VOLTAGE = Dimension("voltage", "V", 0, "7 V")
FREQUENCY = Dimension("frequency", "Hz", 0, "5 Hz")
RATE = Dimension("rate", "1/s", 0, "40 1/s")
PRESSURE_PER_VOLT = Dimension("pressure per voltage", "Pa/V", 0, "0.35 MPa/V")
TORQUE = Dimension("torque", "N*m", 0, "147 N*m")
TORQUE_PER_PRESSURE = Dimension("torque per pressure", "N*m/Pa", 0, "1e-4 N*m/Pa")
ANGLE = Dimension("angle", "rad", 1, "90 deg")
DIMENSIONLESS = Dimension("dimensionless number", "dimensionless", 0, "50 %")
#: Percent: plain numbers are percent (``5`` means 5 %), ``"5 %"`` also works.
PERCENT = Dimension("percentage", "percent", 0, "5 %")
#: A count of events (frames, overruns): a plain number.
COUNT = Dimension("count", "dimensionless", 0, "3")


def _article(noun: str) -> str:
    """``"a pressure"``, ``"an angle"``."""
    return ("an " if noun[0] in "aeiou" else "a ") + noun


def _radian_exponent(quantity: pint.Quantity) -> float:
    """Power of the radian in ``quantity``'s root units (pint's radian is dimensionless)."""
    root = quantity.to_root_units()
    # pint types unit exponents as any Scalar, complex included; they are real numbers
    return float(dict(root._units).get("radian", 0))  # type: ignore[arg-type]


def to_si(value: Any, dimension: Dimension) -> float:
    """Convert a scenario value to an SI float of ``dimension``.

    Parameters
    ----------
    value : float, int or str
        A number (already in ``dimension.si_unit``) or a string with a unit.
    dimension : Dimension
        What the field holds.

    Returns
    -------
    float
        The value in ``dimension.si_unit``.

    Raises
    ------
    ValueError
        If the value is not a number or a string, does not parse, has another
        dimension, or names (or fails to name) an angle where that matters. The
        message names the expected dimension and an example; the caller adds the key.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected {_article(dimension.name)}, got a boolean")
    if isinstance(value, int | float):
        result = float(value)
    elif isinstance(value, str):
        result = _parse_string(value, dimension)
    else:
        raise ValueError(
            f"expected {_article(dimension.name)} as a number in {dimension.symbol} or a string "
            f"with a unit like {dimension.example!r}, got {type(value).__name__}"
        )
    if not math.isfinite(result):
        raise ValueError(f"expected a finite {dimension.name}, got {value!r}")
    return result


def _parse_string(text: str, dimension: Dimension) -> float:
    ureg = unit_registry()
    try:
        quantity: pint.Quantity = ureg.Quantity(text.strip())
    except (pint.PintError, ValueError, TypeError, AttributeError, SyntaxError) as exc:
        raise ValueError(
            f"cannot read {text!r} as {_article(dimension.name)} ({exc}); "
            f"write a number in {dimension.symbol} or e.g. {dimension.example!r}"
        ) from None
    if not isinstance(quantity, ureg.Quantity):  # e.g. "2" parses to a plain number
        quantity = ureg.Quantity(quantity)
    if quantity.unitless and dimension.si_unit not in ("dimensionless", "percent"):
        raise ValueError(
            f"{text!r} has no unit: write a plain number (in {dimension.symbol}) "
            f"or a value with a unit, e.g. {dimension.example!r}"
        )
    target = ureg.Unit(dimension.si_unit)
    if quantity.dimensionality != target.dimensionality:
        raise ValueError(
            f"{text!r} is not {_article(dimension.name)} (its unit is "
            f"{quantity.units:~}); expected e.g. {dimension.example!r}"
        )
    if dimension.angle_exponent is not None:
        exponent = _radian_exponent(quantity)
        if exponent != dimension.angle_exponent:
            if dimension.angle_exponent:
                hint = "name the angle (rpm, rad/s, deg/s, turn/min)"
            else:
                hint = "it must not name an angle (use Hz or 1/s for a frequency)"
            raise ValueError(
                f"{text!r} is ambiguous as {_article(dimension.name)}: {hint}; "
                f"expected e.g. {dimension.example!r}"
            )
    return float(quantity.to(target).magnitude)


def quantity_type(dimension: Dimension) -> Any:
    """Return an annotated float type whose pydantic validator converts to SI.

    Parameters
    ----------
    dimension : Dimension
        What the field holds.

    Returns
    -------
    typing.Annotated
        ``Annotated[float, dimension, ...]`` for use as a pydantic field type; the
        dimension rides along as metadata (see :func:`dimension_of`).
    """
    return Annotated[
        float,
        dimension,
        BeforeValidator(lambda value: to_si(value, dimension)),
        WithJsonSchema(
            {
                "anyOf": [{"type": "number"}, {"type": "string"}],
                "description": f"{dimension.name}: a number in {dimension.symbol} "
                f"or a string with a unit, e.g. {dimension.example!r}",
            }
        ),
    ]


def dimension_of(annotated: Any) -> Dimension:
    """Return the :class:`Dimension` of a type made by :func:`quantity_type`.

    Raises
    ------
    TypeError
        If ``annotated`` carries no dimension.
    """
    for item in get_args(annotated)[1:]:
        if isinstance(item, Dimension):
            return item
    raise TypeError(f"{annotated!r} is not a quantity type")


Pressure = quantity_type(PRESSURE)
AngularSpeed = quantity_type(ANGULAR_SPEED)
Duration = quantity_type(DURATION)
Voltage = quantity_type(VOLTAGE)
Frequency = quantity_type(FREQUENCY)
Rate = quantity_type(RATE)
PressurePerVolt = quantity_type(PRESSURE_PER_VOLT)
TorquePerPressure = quantity_type(TORQUE_PER_PRESSURE)
Angle = quantity_type(ANGLE)
Dimensionless = quantity_type(DIMENSIONLESS)
