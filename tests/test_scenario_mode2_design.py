"""A scenario selects a named mode-2 design, made for the scenario's design; an unknown name is a one-line problem."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from smartbrake.controller.cancellation import design_mode2
from smartbrake.controller.design import Design, load_default_design
from smartbrake.fmu_src.controller_defaults import (MODE2_PARAMETER_PREFIXES, applied_mode2, design_parameters,
                                                    rig_fit_loop_plant)
from smartbrake.scenarios.load import validate

ROOT = Path(__file__).resolve().parents[1]


def test_an_unknown_mode2_design_is_one_problem_naming_the_key(tmp_path: Path) -> None:
    text = (ROOT / "scenarios" / "mode2_rig_fit.toml").read_text().replace(
        'mode2_design = "rig-fit"', 'mode2_design = "rig-fat"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    problems = validate(bad)
    assert len(problems) == 1
    line = text.splitlines().index('mode2_design = "rig-fat"') + 1
    assert str(problems[0]).startswith(f"{bad}:{line}: controller.mode2_design:")


def test_the_shipped_rig_fit_scenario_names_its_design() -> None:
    assert validate(ROOT / "scenarios" / "mode2_rig_fit.toml") == []


def test_a_named_mode2_design_is_made_for_the_design_the_scenario_runs() -> None:
    # the schedule is loop-aware, so it depends on the LQR and estimator it is scheduled for: with a
    # design other than the shipped one, "rig-fit" is design_mode2 of that design for the rig-fit
    # plant (not the shipped design's schedule), and "paper" is that design's own schedule, as without
    # a mode2_design; what a run (the runner) and an export set is applied_mode2's
    design = replace(Design.from_json(ROOT / "scenarios" / "identified" / "hidden_plant_7_design.json"), mode2=None)
    assert design.to_dict() != load_default_design().to_dict()

    m2 = design_mode2(design, loop_plant=rig_fit_loop_plant())
    rig_fit = {k: v for k, v in design_parameters(design, m2).items() if k.startswith(MODE2_PARAMETER_PREFIXES)}
    assert applied_mode2("rig-fit", design, 2, "d.json").parameters == rig_fit
    paper = applied_mode2("paper", design, 2, "d.json").parameters
    assert paper == {k: v for k, v in design_parameters(design).items() if k.startswith(MODE2_PARAMETER_PREFIXES)}
