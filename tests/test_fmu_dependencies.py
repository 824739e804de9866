"""The declared InitialUnknowns dependencies are exact (issue 11, defect 5), checked by
sensitivity: perturb one known (an input or a variable with initial="exact") before
fmi2ExitInitializationMode and see which initial unknowns change.

At every operating point, what changes must be declared; over the points together, every
declared dependency must show (the points are chosen so that each path is active once:
the supply limit, the valve's clamps, the open loop)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy.fmi1 import FMICallException
from fmu_harness import Instance, description

#: Operating points, as start values set before initialization.
POINTS = {
    "HydraulicBrake": [
        {"u_v": 8.5, "shaft_speed": 3.0, "w2_phase": 0.3, "w2_modulation": 0.2, "w2_pad_angle": 0.1,
         "p_c_start": 1e5, "p_o_start": 2e5, "w1": 0.05},
        {"u_v": 9.5, "shaft_speed": 3.0, "w2_phase": 0.3, "supply_limit": True, "p_supply": 5e5, "w1": 2.0,
         "valve_order": 2},
        # no dead time: u_v set before initialization acts at the start (valve orders 1 and 2)
        {"u_v": 8.5, "dead_time": 0.0, "valve_order": 1},
        {"u_v": 8.5, "dead_time": 0.0, "valve_order": 2},
        {"u_v": 8.5, "dead_time": 0.0, "valve_order": 2, "supply_limit": True, "p_supply": 4e5},
        # the pressure bounds active at the start
        {"p_c_min": 9.5e6, "p_c_start": 9.5e6, "p_o_start": 0.0},
        {"p_tank": 9.5e6, "p_o_start": 9.5e6, "p_c_start": 0.0},
    ],
    "BrakeController": [
        {},
        {"mode": 0, "u_v_open_loop": 5.0},
        {"u_v_min": 7.5},
        {"u_v_min": 5.0, "u_v_max": 6.5},
    ],
}


def _perturbed(var, value):
    if var.type == "Boolean":
        return not value
    if var.type == "Integer":
        lo = int(var.min) if var.min is not None else value - 1
        hi = int(var.max) if var.max is not None else value + 1
        return value + 1 if value + 1 <= hi else (value - 1 if value - 1 >= lo else None)
    new = value * 1.1 + 0.1
    if var.max is not None and new > float(var.max):
        new = value * 0.9 - 0.1
    if var.min is not None and new < float(var.min):
        return None
    return new


def _initial_values(inst: Instance, point: dict, unknowns: list[str], change: tuple[str, object] | None):
    inst.fmu.reset()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(**point)
    if change is not None:
        inst.set(**{change[0]: change[1]})
    inst.fmu.enterInitializationMode()
    try:
        inst.fmu.exitInitializationMode()
    except FMICallException:  # an invalid combination (e.g. a clamp below the other): not observable here
        return None
    return inst.get(*unknowns)


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("model", sorted(POINTS))
def test_initial_unknown_dependencies_are_exact(fmu_build, model):
    fmu = fmu_build(model)
    md = description(fmu)
    declared = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns
                if u.dependencies is not None}
    assert declared.keys() == {u.variable.name for u in md.initialUnknowns}, "an initial unknown without dependencies"
    unknowns = sorted(declared)
    knowns = [v for v in md.modelVariables if v.causality == "input" or v.initial == "exact"]
    observed: dict[str, set[str]] = {u: set() for u in unknowns}
    # Model Exchange where there is one: a Co-Simulation instance need not compute the derivatives
    with Instance(fmu, "ME" if md.modelExchange else "CS") as inst:
        for point in POINTS[model]:
            base = _initial_values(inst, point, unknowns, None)
            assert base is not None, f"{model} does not initialize at {point}"
            for var in knowns:
                value = point.get(var.name, var.start if var.type != "Boolean" else var.start in (True, "true"))
                if var.type == "Real":
                    value = float(value)
                elif var.type == "Integer":
                    value = int(value)
                new = _perturbed(var, value)
                if new is None:
                    continue
                got = _initial_values(inst, point, unknowns, (var.name, new))
                if got is None:
                    continue
                for name, a, b in zip(unknowns, base, got):
                    if not _same(a, b):
                        assert var.name in declared[name], (
                            f"{model}: the initial {name} changes with {var.name} at {point}, "
                            f"but its dependencies are {sorted(declared[name])}")
                        observed[name].add(var.name)
    for name in unknowns:
        assert declared[name] <= observed[name], (
            f"{model}: {name} declares {sorted(declared[name] - observed[name])}, which never changed it")


@pytest.mark.parametrize("model", sorted(POINTS))
def test_dependencies_attributes_are_present_on_every_unknown(fmu_build, model):
    """The form both readers take as intended: a dependencies attribute on every Unknown of
    Outputs, Derivatives and InitialUnknowns (missing would mean "depends on every known")."""
    with zipfile.ZipFile(fmu_build(model)) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    unknowns = root.findall("./ModelStructure/*/Unknown")
    assert unknowns
    for u in unknowns:
        assert "dependencies" in u.attrib, ET.tostring(u)
        deps = [int(i) for i in u.attrib["dependencies"].split()]
        assert deps == sorted(set(deps)), ET.tostring(u)  # ordered by index, no repeats


def test_controller_outputs_have_no_direct_feedthrough(fmu_build):
    """BrakeController's outputs change only in fmi2DoStep: setting an input does not move them."""
    with Instance(fmu_build("BrakeController"), "CS") as inst:
        inst.initialize()
        inst.fmu.doStep(0.0, 1e-3)
        outputs = [v.name for v in description(inst.path).modelVariables if v.causality == "output"]
        before = inst.get(*outputs)
        inst.set(p_ref=2e6, p_c=1e6, p_o=1.5e6, shaft_speed=30.0)
        assert inst.get(*outputs) == before

