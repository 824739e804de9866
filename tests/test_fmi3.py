"""The FMI 3.0 builds (build/fmu3): the same model code and variable tables as FMI 2.0
behind the FMI 3.0 layer. Checked with fmpy validate, fmpy's simulate (ME and CS) and its
FMI 3 wrappers, and Ecos (ecospy) as a second engine; the FMI 3 closed loop equals the FMI 2
loop, state and serialization round-trip, directional and adjoint derivatives agree with
finite differences and with each other, and the error paths refuse and escalate."""

from __future__ import annotations

import math
import os
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from ctypes import c_double

import c_harness
import numpy as np
import pytest
from fmi3_harness import Instance3
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, fmi3LogMessageCallback
from fmpy.validation import validate_fmu
from fmu_harness import DISCARD, ERROR, OK, Instance, status_of, unpack
from smartbrake.fmu_src.build import models as build_models

MODELS = ["HydraulicBrake", "BrakeController"]


@pytest.fixture(scope="module")
def fmu3(fmu_build):
    """model -> the FMI 3.0 build."""
    return lambda model: fmu_build(model, fmi_version=3)


@pytest.fixture(scope="module")
def fmu2(fmu_build):
    """model -> the FMI 2.0 build, the reference of the FMI 3.0 one."""
    return lambda model: fmu_build(model)


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_reports_nothing(fmu3, model):
    assert validate_fmu(str(fmu3(model))) == []


@pytest.mark.parametrize("model", MODELS)
def test_the_description_is_fmi3_and_the_model_code_is_the_fmi2_one(fmu3, fmu2, model):
    with zipfile.ZipFile(fmu3(model)) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = set(z.namelist())
    assert root.get("fmiVersion") == "3.0"
    (time,) = [v for v in root.find("ModelVariables") if v.get("causality") == "independent"]
    assert time.get("name") == "time" and time.tag == "Float64"
    assert {v.tag for v in root.find("ModelVariables")} <= {"Float64", "Int32", "Boolean"}
    assert f"binaries/x86_64-linux/{model}.so" in names
    assert "sources/buildDescription.xml" in names and "sources/fmu_model.h" in names
    # one model code: the same model.c in the FMI 2.0 and the FMI 3.0 FMU
    with zipfile.ZipFile(fmu3(model)) as z3, zipfile.ZipFile(fmu2(model)) as z2:
        for shared in ("model.c", "model.h", "model_vars.h", "fmu_model.h", "buildDescription.xml"):
            assert z3.read(f"sources/{shared}") == z2.read(f"sources/{shared}"), shared


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_fmpy_simulates_the_plant_like_fmi2(fmu3, fmu2, kind):
    kwargs = {"fmi_type": kind, "stop_time": 0.5, "output_interval": 1e-3,
              "start_values": {"u_v": 9.0, "shaft_speed": 20.0}, "output": ["p_c", "p_o", "w2"]}
    r3 = simulate_fmu(str(fmu3("HydraulicBrake")), **kwargs)
    r2 = simulate_fmu(str(fmu2("HydraulicBrake")), **kwargs)
    for name in ("time", "p_c", "p_o", "w2"):
        np.testing.assert_array_equal(r3[name], r2[name])
    assert r3["p_c"][-1] > 5e5


def test_fmpy_simulates_the_controller(fmu3):
    r = simulate_fmu(str(fmu3("BrakeController")), stop_time=0.1, output_interval=1e-3, start_values={"p_ref": 1e6},
                     output=["u_v"])
    assert r["u_v"][-1] == 10.0  # the reference with no pressure measured: the valve opens fully


