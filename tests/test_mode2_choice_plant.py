"""A design's mode-2 choice holds for the plant it was predicted on only.

``design --plant FIT.toml`` records the SHA-256 of FIT's parameter values in the choice; a
scenario whose ``mode2_design`` names a plant with other values is refused at validation
(one line, exit 2), a reformatted copy of the same plant is not, and a design file written
before the record still runs, with a note.
"""

from __future__ import annotations

import contextlib
import io
import json
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest
from scenario_texts import W2

from smartbrake.cli import main
from smartbrake.controller.design import Design
from smartbrake.controller.mode2_choice import Mode2Choice, plant_digest
from smartbrake.errors import InputError
from smartbrake.fmu_src.controller_defaults import applied_mode2, named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text

IDENTIFIED = Path(__file__).resolve().parents[1] / "scenarios" / "identified"
FIT = IDENTIFIED / "hidden_plant_7_fit.toml"
FMU = '[plant]\nkind = "fmu"\nparameter_set = "{fit}"\n'


def _design(tmp: Path, choice: Mode2Choice) -> Design:
    design = replace(Design.from_json(IDENTIFIED / "hidden_plant_7_design.json"), mode2=choice)
    design.to_json(tmp / "d.json")
    return design


def _choice(digest: str) -> Mode2Choice:
    return Mode2Choice("afc", {"w2_afc": 2}, {"afc": {"400 rpm": 0.1}}, {}, FIT.name, digest)


def _validate(tmp: Path, fit: Path) -> tuple[int, str]:
    scenario = tmp / f"s_{fit.stem}.toml"
    scenario.write_text(W2.format(name="s", rig=FMU.format(fit=fit), mode=2, design="d.json",
                                  mode2=f'mode2_design = "{fit.name}"', bound="10 MPa"))
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["run", str(scenario), "-o", str(tmp / "out")])
    return code, err.getvalue()


def test_the_digest_is_of_the_values_not_of_the_file() -> None:
    values = load_parameter_set(str(FIT))
    digest = plant_digest(values)
    # another order, ints written as floats, no comments or [identify] table: the same plant
    shuffled = {k: float(v) for k, v in reversed(list(values.items()))}
    assert plant_digest(shuffled) == digest
    # one value changed in its last digit: another plant
    assert plant_digest({**values, "k_pc": float(values["k_pc"]) * (1 + 1e-15)}) != digest
    assert plant_digest({k: v for k, v in values.items() if k != "w1"}) != digest


def test_the_shipped_design_records_the_fit_it_was_predicted_on() -> None:
    choice = Design.from_json(IDENTIFIED / "hidden_plant_7_design.json").mode2
    assert choice is not None and choice.plant_sha256 == plant_digest(load_parameter_set(str(FIT)))


def test_a_scenario_naming_another_plant_is_refused_in_one_line(tmp_path: Path) -> None:
    _design(tmp_path, _choice(plant_digest(load_parameter_set(str(FIT)))))
    # the same fit, reformatted (values rewritten by tomli_w, no comments): accepted
    same = tmp_path / "same.toml"
    same.write_text(parameter_set_text(tomllib.loads(FIT.read_text())))
    assert same.read_bytes() != FIT.read_bytes()
    other = tmp_path / "other.toml"
    other.write_text(parameter_set_text({**load_parameter_set(str(FIT)), "k_dc": 3.2e5}))
    code, err = _validate(tmp_path, other)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "s_other.toml" in lines[0] and "controller.mode2_design" in lines[0], lines[0]
    assert "d.json" in lines[0] and f"smartbrake design --plant {other}" in lines[0], lines[0]
    assert not (tmp_path / "out").exists()  # refused before any run
    with pytest.raises(InputError, match=r"was predicted on the plant hidden_plant_7_fit\.toml"):
        named_mode2_design(str(other), base=Design.from_json(tmp_path / "d.json"))
    # the reformatted copy: the choice applies on top of the schedule
    chosen = named_mode2_design(str(same), base=Design.from_json(tmp_path / "d.json"))
    assert chosen["w2_afc"] == 2


def test_a_design_file_without_the_record_still_applies_with_a_note(tmp_path: Path) -> None:
    design = _design(tmp_path, _choice(""))
    assert "plant_sha256" not in json.loads((tmp_path / "d.json").read_text())["mode2"]
    other = tmp_path / "other.toml"
    other.write_text(parameter_set_text({**load_parameter_set(str(FIT)), "k_dc": 3.2e5}))
    applied = applied_mode2(str(other), Design.from_json(tmp_path / "d.json"), 2, "d.json")
    assert applied.parameters["w2_afc"] == 2 and applied.mode == 2
    assert len(applied.notes) == 1 and "unchecked" in applied.notes[0]
    assert f"smartbrake design --plant {other}" in applied.notes[0]
    # with the record, on its own plant: no note
    recorded = replace(design, mode2=_choice(plant_digest(load_parameter_set(str(FIT)))))
    assert applied_mode2(str(FIT), recorded, 2, "d.json").notes == ()
