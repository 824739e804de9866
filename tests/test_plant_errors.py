"""Bad calls return fmi2Error with a logged message, and never crash; a value outside its
variable's range returns fmi2Discard (FMI 2.0 section 2.1.3: fmi2SetXXX "could check whether the
input arguments are in their validity range. If not, these functions could return with
fmi2Discard"), changes nothing and leaves the instance usable.

(The same tests run against the ASan+UBSan build in test_plant_sanitized.py.)"""

from __future__ import annotations

import ctypes
import math

import pytest
from fmpy.fmi2 import fmi2ValueReference

from fmu_harness import DISCARD, ERROR, OK, Instance, cs_run, status_of

BAD_REAL_VALUES = [math.nan, math.inf, -math.inf]


@pytest.fixture
def cs(plant_fmu):
    with Instance(plant_fmu, "CS") as inst:
        yield inst


@pytest.fixture
def running(cs):
    cs.initialize()
    cs.log.clear()
    return cs


def _vr(inst, name):
    return inst.vrs[name][0]


def _expect_error(inst, call, *args, words: tuple[str, ...], status: int = ERROR):
    inst.log.clear()
    assert status_of(call, *args) == status
    errors = inst.log.errors()
    assert errors, "no message was logged"
    text = " ".join(errors)
    for w in words:
        assert w in text, text


@pytest.mark.parametrize("value", BAD_REAL_VALUES)
@pytest.mark.parametrize("name", ["u_v", "shaft_speed", "k_pc", "w2_amplitude"])
def test_non_finite_values_are_refused(running, name, value):
    before = running.get(name)
    _expect_error(running, running.fmu.setReal, [_vr(running, name)], [value], words=(name, "not a finite"))
    # the instance is in the Error state now: it refuses to step, but getters still work
    assert running.get(name) == before


@pytest.mark.parametrize("name, value, valid", [("k_pc", -1.0, 45.0), ("k_pc", 1e9, 45.0), ("dead_time", 2.0, 0.025),
                                                ("shaft_speed", 1e4, 20.0), ("w2_modulation", 1.5, 0.2)])
def test_out_of_range_reals_are_discarded_and_the_instance_goes_on(cs, name, value, valid):
    """Discarded with the range in the message; then, without a reset, the next valid set, the
    initialization and steps work, and the variable holds the valid value (not the discarded one)."""
    _expect_error(cs, cs.fmu.setReal, [_vr(cs, name)], [value], words=(name, "out of range"), status=DISCARD)
    assert [s for s, _, _ in cs.log.messages] == [DISCARD]  # logged as a Discard, no Error
    assert status_of(cs.fmu.setReal, [_vr(cs, name)], [valid]) == OK
    cs.initialize()
    out = cs_run(cs, 0.01, 1e-3, ["p_c"])
    assert len(out["p_c"]) == 11 and all(math.isfinite(p) for p in out["p_c"])
    assert cs.get(name) == [valid]


def test_a_discard_in_step_mode_leaves_the_run_as_if_it_had_not_been_called(plant_fmu):
    """A command of 12 V between steps of a 9 V run: discarded, and the run's pressures are those of
    the run without it, sample for sample (the instance is in the same state as before the call)."""
    runs = []
    for bad in (False, True):
        with Instance(plant_fmu, "CS") as inst:
            inst.initialize(u_v=9.0, w2_amplitude=0.0)
            first = cs_run(inst, 0.05, 1e-3, ["p_c"])["p_c"]
            if bad:
                assert status_of(inst.fmu.setReal, [_vr(inst, "u_v")], [12.0]) == DISCARD
            runs.append(list(first) + list(cs_run(inst, 0.1, 1e-3, ["p_c"])["p_c"]))
    assert runs[1] == runs[0] and runs[0][-1] > 1e5


def test_out_of_range_integer_is_discarded(cs):
    _expect_error(cs, cs.fmu.setInteger, [_vr(cs, "valve_order")], [3], words=("valve_order", "out of range"),
                  status=DISCARD)
    assert status_of(cs.fmu.setInteger, [_vr(cs, "valve_order")], [2]) == OK


def test_a_non_finite_value_beside_an_out_of_range_one_is_an_error(running):
    """An illegal argument wins over a range violation, whichever comes first in the call."""
    vrs = [_vr(running, "k_pc"), _vr(running, "k_po")]
    _expect_error(running, running.fmu.setReal, vrs, [-1.0, math.nan], words=("k_po", "not a finite"))
    assert status_of(running.fmu.doStep, 0.0, 1e-3) == ERROR  # the Error state


def test_setters_are_all_or_nothing(cs):
    vrs = [_vr(cs, "k_pc"), _vr(cs, "k_po")]
    _expect_error(cs, cs.fmu.setReal, vrs, [55.0, -1.0], words=("k_po",), status=DISCARD)
    cs.initialize()  # no reset needed after a Discard
    assert cs.get("k_pc", "k_po") == [40.0, 70.0]


@pytest.mark.parametrize("vr", [10_000, 2**32 - 1])
def test_bad_value_references_are_refused(running, vr):
    _expect_error(running, running.fmu.getReal, [vr], words=("bad value reference",))
    _expect_error(running, running.fmu.getInteger, [vr], words=("bad value reference",))


def test_value_reference_of_another_type_is_refused(running):
    _expect_error(running, running.fmu.getInteger, [_vr(running, "p_c")], words=("bad value reference",))
    _expect_error(running, running.fmu.getBoolean, [_vr(running, "valve_order")], words=("bad value reference",))


