"""Drivetrain as an FMU: validator, exported API, event indicators, exact directional
derivatives (against central differences), FMU state and serialization, bad calls."""

from __future__ import annotations

from ctypes import c_double

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu_harness import DISCARD, ERROR, Instance, cs_run, me_euler_run, replay_in_fresh_process, status_of, unpack
from test_plant_conformance import FMI2_API, exported

STATES = ["rotor_angle", "rotor_speed", "disc_angle", "disc_speed", "disc_energy", "damping_energy",
          "disc_temperature"]
INPUTS = ["aero_torque", "generator_torque", "brake_torque"]
UNKNOWNS = [f"der({s})" for s in STATES] + ["lss_torque", "shaft_twist", "friction_torque", "disc_power"]


@pytest.fixture(scope="module")
def drivetrain_fmu(fmu_build):
    return fmu_build("Drivetrain")


def test_validator_reports_nothing(drivetrain_fmu):
    assert validate_fmu(str(drivetrain_fmu)) == []


def test_exports_exactly_the_fmi2_api(drivetrain_fmu):
    so = next((unpack(drivetrain_fmu) / "binaries").glob("*/Drivetrain.so"))
    assert exported(so) == FMI2_API


def test_two_event_indicators_and_a_wrong_count_refused(drivetrain_fmu):
    with Instance(drivetrain_fmu, "ME") as inst:
        assert inst.md.numberOfEventIndicators == 2
        inst.initialize(brake_torque=100.0)
        z = (c_double * 2)()
        inst.fmu.fmi2GetEventIndicators(inst.fmu.component, z, 2)
        assert list(z) == [pytest.approx(97 * 12.1 * np.pi / 30), 1.0]  # slipping forward: z0 = disc speed
        assert status_of(inst.fmu.fmi2GetEventIndicators, inst.fmu.component, z, 1) == ERROR
        assert any("has 2 event indicators" in m for m in inst.log.errors())


def _point(inst: Instance, x: np.ndarray, u: dict[str, float]) -> np.ndarray:
    inst.set(**u)
    inst.fmu.fmi2SetContinuousStates(inst.fmu.component, (c_double * len(x))(*x), len(x))
    return np.array(inst.get(*UNKNOWNS))


@pytest.mark.parametrize("case", ["slipping", "stuck"])
def test_directional_derivatives_equal_central_differences(drivetrain_fmu, case):
    params = dict(mu_temperature_coefficient=-2e-3, mu_speed_coefficient=-1e-3, disc_cooling=80.0,
                  speed_hold_gain=4e6)
    if case == "stuck":
        params.update(rotor_speed_start=0.0)
    u = dict(aero_torque=3.0e6, generator_torque=2.0e4, brake_torque=2.5e4)
    with Instance(drivetrain_fmu, "ME") as inst:
        inst.initialize(**params, **u)
        assert inst.get("slip_state") == [0 if case == "stuck" else 1]
        x = np.array(inst.get(*STATES))
        x[5] = 10.0
        x[6] = 350.0  # above the reference temperature: the fade is active
        if case == "slipping":
            x[1] -= 0.01  # some twist rate: the damper's loss and the speed factor are active
        base = _point(inst, x, u)
        known = STATES + INPUTS
        for name in known:
            vr = inst.vrs[name][0]
            dd = np.array(inst.fmu.getDirectionalDerivative([inst.vrs[n][0] for n in UNKNOWNS], [vr], [1.0]))
            value = x[STATES.index(name)] if name in STATES else u[name]
            h = 1e-6 * max(1.0, abs(value))
            plus, minus = x.copy(), x.copy()
            up, um = dict(u), dict(u)
            if name in STATES:
                plus[STATES.index(name)] += h
                minus[STATES.index(name)] -= h
            else:
                up[name] += h
                um[name] -= h
            fd = (_point(inst, plus, up) - _point(inst, minus, um)) / (2 * h)
            _point(inst, x, u)
            scale = np.maximum(np.abs(fd), 1e-6 * np.maximum(np.abs(base), 1.0))
            np.testing.assert_array_less(np.abs(dd - fd), 1e-5 * scale + 1e-12, err_msg=f"d/d{name}")


OUT = ["rotor_speed", "disc_speed", "lss_torque", "disc_angle", "disc_energy", "slip_state", "friction_torque"]
FREE_DISC = dict(rotor_inertia=1.0, hss_inertia=2.0, gear_ratio=1.0, lss_stiffness=50.0, lss_damping=0.1,
                 rotor_speed_start=30.0, start_in_equilibrium=False)


def _replayed(fmu, kind: str, run, t_save: float, t_end: float, h: float):
    """Run to t_save, get the FMU state, run on to t_end; set the state back and run again:
    the two runs after the save."""
    with Instance(fmu, kind) as inst:
        inst.initialize(**FREE_DISC, brake_torque=24.0)
        run(inst, t_save, h, OUT)
        state = inst.fmu.getFMUstate()
        first = run(inst, t_end, h, OUT)
        inst.fmu.setFMUstate(state)
        inst.time = t_save
        second = run(inst, t_end, h, OUT)
        inst.fmu.freeFMUstate(state)
    return first, second


def test_cs_state_get_set_replays_exactly_across_a_stick(drivetrain_fmu):
    first, second = _replayed(drivetrain_fmu, "CS", cs_run, 2.0, 6.0, 0.01)
    assert 0 in first["slip_state"]  # the disc sticks after the save
    for name in OUT:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


def test_me_state_get_set_replays_exactly(drivetrain_fmu):
    first, second = _replayed(drivetrain_fmu, "ME", me_euler_run, 0.5, 1.0, 1e-3)
    for name in OUT:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


def test_serialized_state_replays_exactly_in_a_fresh_process(drivetrain_fmu):
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**FREE_DISC, brake_torque=24.0)
        cs_run(inst, 2.0, 0.01, OUT)
        state = inst.fmu.getFMUstate()
        blob = bytes(inst.fmu.serializeFMUstate(state))
        inst.fmu.freeFMUstate(state)
        here = cs_run(inst, 6.0, 0.01, OUT)
    there = replay_in_fresh_process(drivetrain_fmu, blob, 2.0, 6.0, 0.01, OUT)
    for name in OUT:
        np.testing.assert_array_equal(there[name], here[name], err_msg=name)


def test_out_of_range_parameters_are_refused_by_name(drivetrain_fmu):
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.fmu.setupExperiment(startTime=0.0)
        vr = inst.vrs["static_friction_ratio"][0]
        assert status_of(inst.fmu.setReal, [vr], [0.5]) == DISCARD
        assert any("static_friction_ratio = 0.5 is out of range" in m for m in inst.log.errors())


def test_a_negative_brake_torque_acts_as_none(drivetrain_fmu):
    """HydraulicBrake's p_c can dip below zero under w2; the pads cannot pull."""
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**FREE_DISC, brake_torque=-50.0)
        r = cs_run(inst, 1.0, 0.01, ["disc_energy", "friction_torque"])
    assert np.all(r["disc_energy"] == 0.0) and np.all(r["friction_torque"] == 0.0)
