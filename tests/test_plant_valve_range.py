"""The valve's input range, 0 to 10 V: HydraulicBrake's modelDescription (FMI 2.0 and 3.0)
gives ``u_v`` that min and max, and the FMU keeps the promise: a command at either end is
taken and acts as the linear model says, one outside is refused with a logged message
(fmi2Discard / fmi3Discard: FMI 2.0 section 2.1.3 lets fmi2SetXXX discard an argument outside
its validity range; FMI 3.0 section 2.2.3 names min/max violations as a use of fmi3Discard)
and leaves the instance as it was, usable. Before, the model clipped it in silence.

The range is checked against the rig's DBC, which states it independently of the table
(``ValveVoltage [0|10] "V"``)."""

from __future__ import annotations

import cantools
import fmpy
import numpy as np
import pytest
from fmi3_harness import Instance3
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_harness import DISCARD, OK, Importer, Instance, cs_run, status_of
from smartbrake.fmu_src.plant_defaults import K_DC, U_V_MAX, U_V_MIN, U_ZERO
from smartbrake.hil.make_dbc import DBC_PATH

VERSIONS = {2: Instance, 3: Instance3}


@pytest.fixture(params=sorted(VERSIONS), ids=lambda v: f"fmi{v}")
def version(request) -> int:
    return request.param


@pytest.fixture
def plant(fmu_build, version):
    return fmu_build("HydraulicBrake", fmi_version=version)


def _u_v(path) -> object:
    return next(v for v in read_model_description(str(path)).modelVariables if v.name == "u_v")


def test_the_description_gives_u_v_the_dbcs_range_and_fmpy_validates_it(plant):
    valve = cantools.database.load_file(str(DBC_PATH)).get_message_by_name("ValveCommand").get_signal_by_name("ValveVoltage")
    u_v = _u_v(plant)
    assert (float(u_v.min), float(u_v.max)) == (valve.minimum, valve.maximum) == (U_V_MIN, U_V_MAX) == (0.0, 10.0)
    assert u_v.causality == "input" and u_v.unit == "V"
    assert validate_fmu(str(plant)) == []


def _setter(inst: Importer):
    vr, kind = inst.vrs["u_v"]
    return getattr(inst.fmu, inst.ACCESS[kind][0]), vr


@pytest.mark.parametrize("value", [U_V_MAX, U_V_MIN])
def test_a_command_at_either_end_is_taken_and_holds_the_linear_steady_state(plant, version, value):
    """w2 off, 1 s of Co-Simulation (the slowest mode decays at 21.9 1/s): p_c = p_o =
    k_dc * max(u_v - u_zero, 0), 1.05 MPa at 10 V, 0 at 0 V."""
    with VERSIONS[version](plant, "CS") as inst:
        inst.initialize(w2_amplitude=0.0)
        set_real, vr = _setter(inst)
        assert status_of(set_real, [vr], [value]) == OK
        out = cs_run(inst, 1.0, 1e-3, ["p_c", "p_o", "u_eff"])
    expected = K_DC * max(value - U_ZERO, 0.0)
    assert out["p_c"][-1] == pytest.approx(expected, rel=1e-6, abs=1e-3)
    assert out["p_o"][-1] == pytest.approx(expected, rel=1e-6, abs=1e-3)
    assert out["u_eff"][-1] == pytest.approx(max(value - U_ZERO, 0.0), abs=1e-12)


@pytest.mark.parametrize("value", [U_V_MAX + 1e-6, 12.0, U_V_MIN - 1e-6, -3.0])
def test_a_command_outside_the_range_is_discarded_logged_and_changes_nothing(plant, version, value):
    with VERSIONS[version](plant, "CS") as inst:
        inst.initialize(w2_amplitude=0.0)
        set_real, vr = _setter(inst)
        assert status_of(set_real, [vr], [8.0]) == OK
        inst.log.clear()
        assert status_of(set_real, [vr], [value]) == DISCARD
        text = " ".join(inst.log.errors())
        assert "u_v" in text and "out of range [0, 10]" in text, text
        assert inst.get("u_v") == [8.0]  # the refused value was not written (not clipped to a bound either)
        # the instance goes on: the next valid command and 1 s of steps, to the linear steady state
        assert status_of(set_real, [vr], [U_V_MAX]) == OK
        out = cs_run(inst, 1.0, 1e-3, ["p_c"])
    assert out["p_c"][-1] == pytest.approx(K_DC * (U_V_MAX - U_ZERO), rel=1e-6)


@pytest.mark.parametrize("value, bound", [(float(np.nextafter(U_V_MAX, 11.0)), U_V_MAX), (float(np.nextafter(U_V_MIN, -1.0)), U_V_MIN)])
def test_a_command_a_rounding_off_a_bound_is_taken_as_the_bound(plant, version, value, bound):
    """An importer's arithmetic lands a few ulps outside: fmpy's linear interpolation of a
    7 -> 10 V step sets 10.000000000000002 (``make demo`` stopped on it). Within 1e-12 of a
    bound the value is taken, and stored as the bound."""
    with VERSIONS[version](plant, "CS") as inst:
        inst.initialize()
        set_real, vr = _setter(inst)
        assert value != bound and status_of(set_real, [vr], [value]) == OK
        assert inst.get("u_v") == [bound]


def test_fmpy_model_exchange_runs_a_step_to_the_top_of_the_range(plant):
    """The demo's valve step 7 -> 10 V through fmpy's interpolated input, ME with CVode: the
    steady state is k_dc * 3 V = 1.05 MPa (the slowest mode decays at 21.9 1/s)."""
    signal = np.array([(0.0, U_ZERO), (0.1, U_ZERO), (0.1, U_V_MAX), (1.0, U_V_MAX)], dtype=[("time", float), ("u_v", float)])
    r = fmpy.simulate_fmu(str(plant), fmi_type="ModelExchange", solver="CVode", stop_time=1.0, output_interval=1e-3,
                          input=signal, output=["p_c"], start_values={"w2_amplitude": 0.0})
    assert r["p_c"][-1] == pytest.approx(K_DC * (U_V_MAX - U_ZERO), rel=1e-3)
