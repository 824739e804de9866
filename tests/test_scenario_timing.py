"""How a HIL run was paced is recorded: the shipped HIL scenarios run in lock-step unless asked
for real time, and summary.json, report.html and JUnit say which, with the measured lateness.

The truth for the real-time figures is the rig session's own health record (the pacer's
statistics), read back from the same outcome; the JUnit timestamp is bracketed by the wall
clock read before and after the run.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path

import pytest

from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.report import write_junit, write_scenario_report
from smartbrake.scenarios.runner import Runner

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
HIL_STEP = SCENARIOS / "hil_open_loop_step_9v.toml"


@pytest.fixture(scope="module")
def fmus(fmu_build) -> dict[str, Path]:
    return {"HydraulicBrake": fmu_build("HydraulicBrake"), "BrakeController": fmu_build("BrakeController")}


def test_every_shipped_emulator_scenario_asks_for_lock_step() -> None:
    rigs = [path for path in sorted(SCENARIOS.glob("*.toml"))
            if tomllib.loads(path.read_text()).get("plant", {}).get("kind") == "rig"]
    assert len(rigs) >= 4
    for path in rigs:
        plant = tomllib.loads(path.read_text())["plant"]
        if plant.get("emulator"):
            assert plant.get("real_time", True) is False, path.name


def test_a_shipped_hil_scenario_runs_in_lock_step_by_default_and_says_so(fmus, tmp_path: Path) -> None:
    before = time.time()
    outcome = Runner(fmus=fmus).run(load_scenario(HIL_STEP), HIL_STEP)
    after = time.time()
    assert outcome.verdict == "pass", outcome.error
    assert outcome.timing == "lock-step"
    assert outcome.rig_health is not None and outcome.rig_health["wakeups"] == 0  # nothing was paced

    report = write_scenario_report(outcome, tmp_path / "run", plots=False)
    summary = json.loads((report.folder / "summary.json").read_text())
    assert summary["timing"] == {"mode": "lock-step"}
    assert "Timing: <b>lock-step</b>" in report.html.read_text()

    root = ET.parse(write_junit([outcome], tmp_path / "junit.xml")).getroot()
    suite = root.find("testsuite")
    assert suite is not None
    started = datetime.fromisoformat(suite.get("timestamp", "")).timestamp()
    assert math.floor(before) <= started <= after
    assert float(suite.get("time", "0")) >= outcome.elapsed - 1e-3 > 0
    properties = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert properties == {"target": "rig", "timing.mode": "lock-step"}
    cases = suite.findall("testcase")
    assert len(cases) == len(outcome.checks)
    assert all(float(case.get("time", "0")) > 0 for case in cases)


def test_asked_for_real_time_the_run_records_the_pacers_lateness(fmus, tmp_path: Path) -> None:
    outcome = Runner(fmus=fmus, real_time=True).run(load_scenario(HIL_STEP), HIL_STEP)
    assert outcome.timing == "real-time"
    health = outcome.rig_health
    # Paced (lock-step wakes 0 times), one wake-up per step at most: the 2 s at 1 ms hold 2001
    # steps. A VM stall skips periods on the clock (missed_periods, on top of the steps: the run
    # then takes longer than 2 s) or aborts the run; how many is the machine's business.
    assert health is not None and 0 < health["wakeups"] <= 2001
    assert health["missed_periods"] >= 0
    timing = outcome.timing_summary()
    assert timing["lateness_p99_s"] == health["lateness_p99"]
    assert timing["lateness_max_s"] == health["lateness_max"] >= timing["lateness_p99_s"] >= 0
    assert timing["deadlines_missed"] == (health["overruns"] > 0 or health["missed_periods"] > 0)
    assert ("the machine missed deadlines" in outcome.timing_text()) == timing["deadlines_missed"]

    summary = json.loads((write_scenario_report(outcome, tmp_path / "rt", plots=False).folder
                          / "summary.json").read_text())
    assert summary["timing"]["mode"] == "real-time"
    assert summary["timing"]["overruns"] == health["overruns"]
    suite = ET.parse(write_junit([outcome], tmp_path / "junit.xml")).getroot().find("testsuite")
    assert suite is not None
    properties = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert properties["timing.mode"] == "real-time"
    assert float(properties["timing.lateness_max_s"] or "nan") == health["lateness_max"]


def test_lockstep_overrides_real_time(fmus) -> None:
    outcome = Runner(fmus=fmus, real_time=True, lockstep=True).run(load_scenario(HIL_STEP), HIL_STEP)
    assert outcome.timing == "lock-step"


def test_a_simulation_run_is_not_paced(fmus) -> None:
    path = SCENARIOS / "open_loop_step_9v.toml"
    outcome = Runner(fmus=fmus).run(load_scenario(path), path)
    assert outcome.timing == "simulation" and outcome.timing_summary() == {"mode": "simulation"}