def test_do_step_before_initialization(cs):
    _expect_error(cs, cs.fmu.doStep, 0.0, 1e-3, words=("fmi2DoStep", "illegal call sequence"))


def test_exit_initialization_without_enter(cs):
    _expect_error(cs, cs.fmu.exitInitializationMode, words=("illegal call sequence",))


def test_get_before_initialization(cs):
    _expect_error(cs, cs.fmu.getReal, [_vr(cs, "p_c")], words=("fmi2GetReal", "illegal call sequence"))


def test_fixed_parameter_after_initialization(running):
    _expect_error(running, running.fmu.setReal, [_vr(running, "dead_time")], [0.01],
                  words=("dead_time", "cannot be set"))
    running.fmu.reset()
    running.initialize()
    _expect_error(running, running.fmu.setInteger, [_vr(running, "valve_order")], [2],
                  words=("valve_order", "cannot be set"))


def test_tunable_parameter_after_initialization_is_fine(running):
    assert status_of(running.fmu.setReal, [_vr(running, "k_pc")], [30.0]) == OK
    assert running.get("k_pc") == [30.0]


def test_wrong_guid(plant_fmu):
    with pytest.raises(Exception, match="instantiate"):
        Instance(plant_fmu, "CS", guid="{00000000-0000-0000-0000-000000000000}")


def test_wrong_guid_is_logged(plant_fmu):
    inst = Instance(plant_fmu, "CS")
    try:
        inst.log.clear()
        c = inst.fmu.fmi2Instantiate(b"x", 1, b"{bad}", b"", ctypes.byref(inst._cb), 0, 0)
        assert not c
        assert any("GUID" in m for m in inst.log.errors())
    finally:
        inst.free()


@pytest.mark.parametrize("t", [0.5, 0.0005, -1.0])
def test_do_step_at_a_mismatched_communication_point(running, t):
    running.fmu.doStep(0.0, 1e-3)
    _expect_error(running, running.fmu.doStep, t, 1e-3, words=("currentCommunicationPoint",))


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf, 1e12])
def test_do_step_with_a_bad_step_size(running, h):
    _expect_error(running, running.fmu.doStep, 0.0, h, words=("fmi2DoStep",))


def test_do_step_after_an_error_is_refused(running):
    _expect_error(running, running.fmu.setReal, [_vr(running, "u_v")], [math.nan], words=("u_v",))
    _expect_error(running, running.fmu.doStep, 0.0, 1e-3, words=("illegal call sequence",))
    # reset recovers
    running.fmu.reset()
    running.initialize()
    running.fmu.doStep(0.0, 1e-3)


# ---------------------------------------------------------------- serialization

def _state_blob(inst):
    cs_run(inst, 0.105, 1e-3, ["p_c"], [(0.1, {"u_v": 9.0})])
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    return state, blob


def test_serialization_buffer_too_small(running):
    state, blob = _state_blob(running)
    buf = ctypes.create_string_buffer(len(blob) - 1)
    _expect_error(running, running.fmu.fmi2SerializeFMUstate, running.fmu.component, state, buf, len(blob) - 1,
                  words=("too small",))


@pytest.mark.parametrize("mutate", ["truncate", "extend", "zeros", "magic", "flip_body", "flip_end", "flip_every"])
def test_corrupt_serialized_state(running, mutate):
    state, blob = _state_blob(running)
    running.fmu.freeFMUstate(state)
    b = bytearray(blob)
    if mutate == "truncate":
        b = b[:-8]
    elif mutate == "extend":
        b += b"\0" * 8
    elif mutate == "zeros":
        b = bytearray(len(b))
    elif mutate == "magic":
        b[0] ^= 0xFF
    elif mutate == "flip_body":
        b[len(b) // 2] ^= 0x40
    elif mutate == "flip_end":  # the model's own state sits at the end (the dead-time history)
        for k in range(1, 17):
            b[-k] ^= 0xA5
    else:
        for k in range(32, len(b), 97):
            b[k] ^= 0xFF
    _expect_error(running, running.fmu.deSerializeFMUstate, bytes(b), words=("fmi2DeSerializeFMUstate",))


def test_null_arguments_are_refused(running):
    fmu = running.fmu
    _expect_error(running, fmu.fmi2GetReal, fmu.component, (fmi2ValueReference * 1)(0), 1, None,
                  words=("NULL",))
    _expect_error(running, fmu.fmi2SetFMUstate, fmu.component, None, words=("NULL",))


def test_runs_against_the_intended_build(plant_fmu):
    """In the sanitizer re-run, plant_fmu really is the instrumented binary."""
    import os
    import subprocess

    from fmu_harness import unpack

    so = next((unpack(plant_fmu) / "binaries").glob("*/*.so"))
    symbols = subprocess.run(["nm", "-D", str(so)], capture_output=True, text=True, check=True).stdout
    assert ("__asan_init" in symbols) == (os.environ.get("SMARTBRAKE_TEST_SANITIZED") == "1")


def test_me_calls_on_a_co_simulation_instance_and_vice_versa(plant_fmu):
    with Instance(plant_fmu, "ME") as me:
        me.initialize()
        me.log.clear()
        # Co-Simulation only function on an ME instance
        lib = me.fmu.dll
        lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        lib.fmi2DoStep.restype = ctypes.c_int
        assert lib.fmi2DoStep(me.fmu.component, 0.0, 1e-3, 1) == ERROR
        assert me.log.errors()
