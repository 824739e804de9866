"""The shipped scenarios and the README example validate clean and mean what they say."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import smartbrake.scenarios
from smartbrake.scenarios.load import load_scenario, validate
from smartbrake.scenarios.schema import Scenario

SCENARIO_DIR = Path(smartbrake.scenarios.__file__).parent
SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))


def test_there_are_shipped_scenarios() -> None:
    names = {path.name for path in SHIPPED}
    assert {"example.toml", "open_loop_step_8v.toml", "tracking_staircase_400rpm.toml", "emergency_stop.toml"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=[path.name for path in SHIPPED])
def test_shipped_scenario_validates_clean(path: Path) -> None:
    assert [str(problem) for problem in validate(path)] == []
    scenario = load_scenario(path)
    assert isinstance(scenario, Scenario)
    assert scenario.checks, "a shipped scenario should check something"


def test_the_example_holds_what_its_comments_say() -> None:
    scenario = load_scenario(SCENARIO_DIR / "example.toml")
    assert scenario.controller.mode == 2
    assert scenario.communication_step == pytest.approx(1e-3)
    staircase = scenario.inputs.p_ref.evaluate(np.array([0.0, 0.5, 1.5, 2.5, 3.5, 4.5]))
    assert staircase == pytest.approx([0, 0.2e6, 0.4e6, 0.6e6, 0.8e6, 0.8e6])
    assert scenario.inputs.shaft_speed.value == pytest.approx(400 * 2 * math.pi / 60)
    assert scenario.controller.design.design_speed == pytest.approx(400 * 2 * math.pi / 60)
    assert scenario.plant.parameters.values()["w2_amplitude"] == pytest.approx(0.15e6)
    assert scenario.sweep is not None and len(scenario.sweep.axes()) == 2


@pytest.mark.parametrize("volts", [8, 9, 10])
def test_open_loop_steps_go_from_u_zero_to_the_step_voltage(volts: int) -> None:
    scenario = load_scenario(SCENARIO_DIR / f"open_loop_step_{volts}v.toml")
    assert scenario.controller.mode == 0
    assert scenario.inputs.u_v.evaluate(np.array([0.0, 0.5])) == pytest.approx([7.0, volts])


@pytest.mark.parametrize("rpm", [0, 200, 400])
def test_tracking_staircases_run_at_their_speed(rpm: int) -> None:
    scenario = load_scenario(SCENARIO_DIR / f"tracking_staircase_{rpm}rpm.toml")
    assert scenario.inputs.shaft_speed.value == pytest.approx(rpm * 2 * math.pi / 60)
    assert scenario.controller.mode == 1


@pytest.mark.parametrize("path", SHIPPED, ids=[path.name for path in SHIPPED])
def test_scenarios_pickle_for_dask_workers(path: Path) -> None:
    import pickle

    scenario = load_scenario(path)
    assert pickle.loads(pickle.dumps(scenario)) == scenario