@pytest.mark.parametrize("run", ["plant", "loop"])
def test_the_fmi3_closed_loop_equals_the_fmi2_loop(fmu3, fmu2, run):
    loop3 = c_harness.fmpy_loop(fmu3("HydraulicBrake"), fmu3("BrakeController"), run == "loop", instance=Instance3)
    loop2 = c_harness.fmpy_loop(fmu2("HydraulicBrake"), fmu2("BrakeController"), run == "loop")
    np.testing.assert_allclose(loop3, loop2, rtol=1e-12, atol=0)
    print(f"\nFMI 3 {run}: max |difference| from FMI 2 = {np.max(np.abs(loop3 - loop2)):.3g}")


def test_ecos_runs_the_fmi3_plant_like_the_fmi2_plant(fmu3, fmu2, ecospy):
    EcosSimulation, EcosSimulationStructure = ecospy.EcosSimulation, ecospy.EcosSimulationStructure

    def run(fmu):
        structure = EcosSimulationStructure()
        structure.add_model("plant", str(fmu))
        sim = EcosSimulation(structure=structure, step_size=1e-3)
        try:
            assert sim.init()
            sim.set_real("plant::shaft_speed", 20.0)
            out = []
            for k in range(500):
                sim.set_real("plant::u_v", 9.0 if k >= 100 else 7.0)
                sim.step(1)
                out.append((sim.get_real("plant::p_c"), sim.get_real("plant::w2")))
            sim.terminate()
        finally:
            sim.free()
        return np.array(out)

    a3, a2 = run(fmu3("HydraulicBrake")), run(fmu2("HydraulicBrake"))
    np.testing.assert_array_equal(a3, a2)
    assert np.max(a3[:, 0]) > 5e5


# ---------------------------------------------------------------- state and serialization

@pytest.mark.parametrize("model", MODELS)
def test_state_and_serialization_round_trip(fmu3, model):
    out = "p_c" if model == "HydraulicBrake" else "u_v"
    inputs = {"u_v": 9.0} if model == "HydraulicBrake" else {"p_ref": 1e6, "p_c": 3e5}
    with Instance3(fmu3(model), "CS", "a") as a, Instance3(fmu3(model), "CS", "b") as b:
        a.initialize()
        a.set(**inputs)
        _steps(a, out, 0, 100)
        state = a.fmu.getFMUState()
        blob = a.fmu.serializeFMUState(state)
        trail = _steps(a, out, 100, 200)
        a.fmu.setFMUState(state)
        assert _steps(a, out, 100, 200) == trail
        a.fmu.freeFMUState(state)
        b.initialize()
        restored = b.fmu.deserializeFMUState(blob)
        b.fmu.setFMUState(restored)
        assert _steps(b, out, 100, 200) == trail
        b.fmu.freeFMUState(restored)


def _steps(inst: Instance3, out: str, first: int, last: int) -> list[float]:
    """Steps first .. last - 1 of 1 ms; ``out`` after each."""
    values = []
    for k in range(first, last):
        inst.fmu.doStep(k * 1e-3, 1e-3)
        values.append(inst.get(out)[0])
    return values


def test_a_serialized_fmi2_state_is_refused(fmu3, fmu2):
    with Instance(fmu2("HydraulicBrake"), "CS") as two, Instance3(fmu3("HydraulicBrake"), "CS") as three:
        two.initialize()
        blob = two.fmu.serializeFMUstate(two.fmu.getFMUstate())
        three.initialize()
        with pytest.raises(FMICallException):
            three.fmu.deserializeFMUState(blob)
        assert any("serialized by another FMU or version" in m for m in three.log.errors())


# ---------------------------------------------------------------- derivatives

