"""A scenario selects a named mode-2 design; an unknown name is a one-line problem."""

from __future__ import annotations

from pathlib import Path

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
