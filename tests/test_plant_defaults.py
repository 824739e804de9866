"""One source per constant: the paper's plant is HydraulicBrake's variable table.

The paper's values (Hansen et al., section III.D) are written out here as the independent
truth; the code under test reads them from the table, and nothing else in the package
writes them again.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from fmpy import read_model_description

from smartbrake.controller.cancellation import LoopPlant
from smartbrake.controller.design import DesignInputs
from smartbrake.controller.reference import DEFAULT_DEAD_TIME
from smartbrake.fmu_src import plant_defaults
from smartbrake.fmu_src.vartable import load_table, table_path
from smartbrake.hil.emulator import RigEmulator
from smartbrake.hil.rig_slot import RigSlot
from smartbrake.master.export import ClosedLoopSystem

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FOLDERS = ("smartbrake", "controller", "fmu_src", "master", "hil", "scenarios")

#: The paper's identified plant: k_pc, k_po in 1/s, k_dc in Pa/V, u_zero in V, dead time in s.
PAPER = {"k_pc": 40.0, "k_po": 70.0, "k_dc": 0.35e6, "u_zero": 7.0, "dead_time": 0.02}


def test_the_constants_are_the_papers() -> None:
    read = {"k_pc": plant_defaults.K_PC, "k_po": plant_defaults.K_PO, "k_dc": plant_defaults.K_DC,
            "u_zero": plant_defaults.U_ZERO, "dead_time": plant_defaults.DEAD_TIME}
    assert read == PAPER


def test_the_built_plant_fmu_starts_from_the_same_table(fmu_build) -> None:
    md = read_model_description(str(fmu_build("HydraulicBrake")))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"}
    assert {name: starts[name] for name in PAPER} == PAPER
    assert {name: float(value) for name, value in plant_defaults.PLANT_STARTS.items() if name in starts} == starts


def test_the_defaults_elsewhere_follow_the_table() -> None:
    inputs = DesignInputs()
    assert (inputs.k_pc, inputs.k_po, inputs.k_dc * 1e6) == (PAPER["k_pc"], PAPER["k_po"], pytest.approx(PAPER["k_dc"]))
    assert inputs.u_zero == inputs.u_v_min == PAPER["u_zero"]
    assert (LoopPlant().k_pc, LoopPlant().k_po, LoopPlant().dead_time) == (PAPER["k_pc"], PAPER["k_po"], PAPER["dead_time"])
    assert PAPER["dead_time"] == DEFAULT_DEAD_TIME
    assert ClosedLoopSystem.__dataclass_fields__["u_v_open_loop"].default == PAPER["u_zero"]
    for cls in (RigEmulator, RigSlot):
        assert cls.__init__.__kwdefaults__["safe_voltage"] == PAPER["u_zero"], cls


def test_the_valve_inputs_start_at_the_valve_zero() -> None:
    plant = load_table(table_path("HydraulicBrake"))
    assert plant.by_name("u_v").start == plant.by_name("u_zero").start == PAPER["u_zero"]
    controller = load_table(table_path("BrakeController"), {"u_zero": 6.5}, require_starts=False)
    assert controller.by_name("u_v_open_loop").start == 6.5  # the design's u_zero, not a number of its own


#: (module, name) -> what it is: names assigned a physical quantity that merely shares a value
#: with one of the paper's constants. A float literal equal to a constant is allowed only in the
#: value assigned to one of these names.
OTHER_QUANTITIES = {
    ("hil/hidden_plant.py", "VALVE_OMEGA_RANGE"): "the hidden valve's natural frequency range, rad/s "
                                                  "(its 70 rad/s is not k_po's 70 1/s)",
}


def _assigned(tree: ast.Module) -> dict[str, ast.expr]:
    """Module-level name -> the value assigned to it."""
    values: dict[str, ast.expr] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                if isinstance(target, ast.Name):
                    values[target.id] = node.value
    return values


def _literals(value: float) -> list[str]:
    found = []
    for folder in PACKAGE_FOLDERS:
        for path in sorted((ROOT / folder).glob("*.py")):
            module = path.relative_to(ROOT).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"))
            negated = {id(node.operand) for node in ast.walk(tree) if isinstance(node, ast.UnaryOp)}
            assigned = _assigned(tree)
            allowed = {id(node) for (where, name) in OTHER_QUANTITIES if where == module
                       for node in ast.walk(assigned[name])}
            for node in ast.walk(tree):
                if (isinstance(node, ast.Constant) and type(node.value) is float and node.value == value
                        and id(node) not in negated  # -40.0 (a temperature offset) is another number
                        and id(node) not in allowed):
                    found.append(f"{module}:{node.lineno}")
    return found


def test_the_other_quantities_are_assigned_where_listed() -> None:
    for module, name in OTHER_QUANTITIES:
        assert name in _assigned(ast.parse((ROOT / module).read_text(encoding="utf-8"))), (module, name)


@pytest.mark.parametrize("value", [7.0, 40.0, 70.0, 0.35, 0.35e6])
def test_no_module_writes_a_papers_constant_again(value: float) -> None:
    assert _literals(value) == [], f"{value!r} is written out; take it from smartbrake.fmu_src.plant_defaults"
