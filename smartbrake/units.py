"""Units, the one module for them: scenario quantities, FMI unit definitions, display units.

**Scenario and command-line quantities** (pint). Every physical field of a scenario
accepts either a plain number, taken to be in the field's SI unit, or a string with a
unit that pint understands (``"0.7 MPa"``, ``"400 rpm"``, ``"20 ms"``, ``"7 V"``). The
value is converted once, at load time, to an SI float; nothing downstream sees a unit
again.

A string whose dimension does not match the field is an error, never a silent scale.
Angles get one extra check that pint does not make: pint treats the radian as
dimensionless, so ``"1 Hz"`` and ``"1 rad/s"`` convert into each other with a factor
of one, which would be a silent 2*pi error. Angular speeds therefore need a unit that
names an angle (``rpm``, ``rad/s``, ``deg/s``, ``turn/min``), and frequencies must not
name one (``Hz``, ``1/s``).

**FMI unit definitions** (:func:`parse_fmi_unit`). The unit strings of the variable
tables (``"Pa"``, ``"N.m/Pa"``, ``"MPa/(V.s)"``, ``"1/s"``): products of atoms, each with an
optional integer power, divided by at most one more product, as SI base-unit exponents
and a factor for ``modelDescription.xml``.

**Display units** (:data:`DISPLAY_UNITS`, :func:`format_quantity`): the ``<DisplayUnit>``
elements of the FMUs, and how reports show a value (SI prefixes, rpm for rad/s).
"""

from __future__ import annotations

import importlib
import math
import re
import sys
from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import TYPE_CHECKING, Annotated, Any, get_args

from pydantic import BeforeValidator, WithJsonSchema

from smartbrake.errors import InputError

if TYPE_CHECKING:
    import pint

__all__ = [
    "Dimension",
    "unit_registry",
    "to_si",
    "COMMON_UNITS",
    "quantity_type",
    "dimension_of",
    "dimension_for",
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
    "FmiUnit",
    "parse_fmi_unit",
    "FMI_BASE_UNITS",
    "DISPLAY_UNITS",
    "PREFIXED_UNITS",
    "CONVERTED_UNITS",
    "format_quantity",
]


#: Optional libraries that pint's import loads when they are installed (``pint.compat``), for
#: formatting (babel) and for arrays of other libraries (dask, scipy, uncertainties). A string
#: converted to a float needs none of them, and dask alone is a third of ``smartbrake
#: validate``'s CPU time, so pint is imported with those not yet loaded hidden.
_PINT_OPTIONAL = ("babel", "dask", "scipy", "uncertainties")


def _import_pint() -> ModuleType:
    """Import pint without the optional libraries of :data:`_PINT_OPTIONAL` not yet loaded."""
    hidden = [name for name in _PINT_OPTIONAL if name not in sys.modules]
    for name in hidden:
        sys.modules[name] = None  # type: ignore[assignment]  # None in sys.modules: ImportError
    try:
        return importlib.import_module("pint")
    finally:
        for name in hidden:
            if sys.modules.get(name, ...) is None:
                del sys.modules[name]


@cache
def unit_registry() -> pint.UnitRegistry:
    """Return the package's single pint unit registry, created on first use.

    Returns
    -------
    pint.UnitRegistry
        The same registry on every call.
    """
    # pint is imported here, on the first string with a unit, so that a plain number, or a
    # tool that only reads units, pays nothing for it.
    pint = _import_pint()

    try:
        # pint's own cache of the parsed definitions (in the user's cache folder): a fifth of
        # the parse time; without a writable cache folder, parse them every time
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # any failure of the optional cache falls back to no cache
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


