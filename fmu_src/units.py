"""FMI unit definitions: every unit string of a variable table as SI base-unit exponents.

A unit string is a product of atoms, each with an optional integer power, divided by
at most one more product: ``"Pa"``, ``"N.m/Pa"``, ``"MPa/(V.s)"``, ``"1/s"``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from smartbrake.errors import InputError

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# atom: (factor to SI, exponents over BASE)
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
}

#: Display units offered for a unit: name -> factor (display = factor * value).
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
class Unit:
    """A unit as an SI factor and base-unit exponents."""

    name: str
    factor: float
    exponents: tuple[int, ...]


def _product(text: str) -> tuple[float, list[int]]:
    factor, exps = 1.0, [0] * len(BASE)
    for term in text.split("."):
        m = _TERM.match(term)
        if not m or m.group(1) not in _ATOMS:
            raise InputError(f"unknown unit term {term!r}")
        power = int(m.group(2) or 1)
        f, e = _ATOMS[m.group(1)]
        factor *= f ** power
        exps = [a + power * b for a, b in zip(exps, e)]
    return factor, exps


def parse(name: str) -> Unit:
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
    return Unit(name, factor, tuple(exps))
