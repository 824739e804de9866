"""The pytest plugin: scenario files collected as tests, one item per check; the shipped scenarios pass."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import smartbrake.scenarios
from test_scenario_runner import fmu_dir, fmus, scenario_text  # noqa: F401  (fixtures)

SCENARIO_DIR = Path(smartbrake.scenarios.__file__).parent


def run_pytest(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", "-rA", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_scenario_files_are_collected_one_item_per_check(tmp_path: Path, fmu_dir: Path) -> None:
    (tmp_path / "passing.toml").write_text(scenario_text("passing", limit=0.8))
    (tmp_path / "failing.toml").write_text(scenario_text("failing", limit=0.5))
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "not-a-scenario"\n')
    (tmp_path / "other.toml").write_text('[tool]\nchecks = 1\n')
    proc = run_pytest([".", "--smartbrake-fmu-dir", str(fmu_dir)], tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert re.search(r"\b1 failed, 3 passed\b", proc.stdout), proc.stdout
    assert "PASSED passing.toml::final pressure" in proc.stdout
    assert "PASSED failing.toml::final pressure" in proc.stdout
    assert "FAILED failing.toml::stays below 0.5 MPa" in proc.stdout
    # the failure names the metric, its value and the bound
    assert re.search(r"check failed: stays below 0\.5 MPa: max_value of plant\.p_c over \[0, 1\] s = 700 kPa, "
                     r"must be <= 500 kPa", proc.stdout), proc.stdout
    assert "pyproject" not in proc.stdout and "other.toml" not in proc.stdout


def test_an_fmu_dir_that_is_no_folder_is_a_usage_error(tmp_path: Path) -> None:
    (tmp_path / "step.toml").write_text(scenario_text("step"))
    proc = run_pytest([".", "--smartbrake-fmu-dir", str(tmp_path / "nonexistent")], tmp_path)
    assert proc.returncode == 4  # pytest's usage error: nothing ran
    assert f"error: argument --smartbrake-fmu-dir: {tmp_path / 'nonexistent'}: no such folder" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_bad_scenario_file_is_one_failing_item_listing_its_problems(tmp_path: Path, fmu_dir: Path) -> None:
    text = scenario_text("bad").replace("mode = 0", "mode = 5").replace('duration = "1 s"', 'duration = "1 V"')
    (tmp_path / "bad.toml").write_text(text)
    proc = run_pytest([".", "--smartbrake-fmu-dir", str(fmu_dir)], tmp_path)
    assert proc.returncode == 1
    assert re.search(r"\b1 failed\b", proc.stdout)
    assert f"{tmp_path / 'bad.toml'}:2: duration: " in proc.stdout
    assert f"{tmp_path / 'bad.toml'}:{text.splitlines().index('mode = 5') + 1}: controller.mode: " in proc.stdout


def test_the_shipped_scenarios_pass(fmu_dir: Path, tmp_path: Path) -> None:
    """Every shipped scenario, HIL ones included (the emulator over CAN), through the plugin.

    The HIL ones run in lock-step here: their real-time pacing would make the suite depend
    on this VM's stalls (tens of ms a few times a second); the demo runs them in real time."""
    proc = run_pytest([str(SCENARIO_DIR), "--smartbrake-fmu-dir", str(fmu_dir), "--smartbrake-report",
                       str(tmp_path / "report"), "--smartbrake-lockstep"], tmp_path)
    assert proc.returncode == 0, proc.stdout[-5000:] + proc.stderr[-2000:]
    shipped = sorted(SCENARIO_DIR.glob("*.toml"))
    for path in shipped:
        assert f"{path.name}::" in proc.stdout, f"{path.name} was not collected"
    assert "hil_fault_silent_safe_stop.toml::safe stop" in proc.stdout
    assert (tmp_path / "report" / "index.html").is_file()
