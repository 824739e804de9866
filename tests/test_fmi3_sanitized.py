"""The FMI 3.0 builds under AddressSanitizer and UndefinedBehaviorSanitizer, as the FMI 2.0
ones in test_plant_sanitized.py: test_fmi3.py again in a subprocess against the sanitizer
builds, and the seeded fuzz of tests/fmi3_fuzz.py (random call sequences and values)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from fmu_harness import REPO, TESTS, run_python, sanitizer_env, sanitizer_reports

pytestmark = [pytest.mark.sanitize,
              pytest.mark.skipif(os.environ.get("SMARTBRAKE_TEST_SANITIZED") == "1", reason="already the sanitizer run")]


def test_fmi3_tests_pass_under_the_sanitizers(fmu_build):
    sanitized = fmu_build("HydraulicBrake", sanitize=True)
    for model in ("HydraulicBrake", "BrakeController"):
        fmu_build(model, sanitize=True, fmi_version=3)
    env = sanitizer_env({
        "SMARTBRAKE_TEST_SANITIZED": "1",
        "SMARTBRAKE_FMU_SANITIZE_DIR": str(sanitized.parent),
        "SMARTBRAKE_FMU_REUSE": "1",
        "PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1",
    })
    # Ecos is a C++ engine with its own threads: it stays out of the LD_PRELOAD run
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-k", "not ecos",
                           str(TESTS / "test_fmi3.py")], capture_output=True, text=True, env=env, cwd=REPO,
                          timeout=900, check=False)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert sanitizer_reports(proc.stderr) == [], proc.stderr[-4000:]
    assert " passed" in proc.stdout


@pytest.mark.parametrize("model", ["HydraulicBrake", "BrakeController"])
def test_fmi3_fuzz_finds_nothing_under_the_sanitizers(fmu_build, model):
    fmu = fmu_build(model, sanitize=True, fmi_version=3)
    proc = run_python([str(TESTS / "fmi3_fuzz.py"), str(fmu), "--count", "150", "--seed", "7"], sanitized=True,
                      timeout=900)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert sanitizer_reports(proc.stderr) == [], proc.stderr[-4000:]
    print(f"\n{model} FMI 3 fuzz: {proc.stdout.strip()}")
    assert "refused" in proc.stdout