#: Dimensions of the FMU units that scenarios write most, with their examples.
_FMU_UNIT_DIMENSIONS: dict[str, Dimension] = {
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


def dimension_for(unit: str | None) -> Dimension:
    """The :class:`Dimension` whose plain numbers are in the FMU (variable-table) unit ``unit``."""
    if not unit or unit in _FMU_UNIT_DIMENSIONS:
        return _FMU_UNIT_DIMENSIONS[unit or "1"]
    pint_unit = unit.replace(".", "*")
    angle = 1 if "rad" in unit else 0
    return Dimension(f"quantity in {unit}", pint_unit, angle, f"1 {unit}")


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


#: pint's answers for the units that scenario files and command lines write most, so that such
#: a value converts without importing pint: (unit as written, the field's SI unit) -> factor.
#: Every other string, a unit of another dimension than the field's included, goes to pint,
#: which converts it or says why not. tests/test_scenario_units.py checks each entry against
#: pint. A lazily built registry alone would be simpler, but it is not cheap: importing pint and
#: building the registry from its definitions cache took 0.60-0.80 s of CPU (median 0.66 s, 5
#: runs, load ~11; the import alone 0.23-0.36 s, ``-X importtime`` agrees) against the ~0.1 s
#: that would make the table unnecessary, and ``validate`` takes 0.75 s of CPU in all. Measured by
#: ``.venv/bin/python -c "import time, smartbrake.units as u; t = time.process_time();
#: u.unit_registry(); print(time.process_time() - t)"``.
COMMON_UNITS: dict[tuple[str, str], float] = {
    ("Pa", "Pa"): 1.0, ("kPa", "Pa"): 1e3, ("MPa", "Pa"): 1e6, ("bar", "Pa"): 1e5,
    ("s", "s"): 1.0, ("ms", "s"): 1e-3,
    ("V", "V"): 1.0, ("mV", "V"): 1e-3,
    ("rpm", "rad/s"): 2.0 * math.pi / 60.0, ("rad/s", "rad/s"): 1.0,
    ("Hz", "Hz"): 1.0, ("1/s", "1/s"): 1.0,
    ("MPa/V", "Pa/V"): 1e6,
    ("%", "percent"): 1.0, ("%", "dimensionless"): 0.01,
}
_NUMBER_AND_UNIT = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(\S+)\s*")


def _parse_string(text: str, dimension: Dimension) -> float:
    match = _NUMBER_AND_UNIT.fullmatch(text)
    if match:
        factor = COMMON_UNITS.get((match.group(2), dimension.si_unit))
        if factor is not None:
            return float(match.group(1)) * factor
    return _parse_with_pint(text, dimension)


def _parse_with_pint(text: str, dimension: Dimension) -> float:
    ureg = unit_registry()
    import pint  # imported by unit_registry() (see there)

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


# ---------------------------------------------------------------- FMI unit definitions
#: The base units of an FMI ``<BaseUnit>`` element, in its attribute order.
FMI_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# atom: (factor to SI, exponents over FMI_BASE_UNITS)
_ATOMS: dict[str, tuple[float, tuple[int, ...]]] = {
    "1": (1.0, (0, 0, 0, 0, 0, 0, 0, 0)),
    "kg": (1.0, (1, 0, 0, 0, 0, 0, 0, 0)),
    "m": (1.0, (0, 1, 0, 0, 0, 0, 0, 0)),
    "s": (1.0, (0, 0, 1, 0, 0, 0, 0, 0)),
    "ms": (1e-3, (0, 0, 1, 0, 0, 0, 0, 0)),
    "A": (1.0, (0, 0, 0, 1, 0, 0, 0, 0)),
    "K": (1.0, (0, 0, 0, 0, 1, 0, 0, 0)),
    "rad": (1.0, (0, 0, 0, 0, 0, 0, 0, 1)),
    "N": (1.0, (1, 1, -2, 0, 0, 0, 0, 0)),
    "Pa": (1.0, (1, -1, -2, 0, 0, 0, 0, 0)),
    "MPa": (1e6, (1, -1, -2, 0, 0, 0, 0, 0)),
    "V": (1.0, (1, 2, -3, -1, 0, 0, 0, 0)),
    "J": (1.0, (1, 2, -2, 0, 0, 0, 0, 0)),
    "W": (1.0, (1, 2, -3, 0, 0, 0, 0, 0)),
}

#: Display units of a unit, the FMUs' ``<DisplayUnit>`` elements: name -> factor
#: (display = factor * value).
DISPLAY_UNITS: dict[str, dict[str, float]] = {
    "Pa": {"MPa": 1e-6, "bar": 1e-5},
    "rad/s": {"rpm": 60.0 / (2.0 * math.pi)},
    "s": {"ms": 1e3},
    "rad": {"deg": 180.0 / math.pi},
    "Pa/s": {"MPa/s": 1e-6},
    "Pa/V": {"MPa/V": 1e-6},
}

_TERM = re.compile(r"^([A-Za-z1]+)(-?\d+)?$")


@dataclass(frozen=True)
class FmiUnit:
    """A unit of a variable table as an SI factor and FMI base-unit exponents."""

    name: str
    factor: float
    exponents: tuple[int, ...]


def _product(text: str) -> tuple[float, list[int]]:
    factor, exps = 1.0, [0] * len(FMI_BASE_UNITS)
    for term in text.split("."):
        m = _TERM.match(term)
        if not m or m.group(1) not in _ATOMS:
            raise InputError(f"unknown unit term {term!r}")
        power = int(m.group(2) or 1)
        f, e = _ATOMS[m.group(1)]
        factor *= f ** power
        exps = [a + power * b for a, b in zip(exps, e)]
    return factor, exps


def parse_fmi_unit(name: str) -> FmiUnit:
    """Parse a unit string of a variable table.

    Raises
    ------
    InputError
        On an atom this module does not know.
    """
    num, _, den = name.partition("/")
    factor, exps = _product(num)
    if den:
        f, e = _product(den.strip("()"))
        factor /= f
        exps = [a - b for a, b in zip(exps, e)]
    return FmiUnit(name, factor, tuple(exps))


#: Units reports show with an SI prefix (27.3 kPa, 350 ms).
PREFIXED_UNITS = frozenset({"Pa", "s", "V", "Pa/s", "N.m", "Pa/V"})
#: Units reports convert for people: unit -> (factor, shown unit).
CONVERTED_UNITS: dict[str, tuple[float, str]] = {"rad/s": (DISPLAY_UNITS["rad/s"]["rpm"], "rpm"), "-": (1.0, "")}
_PREFIXES = ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"))


def format_quantity(value: float, unit: str) -> str:
    """A finite value in SI ``unit`` as reports show it: 4 significant digits, an SI prefix
    for :data:`PREFIXED_UNITS` (no multiples of seconds), rpm for rad/s, no unit for ``"-"``."""
    if unit in CONVERTED_UNITS:
        scale, shown = CONVERTED_UNITS[unit]
        return f"{value * scale:.4g} {shown}".strip()
    if unit not in PREFIXED_UNITS or value == 0:
        return f"{value:.4g} {unit}".strip()
    magnitude = abs(float(f"{value:.4g}"))
    factor, prefix = next(((f, p) for f, p in _PREFIXES if magnitude >= f * (1 - 1e-12)), _PREFIXES[-1])
    if unit == "s" and factor > 1:
        factor, prefix = 1.0, ""
    return f"{value / factor:.4g} {prefix}{unit}"
