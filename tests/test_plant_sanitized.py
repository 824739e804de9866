"""Every FMU under AddressSanitizer and UndefinedBehaviorSanitizer.

* The step-response, state and bad-call tests run again, in a subprocess, against the
  sanitizer build (LD_PRELOAD of libasan; leaks off, since Python itself leaks).
* A hypothesis fuzz drives random FMI call sequences through the sanitizer build in a
  persistent worker subprocess (tests/fmu_fuzz.py, shared with benchmarks/fuzz_fmu.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fmu_fuzz
from fmu_harness import REPO, TESTS, sanitizer_env, sanitizer_reports

pytestmark = pytest.mark.sanitize

RERUN = {
    "HydraulicBrake": (["test_plant_response.py", "test_plant_state.py", "test_plant_errors.py",
                        "test_plant_history.py", "test_plant_w2.py", "test_plant_exact.py"], "not libcosim"),
    "BrakeController": (["test_controller_fmu.py", "test_controller_state.py", "test_mode2.py",
                         "test_mode2_identification.py", "test_mode2_afc.py"],
                        "equal_the_python_reference or start_values or ticks or step or state or explicit or open_loop "
                        "or identified_loop or afc"),
    "Drivetrain": (["test_drivetrain_fmu.py", "test_drivetrain_physics.py", "test_drivetrain_exact.py"], "not validator"),
    "BrakeSupervisor": (["test_brake_supervisor.py"], "not validator"),
}


@pytest.mark.skipif(os.environ.get("SMARTBRAKE_TEST_SANITIZED") == "1", reason="already the sanitizer run")
@pytest.mark.parametrize("identifier", sorted(RERUN))
def test_fmu_tests_pass_under_the_sanitizers(identifier, fmu_build):
    files, selection = RERUN[identifier]
    sanitized = fmu_build(identifier, sanitize=True)
    env = sanitizer_env({
        "SMARTBRAKE_TEST_SANITIZED": "1",
        "SMARTBRAKE_FMU_SANITIZE_DIR": str(sanitized.parent),
        "SMARTBRAKE_FMU_DIR": str(fmu_build(identifier, sanitize=False).parent),
        "SMARTBRAKE_FMU_REUSE": "1",
        "PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1",  # only what the FMU tests need under ASan
    })
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                           "-k", selection, *(str(TESTS / f) for f in files)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert sanitizer_reports(proc.stderr) == [], proc.stderr[-4000:]
    assert " passed" in proc.stdout and "failed" not in proc.stdout.splitlines()[-1]


class Worker:
    """A fuzz worker subprocess on the sanitizer build; restarted after a crash."""

    def __init__(self, fmu):
        self.fmu = fmu
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen([sys.executable, str(TESTS / "fmu_fuzz.py"), "worker", str(self.fmu)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=sanitizer_env(), cwd=REPO)
        assert self.proc.stdout.readline().strip() == "ready", self.proc.stderr.read()

    def run(self, ops) -> str | None:
        """None if the sequence ran cleanly, else the crash report."""
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        try:
            self.proc.stdin.write(json.dumps(ops) + "\n")
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except BrokenPipeError:
            line = ""
        if line.strip() == "ok":
            return None
        self.proc.wait(timeout=300)  # bounds a hang only (a sanitizer report is written on exit)
        err = self.proc.stderr.read()
        rc, self.proc = self.proc.returncode, None
        return f"exit code {rc}\n{err[-4000:]}"

    def stop(self) -> str:
        if self.proc is None:
            return ""
        self.proc.stdin.close()
        self.proc.wait(timeout=300)
        err = self.proc.stderr.read()
        rc = self.proc.returncode
        self.proc = None
        assert rc == 0, err[-4000:]
        return err


@pytest.fixture(scope="module", params=["HydraulicBrake", "BrakeController", "Drivetrain", "BrakeSupervisor"])
def fuzz_target(request, fmu_build):
    """A fuzz worker on one FMU's sanitizer build, and the FMU's shape."""
    fmu = fmu_build(request.param, sanitize=True)
    w = Worker(fmu)
    yield w, fmu_fuzz.Shape(fmu)
    err = w.stop()
    assert sanitizer_reports(err) == [], err[-4000:]


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(data=st.data())
def test_fuzz_random_call_sequences_under_the_sanitizers(fuzz_target, data):
    worker, shape = fuzz_target
    ops = fmu_fuzz.draw_sequence(shape, fmu_fuzz.HypothesisChooser(data), max_len=25)
    problem = worker.run(ops)
    assert problem is None, problem


def test_fuzz_driver_catches_a_crash(plant_fmu_sanitized, tmp_path):
    """The worker protocol notices a dying process (the fuzz test could not fail otherwise)."""
    w = Worker(plant_fmu_sanitized)
    w.start()
    w.proc.stdin.write("not json\n")
    w.proc.stdin.flush()
    assert w.proc.stdout.readline() == ""
    w.proc.wait(timeout=300)
    assert w.proc.returncode != 0
    w.proc = None
