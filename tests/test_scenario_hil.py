"""Scenarios against the rig emulator over CAN: ``--target rig`` and a rig fault that ends in the safe state."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import smartbrake.scenarios
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.runner import Runner
from test_scenario_runner import load, scenario_text

SCENARIO_DIR = Path(smartbrake.scenarios.__file__).parent


@pytest.fixture(scope="module")
def fmus(fmu_build) -> dict[str, Path]:
    return {"HydraulicBrake": fmu_build("HydraulicBrake"), "BrakeController": fmu_build("BrakeController")}


def test_target_rig_runs_a_simulation_scenario_on_the_emulator_with_a_can_log(fmus, tmp_path: Path) -> None:
    from smartbrake.scenarios.report import write_scenario_report

    scenario = load(scenario_text("rig step", limit=0.8).replace('kind = "fmu"', 'kind = "fmu"\nparameters = { k_dc = "0.3 MPa/V" }'))
    sim = Runner(fmus=fmus).run(scenario)
    outcome = Runner(fmus=fmus, target="rig").run(scenario, can_log=tmp_path / "can.blf")
    assert outcome.target == "rig" and outcome.error == "", outcome.error
    # the emulator runs the scenario's plant: 0.3 MPa/V * 2 V, as in simulation
    final = outcome.checks[0].value
    assert final == pytest.approx(0.3e6 * 2.0, rel=2e-3)
    assert final == pytest.approx(sim.checks[0].value, rel=2e-3)
    assert outcome.verdict == "fail"  # the bound is for k_dc = 0.35 MPa/V
    assert outcome.rig_health["crc_errors"] == 0 and outcome.rig_health["commands_sent"] >= 1000
    rig = outcome.rig_health["rig"]  # rig health in the summary
    assert rig["states_seen"] == ["RUNNING"] and rig["fault_bits_seen"] == [] and rig["watchdog_trips"] == []
    assert rig["worst_data_age"] == pytest.approx(1e-3)  # lock-step: every answer is one period old
    assert "plant.feedback_age" in outcome.result.columns and "plant.rig_state" in outcome.result.columns
    import can

    assert (tmp_path / "can.blf").read_bytes()[:4] == b"LOGG"
    with can.BLFReader(str(tmp_path / "can.blf")) as log:
        frames = list(log)
    # every period a command goes out and a feedback comes back: 1000 periods
    assert len(frames) >= 2000
    write_scenario_report(outcome, tmp_path, plots=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["target"] == "rig" and "can.blf" in (tmp_path / "report.html").read_text()


def test_a_silent_rig_ends_in_the_safe_state(fmus) -> None:
    scenario = load_scenario(SCENARIO_DIR / "hil_fault_silent_safe_stop.toml")
    outcome = Runner(fmus=fmus, lockstep=True).run(scenario)  # deterministic: no VM stall trips the feedback age
    assert outcome.error == ""
    assert outcome.verdict == "pass", [(c.name, c.value, c.message) for c in outcome.checks]
    stop = outcome.checks[-1]
    assert stop.name == "safe stop"
    fault_at, limit = 1.0, 0.020
    # noticed within max_feedback_age (+ a period); in lock-step at the first unanswered command
    assert fault_at <= stop.value <= fault_at + limit + 0.01
    assert outcome.rig_final_state == "SAFE"
    assert outcome.result.data["time"][-1] == pytest.approx(stop.value)


def test_without_the_fault_the_safe_stop_check_fails(fmus) -> None:
    text = (SCENARIO_DIR / "hil_fault_silent_safe_stop.toml").read_text()
    text = text[: text.index("[[events]]")] + text[text.index("[[checks]]"):]
    scenario = load(text.replace('duration = "2 s"', 'duration = "1.2 s"'))
    outcome = Runner(fmus=fmus, lockstep=True).run(scenario)
    assert outcome.verdict == "fail"
    assert [c.name for c in outcome.failed] == ["safe stop"]
    assert "unnoticed" in outcome.failed[0].message
    assert outcome.rig_final_state == "SAFE"  # the master's stop at the end commands it too
