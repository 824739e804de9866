"""Units: SI numbers pass through, strings convert, a wrong dimension is an error naming the key."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from smartbrake import units
from smartbrake.scenarios.load import load_scenario, validate
from smartbrake.units import to_si


@pytest.mark.parametrize(
    ("value", "dimension", "expected"),
    [
        ("0.7 MPa", units.PRESSURE, 0.7e6),
        ("7 bar", units.PRESSURE, 7e5),
        (7e5, units.PRESSURE, 7e5),
        ("400 rpm", units.ANGULAR_SPEED, 400 * 2 * math.pi / 60),
        ("90 deg/s", units.ANGULAR_SPEED, math.pi / 2),
        ("20 ms", units.DURATION, 0.02),
        ("7 V", units.VOLTAGE, 7.0),
        ("250 mV", units.VOLTAGE, 0.25),
        ("5 Hz", units.FREQUENCY, 5.0),
        ("40 1/s", units.RATE, 40.0),
        ("0.35 MPa/V", units.PRESSURE_PER_VOLT, 0.35e6),
        ("90 deg", units.ANGLE, math.pi / 2),
        ("50 %", units.DIMENSIONLESS, 0.5),
        ("5 %", units.PERCENT, 5.0),
        (5, units.PERCENT, 5.0),
        (3, units.DURATION, 3.0),
    ],
)
def test_values_convert_to_si(value: object, dimension: units.Dimension, expected: float) -> None:
    assert to_si(value, dimension) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("value", "dimension", "words"),
    [
        ("3 V", units.PRESSURE, "not a pressure"),
        ("0.7", units.PRESSURE, "no unit"),
        ("400 rpm", units.PRESSURE, "not a pressure"),
        ("6 Hz", units.ANGULAR_SPEED, "name the angle"),  # 1 Hz would silently be 1 rad/s
        ("2 rad/s", units.FREQUENCY, "must not name an angle"),
        ("20 blargs", units.DURATION, "cannot read"),
        (True, units.DURATION, "boolean"),
        ([1], units.DURATION, "got list"),
        ("inf s", units.DURATION, "finite"),
        (math.nan, units.DURATION, "finite"),
    ],
)
def test_bad_values_are_errors(value: object, dimension: units.Dimension, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        to_si(value, dimension)


def test_one_registry() -> None:
    assert units.unit_registry() is units.unit_registry()


SCENARIO = """\
name = "units"
duration = {duration}
[controller]
mode = 0
[inputs.u_v]
kind = "constant"
value = {u_v}
[inputs.shaft_speed]
kind = "constant"
value = {speed}
"""


def write(tmp_path: Path, **values: str) -> Path:
    fields = {"duration": '"2000 ms"', "u_v": '"8000 mV"', "speed": '"200 rpm"', **values}
    path = tmp_path / "units.toml"
    path.write_text(SCENARIO.format(**fields), encoding="utf-8")
    return path


def test_a_loaded_scenario_holds_si_floats(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path))
    assert scenario.duration == 2.0
    assert scenario.inputs.u_v.value == pytest.approx(8.0)
    assert scenario.inputs.shaft_speed.value == pytest.approx(200 * 2 * math.pi / 60)


def test_plain_numbers_are_si(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, duration="2", u_v="8", speed="20.9"))
    assert (scenario.duration, scenario.inputs.u_v.value, scenario.inputs.shaft_speed.value) == (2.0, 8.0, 20.9)


@pytest.mark.parametrize(
    ("field", "value", "key", "line"),
    [
        ("duration", '"2 MPa"', "duration", 2),
        ("u_v", '"8 MPa"', "inputs.u_v.value", 7),
        ("speed", '"3 V"', "inputs.shaft_speed.value", 10),
    ],
)
def test_a_wrong_dimension_names_the_key(tmp_path: Path, field: str, value: str, key: str, line: int) -> None:
    (problem,) = validate(write(tmp_path, **{field: value}))
    assert (problem.key, problem.line) == (key, line)
    assert "is not a" in problem.message


_DIMENSIONS = {d.si_unit: d for d in (units.PRESSURE, units.ANGULAR_SPEED, units.DURATION, units.VOLTAGE,
                                      units.FREQUENCY, units.RATE, units.PRESSURE_PER_VOLT, units.DIMENSIONLESS,
                                      units.PERCENT)}


@pytest.mark.parametrize(("unit", "si_unit"), sorted(units.COMMON_UNITS))
def test_common_units_convert_as_pint_does(unit: str, si_unit: str) -> None:
    """The table that spares a typical file the pint import holds pint's own answers."""
    dimension = _DIMENSIONS[si_unit]
    for number in ("1", "0.7", "-2.5e-3", "400", ".5", "7"):
        for text in (f"{number} {unit}", f"{number}{unit}"):
            assert to_si(text, dimension) == pytest.approx(units._parse_with_pint(text, dimension), rel=1e-15, abs=0)


def test_validate_imports_neither_pint_nor_the_heavy_libraries() -> None:
    """`smartbrake validate` of the example loads the schema only; pint, when a unit needs it,
    comes without the optional libraries it would import (dask, scipy), which stay importable."""
    code = (
        "import sys\n"
        "from smartbrake.cli import main\n"
        "assert main(['validate', sys.argv[1]]) == 0\n"
        "heavy = ('pint', 'dask', 'scipy', 'control', 'matplotlib', 'pandas', 'fmpy')\n"
        "assert not [m for m in heavy if m in sys.modules], [m for m in heavy if m in sys.modules]\n"
        "from smartbrake.units import PRESSURE, to_si\n"
        "assert to_si('7 atm', PRESSURE) == 709275.0\n"
        "assert 'pint' in sys.modules and 'dask' not in sys.modules and 'scipy' not in sys.modules\n"
        "import dask, scipy\n"
    )
    example = Path(__file__).resolve().parents[1] / "scenarios" / "example.toml"
    proc = subprocess.run([sys.executable, "-c", code, str(example)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_the_pytest_plugin_and_the_scenario_package_import_no_library() -> None:
    """Every pytest run in the venv loads the plugin: it, and `import smartbrake.scenarios`, load
    none of numpy, pydantic, pint, control, matplotlib, dask or scipy (the design table included)."""
    code = (
        "import sys\n"
        "import smartbrake.scenarios, smartbrake.scenarios.pytest_plugin\n"
        "heavy = ('numpy', 'pydantic', 'pint', 'control', 'matplotlib', 'dask', 'scipy')\n"
        "loaded = sorted({m.split('.')[0] for m in sys.modules} & set(heavy))\n"
        "assert not loaded, loaded\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
