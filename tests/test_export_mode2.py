"""``smartbrake export --design D.json --mode2-design FIT.toml`` writes the controller parameters a
run of the scenario with that design and mode-2 design applies, and ``--plant FIT.toml`` the plant
parameters a run of the scenario with that ``[plant] parameter_set`` applies.

The truth is the scenario runner itself: the start values it hands the master for the
controller (captured where it calls the master) are compared, name for name and value for
value, with the controller's parameter set in the written SSP, read by fmpy.ssp's reader.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from scenario_texts import W2

from smartbrake.cli import main
from smartbrake.controller.design import Design
from smartbrake.controller.mode2_choice import AS_MODE_1, Mode2Choice, plant_digest
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from smartbrake.master.export import UNCONNECTED_INPUTS, fmpy_parameter_set
from smartbrake.scenarios import runner as runner_module
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.runner import Runner

IDENTIFIED = Path(__file__).resolve().parents[1] / "scenarios" / "identified"
FIT = IDENTIFIED / "hidden_plant_7_fit.toml"
FMU = '[plant]\nkind = "fmu"\nparameter_set = "{fit}"\n'


class _Started(Exception):
    """Raised by the fake master: the run's start values are captured, nothing runs."""


def _runner_controller_values(monkeypatch: pytest.MonkeyPatch, scenario: Path, slot: str = "controller") -> dict[str, Any]:
    captured: dict[str, Any] = {}

    class Master:
        def run(self, duration: float, signals: Any, parameters: dict[str, dict[str, Any]], *args: Any,
                **kwargs: Any) -> None:
            captured.update(parameters[slot])
            raise _Started

    monkeypatch.setattr(runner_module, "closed_loop", lambda *args, **kwargs: Master())
    with pytest.raises(_Started):
        Runner().run(load_scenario(scenario))
    return captured


@pytest.mark.parametrize("choice", [Mode2Choice("afc", {"w2_afc": 2}), Mode2Choice(AS_MODE_1, {"mode": 1})],
                         ids=["afc", "as-mode-1"])
def test_export_writes_the_mode_2_design_the_runner_applies(choice: Mode2Choice, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    design = Design.from_json(IDENTIFIED / "hidden_plant_7_design.json")
    digest = plant_digest(load_parameter_set(str(FIT)))
    replace(design, mode2=replace(choice, plant=FIT.name, plant_sha256=digest)).to_json(tmp_path / "d.json")
    scenario = tmp_path / "s.toml"
    scenario.write_text(W2.format(name="s", rig=FMU.format(fit=FIT), mode=2, design="d.json",
                                  mode2=f'mode2_design = "{FIT}"', bound="10 MPa"))
    applied = _runner_controller_values(monkeypatch, scenario)
    # the run applies the fit's loop-aware schedule (not the FMU's start values) and the choice
    assert applied["sched_L[1,1]"] != pytest.approx(default_mode2_design().parameters()["sched_L"][0][0])
    assert applied["mode"] == (1 if choice.as_mode_1 else 2)
    assert choice.as_mode_1 or applied["w2_afc"] == 2

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert main(["export", "--design", str(tmp_path / "d.json"), "--mode2-design", str(FIT), "--mode", "2",
                     "--p-ref", "0.7 MPa", "--shaft-speed", "400 rpm", "-o", str(tmp_path / "export")]) == 0
    written = {p.name.removeprefix("controller."): p.value
               for p in fmpy_parameter_set(tmp_path / "export" / "smartbrake.ssp").parameters
               if p.name.startswith("controller.")}
    signals = set(UNCONNECTED_INPUTS["controller"])
    assert set(written) - signals == set(applied)
    for name, value in applied.items():
        assert float(written[name]) == float(value), name  # written with the shortest round-trip repr
    notes = [line for line in err.getvalue().splitlines() if line.startswith("note: mode 2 runs as mode 1")]
    assert len(notes) == (1 if choice.as_mode_1 else 0), err.getvalue()


def test_export_writes_the_plant_parameter_set_the_runner_applies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the fit's values under a --set, as a scenario's parameter_set under its [plant.parameters]
    scenario = tmp_path / "s.toml"
    plant = FMU.format(fit=FIT) + '[plant.parameters]\nw2_amplitude = "0.1 MPa"\n'
    scenario.write_text(W2.format(name="s", rig=plant, mode=1, design=IDENTIFIED / "hidden_plant_7_design.json",
                                  mode2="", bound="10 MPa"))
    applied = _runner_controller_values(monkeypatch, scenario, "plant")
    assert applied == {**load_parameter_set(str(FIT)), "w2_amplitude": 0.1e6}
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["export", "--plant", str(FIT), "--set", "plant.w2_amplitude=0.1 MPa", "--p-ref", "0.7 MPa",
                     "-o", str(tmp_path / "export")]) == 0
    written = {p.name.removeprefix("plant."): p.value
               for p in fmpy_parameter_set(tmp_path / "export" / "smartbrake.ssp").parameters
               if p.name.startswith("plant.")}
    assert set(written) - set(UNCONNECTED_INPUTS["plant"]) == set(applied)
    for name, value in applied.items():  # a Boolean written as xs:boolean
        assert (written[name] == str(value).lower()) if isinstance(value, bool) else float(written[name]) == float(value), name
