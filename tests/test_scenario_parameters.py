"""Scenario parameters come from the FMUs themselves: names, types, units and ranges."""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import read_model_description

from smartbrake.scenarios.load import validate_text
from smartbrake.scenarios.parameters import CONTROLLER_PARAMETERS, PLANT_PARAMETERS
from test_scenario_runner import scenario_text


@pytest.mark.parametrize(("model", "table", "excluded"), [
    ("HydraulicBrake", PLANT_PARAMETERS, set()),
    ("BrakeController", CONTROLLER_PARAMETERS, {"mode", "Ts"}),
])
def test_every_parameter_of_the_built_fmu_and_no_other(fmu_build, model: str, table, excluded: set[str]) -> None:
    md = read_model_description(str(fmu_build(model)))
    parameters = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    assert set(table) == set(parameters) - excluded
    for name, parameter in table.items():
        variable = parameters[name]
        assert parameter.type == variable.type, name
        if variable.type == "Real":
            assert parameter.dimension.si_unit.replace("*", ".") in (variable.unit or "1", "dimensionless"), name
            if variable.min is not None:
                assert parameter.min == pytest.approx(float(variable.min)), name


def problems(text: str) -> list[str]:
    return [f"{p.key}: {p.message}" for p in validate_text(text, "t.toml", Path("."))[1]]


def test_a_value_outside_the_fmus_range_is_reported_at_its_key() -> None:
    text = scenario_text().replace('kind = "fmu"', 'kind = "fmu"\nparameters = { k_pc = "-1 1/s" }')
    [problem] = problems(text)
    assert problem.startswith("plant.parameters.k_pc: ") and "0.001" in problem


def test_array_elements_integers_and_booleans_by_their_fmi_names() -> None:
    text = scenario_text().replace("mode = 0", 'mode = 0\nparameters = { "K[1]" = "2 V/MPa", delay_estimator_input = true }')
    text = text.replace('kind = "fmu"', 'kind = "fmu"\nparameters = { valve_order = 2, supply_limit = true }')
    scenario, found = validate_text(text, "t.toml", Path("."))
    assert found == []
    assert scenario.controller.parameters.values() == {"K[1]": pytest.approx(2.0), "delay_estimator_input": True}
    assert scenario.plant.parameters.values() == {"valve_order": 2, "supply_limit": True}
    [problem] = problems(text.replace("valve_order = 2", "valve_order = 3"))
    assert problem.startswith("plant.parameters.valve_order: ")
    [problem] = problems(text.replace('"K[1]" = "2 V/MPa"', '"K[1]" = "2 MPa"'))
    assert problem.startswith('controller.parameters."K[1]": ') and "V/MPa" in problem  # a TOML quoted key