def test_directional_and_adjoint_derivatives_agree_with_finite_differences(fmu3):
    with Instance3(fmu3("HydraulicBrake"), "ME") as inst:
        inst.initialize(valve_order=2, w2_amplitude=1e5, w2_phase=0.4, u_v=9.0, shaft_speed=10.0)
        ders = [v for v in inst.md.modelVariables if v.derivative is not None]
        x_vrs = [d.derivative.valueReference for d in ders]
        dx_vrs = [d.valueReference for d in ders]
        n = len(x_vrs)
        x0 = np.array(inst.fmu.getFloat64(x_vrs))
        x0[0], x0[1], x0[2] = 4e5, 6e5, 0.3  # off equilibrium, theta where dw2/dtheta != 0
        inst.fmu.setContinuousStates((c_double * n)(*x0), n)
        J_dir = np.array([inst.fmu.getDirectionalDerivative(dx_vrs, x_vrs, list(np.eye(n)[j])) for j in range(n)]).T
        J_adj = np.array([inst.fmu.getAdjointDerivative(dx_vrs, x_vrs, list(np.eye(n)[i])) for i in range(n)])
        J_fd = np.zeros((n, n))
        for j in range(n):
            h = 1e-3 * max(1.0, abs(x0[j]))
            cols = []
            for sign in (1, -1):
                x = x0.copy()
                x[j] += sign * h
                inst.fmu.setContinuousStates((c_double * n)(*x), n)
                d = (c_double * n)()
                inst.fmu.getContinuousStateDerivatives(d, n)
                cols.append(np.array(d[:]))
            J_fd[:, j] = (cols[0] - cols[1]) / (2 * h)
        np.testing.assert_array_equal(J_adj, J_dir)
        np.testing.assert_allclose(J_dir, J_fd, rtol=1e-6, atol=1e-6 * np.max(np.abs(J_fd)))
        assert np.count_nonzero(J_dir) >= 6


def test_the_controller_provides_no_derivatives(fmu3):
    with Instance3(fmu3("BrakeController"), "CS") as inst:
        inst.initialize()
        with pytest.raises(FMICallException):
            inst.fmu.getDirectionalDerivative([inst.vrs["u_v"][0]], [inst.vrs["p_c"][0]], [1.0])
        assert any("not provided" in m for m in inst.log.errors())


# ---------------------------------------------------------------- error paths

@pytest.mark.parametrize("model", MODELS)
def test_a_call_after_an_illegal_one_is_refused(fmu3, model):
    with Instance3(fmu3(model), "CS") as inst:
        inst.initialize()
        inst.fmu.doStep(0.0, 1e-3)
        assert status_of(inst.fmu.enterInitializationMode) == ERROR
        inst.log.clear()
        assert status_of(inst.fmu.doStep, 1e-3, 1e-3) == ERROR
        assert any("not allowed in state Error" in m for m in inst.log.errors())
        assert status_of(inst.fmu.getFloat64, [0]) == OK
        inst.fmu.reset()
        inst.initialize()
        assert status_of(inst.fmu.doStep, 0.0, 1e-3) == OK


@pytest.mark.parametrize("value, status", [(math.nan, ERROR), (math.inf, ERROR), (1e12, DISCARD)])
def test_bad_values_are_refused_all_or_nothing(fmu3, value, status):
    """A non-finite value is an illegal argument (fmi3Error, the Error state); one outside the
    range a Discard, "the FMU is in the same state as before the call" (FMI 3.0 section 2.2.3)."""
    with Instance3(fmu3("HydraulicBrake"), "CS") as inst:
        inst.initialize()
        vr_u, vr_s = inst.vrs["u_v"][0], inst.vrs["shaft_speed"][0]
        before = inst.fmu.getFloat64([vr_u, vr_s])
        assert status_of(inst.fmu.setFloat64, [vr_u, vr_s], [8.0, value]) == status
        assert any("shaft_speed" in m for m in inst.log.errors())
        assert inst.fmu.getFloat64([vr_u, vr_s]) == before
        assert status_of(inst.fmu.doStep, 0.0, 1e-3) == (OK if status == DISCARD else ERROR)


