"""BrakeSupervisor: the full, soft and smart strategies against their formulas by hand,
its start values against the Python design, state, and the FMU checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu_harness import Instance, cs_run, unpack
from smartbrake.controller.torque import design_smart_brake
from smartbrake.fmu_src.build import table_of
from smartbrake.scenarios import emergency
from test_plant_conformance import FMI2_API, exported

OUT = ["p_ref", "torque_command", "phase"]
H = 1e-3  # s
GAIN, P_MAX, TRIP = 0.03124022222222222, 0.9e6, 0.5


@pytest.fixture(scope="module")
def supervisor_fmu(fmu_build):
    return fmu_build("BrakeSupervisor")


def test_validator_and_api(supervisor_fmu):
    assert validate_fmu(str(supervisor_fmu)) == []
    assert exported(next((unpack(supervisor_fmu) / "binaries").glob("*/BrakeSupervisor.so"))) == FMI2_API


def test_start_values_are_the_python_design_for_the_reference_turbine():
    nrel = emergency.turbines()["nrel-5mw"]
    design = design_smart_brake(nrel.drivetrain, nrel.torque_gain, nrel.p_max, emergency.PRESSURE_DELAY).parameters()
    table = table_of("BrakeSupervisor")
    for name, value in design.items():
        assert table.by_name(name).start == pytest.approx(value, rel=1e-15), name
    assert table.by_name("gear_ratio").start == nrel.drivetrain["gear_ratio"]
    assert table.by_name("trip_time").start == nrel.grid_loss


def _run(fmu, t_end, schedule=(), **params):
    with Instance(fmu, "CS") as inst:
        inst.initialize(**params)
        return cs_run(inst, t_end, H, OUT, schedule)


def test_full_is_a_step_at_the_trip(supervisor_fmu):
    r = _run(supervisor_fmu, 1.0, strategy=1)
    t = r["time"]
    np.testing.assert_array_equal(r["p_ref"], np.where(t >= TRIP - 1e-12, P_MAX, 0.0))
    np.testing.assert_allclose(r["torque_command"], GAIN * r["p_ref"], rtol=1e-15)


def test_soft_is_two_ramps_with_a_hold(supervisor_fmu):
    r = _run(supervisor_fmu, 7.0, strategy=2)
    at = {round(t, 6): p for t, p in zip(r["time"], r["p_ref"])}
    # 0.5 s to half pressure, 2 s hold, 3 s to full
    assert at[0.75] == pytest.approx(0.25 * P_MAX)
    assert at[1.0] == pytest.approx(0.5 * P_MAX) and at[3.0] == pytest.approx(0.5 * P_MAX)
    assert at[4.5] == pytest.approx(0.75 * P_MAX)
    assert at[6.0] == pytest.approx(P_MAX) and at[7.0] == pytest.approx(P_MAX)


def test_smart_rises_lands_and_damps_by_the_formula(supervisor_fmu):
    d = table_of("BrakeSupervisor")
    start = {v.name: v.start for v in d.variables if v.start is not None}
    n, w = start["gear_ratio"], 11.5  # a disc speed below the landing speed: landing = sqrt(w / w_land)
    landing = math.sqrt(w / start["landing_speed"])
    with Instance(supervisor_fmu, "CS") as inst:
        inst.initialize(strategy=3, disc_speed=w, rotor_speed=w / n, torque_feedback_time=0.0)
        r = cs_run(inst, 0.8, H, OUT)
        # a twist rate of 0.01 rad/s: the damping takes damping_gain * 0.01 off the torque
        inst.set(rotor_speed=w / n + 0.01)
        r2 = cs_run(inst, 1.2, H, OUT)  # past the rise
    t = r["time"]
    rise = 0.5 * (1 - np.cos(np.pi * np.clip((t - TRIP) / start["rise_time"], 0, 1)))
    expected = np.where(t >= TRIP - 1e-12, start["stop_torque"] * np.minimum(landing, 1.0) * rise, 0.0)
    np.testing.assert_allclose(r["torque_command"], expected, rtol=1e-12, atol=1e-9)
    assert r2["torque_command"][-1] == pytest.approx(start["stop_torque"] * landing - start["damping_gain"] * 0.01, rel=1e-12)
    assert start["landing_floor"] < landing < 1.0
    assert set(r["phase"][t >= TRIP]) == {1}


def test_smart_steps_to_the_shaper_ratio_half_a_period_before_the_stop(supervisor_fmu):
    """A disc decelerating at 2 rad/s2 on the landing's floor L: the torque steps to L / 2
    at the first decision whose measured speed is at most 2 rad/s2 (delay + half period / 2),
    the speed it loses in that time at half the deceleration."""
    start = {v.name: v.start for v in table_of("BrakeSupervisor").variables if v.start is not None}
    w0, a, n = 5.0, 2.0, start["gear_ratio"]
    times = np.arange(0.0, 3.0, H)
    speed = np.maximum(w0 - a * np.clip(times - TRIP, 0.0, None), 0.0)
    schedule = [(t, {"disc_speed": w, "rotor_speed": w / n}) for t, w in zip(times, speed)]
    with Instance(supervisor_fmu, "CS") as inst:
        inst.initialize(strategy=3, disc_speed=w0, rotor_speed=w0 / n, torque_feedback_time=0.0)
        r = cs_run(inst, 2.95, H, OUT, schedule)
    floor = start["landing_floor"] * start["stop_torque"]
    threshold = a * (start["shaper_delay"] + start["shaper_ratio"] * start["shaper_half_period"])
    seen = np.interp(r["time"] - H, times, speed)  # a decision at t uses the speed set at t - H
    expected_at = r["time"][np.nonzero((r["time"] > TRIP + start["rise_time"]) & (seen <= threshold))[0][0]]
    stepped = r["time"][np.nonzero(r["phase"] == 4)[0][0]]
    assert stepped == pytest.approx(expected_at, abs=1e-9)
    before = (r["time"] > TRIP + start["rise_time"] + 0.01) & (r["time"] < stepped)
    np.testing.assert_allclose(r["torque_command"][before], floor, rtol=1e-12)
    np.testing.assert_allclose(r["torque_command"][r["time"] >= stepped], start["shaper_ratio"] * floor, rtol=1e-12)
    assert 0.2 < threshold < 0.5  # well inside the run: the step is taken at about 2.8 s


def test_smart_holds_low_after_the_stop_then_parks(supervisor_fmu):
    start = {v.name: v.start for v in table_of("BrakeSupervisor").variables if v.start is not None}
    settle, hold = start["settle_time"], start["hold_torque"]
    with Instance(supervisor_fmu, "CS") as inst:
        inst.initialize(strategy=3, disc_speed=100.0, rotor_speed=100.0 / 97, torque_feedback_time=0.0)
        cs_run(inst, 1.0, H, OUT)
        inst.set(disc_speed=0.0, rotor_speed=0.0)  # the disc sticks at 1 s: seen at the end of the step
        r = cs_run(inst, 1.0 + settle + 2.0, H, OUT)
    t = r["time"]
    stop = 1.0 + H
    held = (t > stop - 1e-9) & (t < stop + settle - 1e-9)
    np.testing.assert_allclose(r["torque_command"][held], hold, rtol=1e-12)
    assert set(r["phase"][held]) == {2}
    mid = np.argmin(np.abs(t - (stop + settle + 0.5)))
    ramp = (t[mid] - stop - settle) / 1.0
    assert r["torque_command"][mid] == pytest.approx(hold + ramp * (GAIN * P_MAX - hold), rel=1e-9)
    assert r["p_ref"][-1] == pytest.approx(P_MAX) and r["phase"][-1] == 3


def test_torque_feedback_integrates_the_error_against_p_c(supervisor_fmu):
    """Held at the floor with the caliper short of it by 1000 N m: the command climbs by
    1000 N m per feedback time, here 2 s."""
    start = {v.name: v.start for v in table_of("BrakeSupervisor").variables if v.start is not None}
    floor = start["landing_floor"] * start["stop_torque"]
    p_c = (floor - 1000.0) / GAIN
    with Instance(supervisor_fmu, "CS") as inst:
        inst.initialize(strategy=3, disc_speed=1e-3, rotor_speed=1e-3 / 97, p_c=p_c, torque_feedback_time=2.0,
                        trip_time=0.0, rise_time=1e-3)
        r = cs_run(inst, 1.0, H, OUT)
    # the command after k steps is floor + 1000 (k - 1) H / 2 (the first decision integrates nothing)
    k = len(r["time"]) - 1
    assert r["torque_command"][-1] == pytest.approx(floor + 1000.0 * (k - 1) * H / 2.0, rel=1e-9)


def test_reference_is_clipped_to_zero_and_the_full_pressure(supervisor_fmu):
    r = _run(supervisor_fmu, 1.0, strategy=3, disc_speed=200.0, rotor_speed=200.0 / 97 - 1.0, stop_torque=1e5)
    assert np.all(r["p_ref"] >= 0.0) and np.all(r["p_ref"] <= P_MAX)
    assert r["p_ref"][-1] == P_MAX  # asks for more than the brake has


def test_state_replays_the_stop_instant(supervisor_fmu):
    with Instance(supervisor_fmu, "CS") as inst:
        inst.initialize(strategy=3, disc_speed=0.0, settle_time=1.0)
        cs_run(inst, 0.7, H, OUT)  # stuck from the trip: the stop is at 0.501 s
        state, t_saved = inst.fmu.getFMUstate(), inst.time
        first = cs_run(inst, 3.0, H, OUT)
        inst.fmu.setFMUstate(state)
        inst.time = t_saved
        second = cs_run(inst, 3.0, H, OUT)
    for name in OUT:
        np.testing.assert_array_equal(first[name], second[name])
    assert first["phase"][-1] == 3
