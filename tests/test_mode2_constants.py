"""Mode 2's constants are written twice, as ``#define`` in the BrakeController's C and as names
in ``controller.cancellation`` (the Python reference reads those): the two must agree, also for
branches no tick-for-tick test reaches."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from smartbrake.controller import cancellation
from smartbrake.controller.cancellation import GuardTrip, LevelState

MODEL_C = Path(cancellation.__file__).resolve().parents[1] / "fmu_src" / "BrakeController" / "model.c"
DEFINES = {name: value for name, value in
           re.findall(r"^#define ([A-Z][A-Z0-9_]*) ([-+0-9.eL]+)\b", MODEL_C.read_text(), re.MULTILINE)}
#: The C names with a Python twin of the same name (the C's own: units, tick limits, LV_*/GUARD_WHY_*).
SHARED = sorted(name for name in DEFINES if isinstance(getattr(cancellation, name, None), (int, float)))


def test_the_shared_constants_are_found() -> None:
    # the names the guard, the identification and the harmonics use: the regex read them all
    assert {"ID_BOUND", "ID_FAILS", "ID_LIMITED", "LEVEL_FLOOR", "LEVEL_SETTLE", "LEVEL_RAILS", "GUARD_E_CLIP", "ADAPT_HOLD", "AFC_LP_DIV",
            "AFC_PULL_DIV",
            "AFC_OVER"} <= set(SHARED)


@pytest.mark.parametrize("name", SHARED)
def test_c_and_python_agree(name: str) -> None:
    assert float(DEFINES[name].rstrip("L")) == float(getattr(cancellation, name))


@pytest.mark.parametrize(("prefix", "enum"), [("LV_", LevelState), ("GUARD_WHY_", GuardTrip)])
def test_the_c_codes_are_the_python_enums(prefix: str, enum: type[LevelState] | type[GuardTrip]) -> None:
    c = {name.removeprefix(prefix): int(value) for name, value in DEFINES.items() if name.startswith(prefix)}
    python = {member.name: int(member) for member in enum if member.name != "NONE"}
    assert c and c == python
