"""The error hierarchy is in one place, and its errors carry what went wrong as fields."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from smartbrake import errors
from smartbrake.errors import FMUError, InputError, RunAborted, SmartbrakeError
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FOLDERS = ("smartbrake", "controller", "fmu_src", "master", "hil", "scenarios")
#: Exception classes that may live elsewhere, with the reason. A failing pytest item of a
#: scenario check is pytest's business, not an error the package raises to its callers.
ALLOWED = {("scenarios/pytest_items.py", "ScenarioCheckFailed")}


def _exception_classes() -> list[tuple[str, str]]:
    """(file, class) of every class of the package that derives from an exception by name."""
    found = []
    for folder in PACKAGE_FOLDERS:
        for path in sorted((ROOT / folder).glob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ClassDef) and any(
                        ast.unparse(base).endswith(("Error", "Exception", "Aborted")) for base in node.bases):
                    found.append((str(path.relative_to(ROOT)), node.name))
    return found


def test_every_exception_class_is_defined_in_errors() -> None:
    elsewhere = [(f, c) for f, c in _exception_classes() if f != "smartbrake/errors.py" and (f, c) not in ALLOWED]
    assert elsewhere == []
    # and the five moved there
    for name in ("RunAborted", "ScenarioError", "SignalRangeError", "DeadlineError", "FeedbackAgeError"):
        assert issubclass(getattr(errors, name), SmartbrakeError), name


def test_an_input_error_is_a_value_error() -> None:
    assert issubclass(InputError, ValueError) and issubclass(errors.ScenarioError, InputError)


def test_a_failed_do_step_names_the_function_and_status(fmu_build) -> None:
    slot = controller_fmu_slot(fmu_build("BrakeController"))
    slot.start(0, 1_500_000, {})
    try:
        with pytest.raises(FMUError, match="not a whole multiple of Ts") as info:
            slot.do_step(0, 1_500_000)  # 1.5 ms: the controller refuses a step that is not a multiple of Ts
    finally:
        slot.stop()
    assert (info.value.function, info.value.status, info.value.status_name) == ("fmi2DoStep", 3, "Error")


def test_a_value_the_fmu_refuses_names_the_function_and_status(fmu_build) -> None:
    # FMPy raises its FMICallException; the slot keeps its function and status
    slot = plant_fmu_slot(fmu_build("HydraulicBrake"))
    try:
        with pytest.raises(FMUError, match="k_pc") as info:
            slot.start(0, 1_000_000, {"k_pc": -1.0})  # below the variable's min = 1e-3
    finally:
        slot.stop()
    assert (info.value.function, info.value.status_name) == ("fmi2SetReal", "Discard")  # out of range: FMI 2.0 2.1.3


def test_a_file_problem_has_no_fmi_call(tmp_path: Path) -> None:
    with pytest.raises(FMUError, match="no such file") as info:
        plant_fmu_slot(tmp_path / "none.fmu")
    assert (info.value.function, info.value.status, info.value.status_name) == (None, None, None)


def test_an_aborted_run_says_when_and_why(fmu_build) -> None:
    master = closed_loop(plant_fmu_slot(fmu_build("HydraulicBrake")), controller_fmu_slot(fmu_build("BrakeController")),
                         1.5e-3)
    with pytest.raises(RunAborted) as info:
        master.run(0.015, {"p_ref": lambda t: 0 * t, "shaft_speed": lambda t: 0 * t, "u_v_open_loop": lambda t: 0 * t})
    aborted = info.value
    assert aborted.time == 0.0 and "fmi2DoStep" in aborted.reason and str(aborted).endswith(aborted.reason)
    assert isinstance(aborted.__cause__, FMUError) and aborted.__cause__.function == "fmi2DoStep"