def test_value_references_of_another_type_or_none_are_refused(fmu3):
    with Instance3(fmu3("HydraulicBrake"), "CS") as inst:
        inst.initialize()
        vr_int = inst.vrs["valve_order"][0]
        for call, args in ((inst.fmu.getFloat64, [vr_int]), (inst.fmu.getInt32, [0]),
                           (inst.fmu.getFloat64, [10_000])):
            inst.fmu.reset()
            inst.initialize()
            inst.log.clear()
            assert status_of(call, args) == ERROR
            assert any("bad value reference" in m for m in inst.log.errors())


def test_time_is_the_independent_variable(fmu3):
    with Instance3(fmu3("HydraulicBrake"), "CS") as inst:
        inst.initialize(start=0.25)
        vr_time = inst.vrs["time"][0]
        assert inst.fmu.getFloat64([vr_time]) == [0.25]
        inst.fmu.doStep(0.25, 0.5)
        assert inst.fmu.getFloat64([vr_time, inst.vrs["u_v"][0]]) == [0.75, 7.0]


def test_a_wrong_instantiation_token_is_refused(fmu3):
    with pytest.raises(Exception, match="instantiate"):
        Instance3(fmu3("HydraulicBrake"), "CS", token="{00000000-0000-0000-0000-000000000000}")


def test_model_exchange_is_refused_by_the_controller(fmu3):
    """BrakeController is Co-Simulation only: fmi3InstantiateModelExchange returns NULL and says why."""
    fmu = fmu3("BrakeController")
    md = read_model_description(str(fmu))
    assert md.modelExchange is None
    messages = []
    model = FMU3Model(guid=md.guid, unzipDirectory=str(unpack(fmu)), modelIdentifier="BrakeController",
                      instanceName="me")
    with pytest.raises(Exception, match="Failed to instantiate"):
        model.instantiate(logMessage=fmi3LogMessageCallback(lambda env, status, cat, msg: messages.append(msg)))
    assert any(b"does not support this interface type" in m for m in messages)


def test_controller_tiny_last_step_and_fractional_step(fmu3):
    with Instance3(fmu3("BrakeController"), "CS") as inst:
        inst.initialize()
        inst.fmu.doStep(0.0, 1e-3)
        before = inst.get("u_v")
        assert status_of(inst.fmu.doStep, 1e-3, 2.1938e-13) == OK
        assert inst.get("u_v") == before
        assert status_of(inst.fmu.doStep, 1e-3 + 2.1938e-13, 0.5e-3) == ERROR
        assert any("not a whole multiple of Ts" in m for m in inst.log.errors())


@pytest.mark.parametrize("model", MODELS)
def test_runs_against_the_intended_build(fmu3, model):
    """The sanitizer re-run (test_fmi3_sanitized.py) tests the ASan+UBSan build, the others not."""
    so = unpack(fmu3(model)) / "binaries" / "x86_64-linux" / f"{model}.so"
    symbols = subprocess.run(["nm", "-D", str(so)], capture_output=True, text=True, check=True).stdout
    assert ("__asan_init" in symbols) == (os.environ.get("SMARTBRAKE_TEST_SANITIZED") == "1")


@pytest.mark.parametrize("model", build_models())
def test_every_model_simulates_in_fmpy_like_its_fmi2_build(fmu3, fmu2, model):
    """Every folder of fmu_src/ (Drivetrain with its event indicators included), every interface."""
    md = read_model_description(str(fmu3(model)))
    assert validate_fmu(str(fmu3(model))) == []
    for kind, present in (("ModelExchange", md.modelExchange), ("CoSimulation", md.coSimulation)):
        if present is None:
            continue
        r3 = simulate_fmu(str(fmu3(model)), fmi_type=kind, stop_time=1.0, output_interval=1e-3)
        r2 = simulate_fmu(str(fmu2(model)), fmi_type=kind, stop_time=1.0, output_interval=1e-3)
        assert r3.dtype.names == r2.dtype.names
        for name in r2.dtype.names:
            np.testing.assert_array_equal(r3[name], r2[name], err_msg=f"{model} {kind} {name}")
