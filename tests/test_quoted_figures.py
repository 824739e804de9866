"""Figures quoted in the shipped scenario files are what a run measures, not typed by hand.

A bound line of a ``[[checks]]`` entry may say ``# measured 0.61 s``: the scenario is run
(lock-step where it is a HIL scenario, so deterministic) and the check's value must round
to the quoted figure, within half a unit of its last digit (and 2 % for the DBC's
quantization and the FFT's leakage on the rig).
"""

from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

import pytest

from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.runner import Runner

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
MEASURED = re.compile(r"#.*?\bmeasured (-?\d+(?:\.\d+)?) (s|ms|%|Pa|kPa|MPa)(?![A-Za-z])")
SCALE = {"s": 1.0, "ms": 1e-3, "%": 1.0, "Pa": 1.0, "kPa": 1e3, "MPa": 1e6}


def quoted(path: Path) -> list[tuple[int, float, float, str]]:
    """``(check index, value SI, half a unit of the last digit SI, the quoted text)`` of each ``measured`` figure."""
    out, index, claimed = [], -1, set()
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip() == "[[checks]]":
            index += 1
        elif index >= 0 and line.lstrip().startswith("[") and not line.lstrip().startswith("[["):
            index = -1  # a table after the checks
        found = MEASURED.search(line)
        if found and index >= 0 and index not in claimed and re.match(r"\s*(max|min)\s*=", line):
            claimed.add(index)
            number = Decimal(found[1])
            half = Decimal(1).scaleb(number.as_tuple().exponent) / 2
            scale = SCALE[found[2]]
            out.append((index, float(number) * scale, float(half) * scale, f"{found[1]} {found[2]}"))
    return out


FILES = [path for path in sorted(SCENARIOS.glob("*.toml")) if quoted(path)]


def test_the_parser_reads_a_quoted_figure(tmp_path: Path) -> None:
    path = tmp_path / "x.toml"
    path.write_text('[[checks]]\nname = "a"\nmax = "1 s"   # measured 0.61 s\n[[checks]]\nmin = "-5 kPa"  # measured -1.4 kPa\n')
    assert quoted(path) == [(0, 0.61, pytest.approx(0.005), "0.61 s"), (1, -1400.0, pytest.approx(50.0), "-1.4 kPa")]


def test_the_example_quotes_its_figures() -> None:
    assert SCENARIOS / "example.toml" in FILES
    assert len(quoted(SCENARIOS / "example.toml")) == 5


@pytest.fixture(scope="module")
def runner(fmu_build) -> Runner:
    return Runner(fmus={name: fmu_build(name) for name in ("HydraulicBrake", "BrakeController")}, lockstep=True)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_quoted_figure_is_what_the_run_measures(path: Path, runner: Runner) -> None:
    outcome = runner.run(load_scenario(path), path)
    assert not outcome.error, outcome.error
    wrong = []
    for index, value, half, text in quoted(path):
        check = outcome.checks[index]
        tolerance = half * (1 + 1e-9) + (0.02 * abs(value) if outcome.target == "rig" else 0.0)
        if abs(check.value - value) > tolerance:
            wrong.append(f"{check.name!r}: the file says measured {text}, the run measures {check.value:.6g} {check.unit}")
    assert wrong == [], f"{path.name}: " + "; ".join(wrong)
