"""The shared FMI layer: an illegal call sequence puts the instance into the Error state
(FMI 2.0, section 2.1.5 and the state machines of 3.2.3 and 4.2.4), and FMI2_FUNCTION_PREFIX
links two FMUs statically into one program."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import c_harness
import numpy as np
import pytest
from fmu_harness import ERROR, OK, Instance, status_of

MODELS = ["HydraulicBrake", "BrakeController"]


@pytest.mark.parametrize("model", MODELS)
def test_a_call_after_an_illegal_one_is_refused(fmu_build, model):
    with Instance(fmu_build(model), "CS") as inst:
        inst.initialize()
        assert status_of(inst.fmu.doStep, 0.0, 1e-3) == OK
        inst.log.clear()
        # fmi2EnterInitializationMode is illegal in StepComplete ...
        assert status_of(inst.fmu.enterInitializationMode) == ERROR
        assert "illegal call sequence" in " ".join(inst.log.errors())
        inst.log.clear()
        # ... and puts the instance into Error: a step that was legal before is refused now
        assert status_of(inst.fmu.doStep, 1e-3, 1e-3) == ERROR
        assert "not allowed in state Error" in " ".join(inst.log.errors())
        # the getters stay available in Error (for diagnostics), fmi2Reset recovers
        assert status_of(inst.fmu.getReal, [0]) == OK
        inst.fmu.reset()
        inst.initialize()
        assert status_of(inst.fmu.doStep, 0.0, 1e-3) == OK


def test_an_illegal_model_exchange_call_is_escalated_too(fmu_build):
    with Instance(fmu_build("HydraulicBrake"), "ME") as inst:
        inst.initialize()  # ends in continuous-time mode
        assert status_of(inst.fmu.newDiscreteStates) == ERROR  # only in event mode
        inst.log.clear()
        assert status_of(inst.fmu.setTime, 1e-3) == ERROR
        assert "not allowed in state Error" in " ".join(inst.log.errors())


def _static_objects(tmp: Path) -> list[Path]:
    """Both models compiled with FMI2_FUNCTION_PREFIX=<Name>_ into object files."""
    return [o for model in MODELS for o in c_harness.static_objects(model, tmp, (f"-DFMI2_FUNCTION_PREFIX={model}_",))]


def test_two_fmus_link_statically_into_one_program(fmu_build, tmp_path):
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    plant, ctrl = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    config = c_harness.write_config(plant, ctrl, tmp_path / "config")
    exe = c_harness.compile_harness("cc", config, tmp_path / "fmu_loop_static", ["-DFMU_LOOP_STATIC"],
                                    objects=_static_objects(tmp_path))
    symbols = subprocess.run(["nm", "--defined-only", str(exe)], capture_output=True, text=True, check=True).stdout
    names = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    assert {"HydraulicBrake_fmi2DoStep", "BrakeController_fmi2DoStep",
            "HydraulicBrake_model_do_step", "BrakeController_model_do_step"} <= names
    assert "fmi2DoStep" not in names and "model_do_step" not in names
    static = c_harness.run([str(exe), "loop", "-", "-"])
    # the same loop through the shared libraries, loaded with dlopen
    dyn_exe = c_harness.compile_harness("cc", config, tmp_path / "fmu_loop")
    libs = [c_harness.binary(f, "linux64") for f in (plant, ctrl)]
    dynamic = c_harness.run([str(dyn_exe), "loop", *map(str, libs)])
    np.testing.assert_array_equal(static, dynamic)
    assert np.max(dynamic[:, 1]) > 1e6 and np.ptp(dynamic[:, 3]) > 0.1  # the loop acts on the 2 MPa step
