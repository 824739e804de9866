"""BrakeController's FMU state works as the plant's: get/set replays exactly, and a
serialized state replays exactly in a fresh process, in mode 2 (the richest state: the
estimator, the filters, the adaptation, the guard and the delay line), and a state saved in the
middle of the hybrid's per-tick phase (mode 2's default identification) replays exactly in
FMI 2.0 and 3.0."""

from __future__ import annotations

import base64
import json
import math

import numpy as np
import pytest

from fmi3_harness import Instance3
from fmu_harness import Instance, cs_run, run_python

from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import default_mode2_design

OUT = ["u_v", "p_c_hat", "w1_filtered", "w2_hat", "w2_dot_hat"]
SPEED = 400 * 2 * math.pi / 60
# measurements that keep the estimator and the cancellation busy: steps and a w2-like sine
SCHEDULE = [(k * 0.01, {"p_c": 0.6e6 + 0.1e6 * math.sin(SPEED * k * 0.01), "p_o": 0.65e6,
                        "p_ref": 0.7e6 if k >= 10 else 0.3e6}) for k in range(60)]
T_SAVE = 0.205


@pytest.fixture(scope="module")
def controller_fmu(fmu_build):
    return fmu_build("BrakeController")


def _start(inst: Instance) -> None:
    inst.initialize(mode=2, shaft_speed=SPEED)


def _assert_same(a, b):
    np.testing.assert_allclose(a["time"], b["time"], rtol=0, atol=1e-12)  # the driver's clock
    for name in OUT:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_get_set_fmu_state_replays_exactly(controller_fmu):
    with Instance(controller_fmu, "CS") as inst:
        _start(inst)
        cs_run(inst, T_SAVE, 1e-3, OUT, SCHEDULE)
        state = inst.fmu.getFMUstate()
        t_saved = inst.time
        later = [e for e in SCHEDULE if e[0] > T_SAVE]
        first = cs_run(inst, 0.5, 1e-3, OUT, later)
        inst.fmu.setFMUstate(state)
        inst.time = t_saved
        inst.set(**SCHEDULE[int(T_SAVE / 0.01)][1])  # the inputs in force when the state was saved
        second = cs_run(inst, 0.5, 1e-3, OUT, later)
        inst.fmu.freeFMUstate(state)
    assert np.ptp(first["u_v"]) > 0.1  # the controller was doing something
    _assert_same(first, second)


REPLAY = r"""
import base64, json, sys
from fmu_harness import Instance, cs_run
fmu, blob, t_save = sys.argv[1], sys.stdin.read(), float(sys.argv[2])
out, inputs, later = json.loads(sys.argv[3]), json.loads(sys.argv[4]), json.loads(sys.argv[5])
with Instance(fmu, "CS", name="fresh") as inst:
    state = inst.fmu.deSerializeFMUstate(base64.b64decode(blob))
    inst.fmu.setFMUstate(state)
    inst.fmu.freeFMUstate(state)
    inst.time = t_save
    inst.set(**inputs)
    r = cs_run(inst, 0.5, 1e-3, out, [(t, v) for t, v in later])
print(json.dumps({k: [float(x).hex() for x in v] for k, v in r.items()}))
"""


def test_serialized_state_replays_exactly_in_a_fresh_process(controller_fmu):
    later = [e for e in SCHEDULE if e[0] > T_SAVE]
    with Instance(controller_fmu, "CS") as inst:
        _start(inst)
        cs_run(inst, T_SAVE, 1e-3, OUT, SCHEDULE)
        state = inst.fmu.getFMUstate()
        blob = inst.fmu.serializeFMUstate(state)
        inst.fmu.freeFMUstate(state)
        first = cs_run(inst, 0.5, 1e-3, OUT, later)
    proc = run_python(["-c", REPLAY, str(controller_fmu), repr(T_SAVE), json.dumps(OUT),
                       json.dumps(SCHEDULE[int(T_SAVE / 0.01)][1]), json.dumps(later)],
                      input=base64.b64encode(blob).decode())
    assert proc.returncode == 0, proc.stderr
    second = {k: np.array([float.fromhex(x) for x in v]) for k, v in json.loads(proc.stdout).items()}
    _assert_same(first, second)


# ---------------------------------------------------------------- in the hybrid's per-tick phase

HYBRID_OUT = ["u_v", "w2_correction_re", "w2_correction_im"]
HYBRID_T_SAVE, HYBRID_T_END = 1.0, 1.3


def _hybrid_inputs(k: int) -> dict[str, float]:
    """Tick k's measurements (Pa): a residual of 1 kPa at the w2 frequency (|E| about 0.007, below
    adapt_id_e_ok: the first identification window hands c over to the per-tick step), with w2
    in p_o for the estimator to follow."""
    s = math.sin(SPEED * k * 1e-3)
    return {"p_ref": 0.7e6, "p_c": 0.7e6 + 1e3 * s, "p_o": 0.7e6 + 0.15e6 * s}


HYBRID_SCHEDULE = [(k * 1e-3, _hybrid_inputs(k)) for k in range(int(HYBRID_T_END * 1e3) + 1)]


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_a_state_saved_in_the_hybrids_per_tick_phase_replays_exactly(fmu_build, fmi_version):
    # mode 2's default (the identification windows and the hybrid); the Python reference on the
    # same inputs says where the per-tick phase runs, and the FMU's c equals it on every tick
    # (row k holds the outputs after the reference's tick k - 1)
    ref = Mode2Reference(default_mode2_design())
    c_ref, per_tick = [], []
    for _, v in HYBRID_SCHEDULE:
        ref.tick(v["p_ref"] / 1e6, v["p_c"] / 1e6, v["p_o"] / 1e6, SPEED)
        c_ref.append(ref.correction)
        per_tick.append(ref.id_pt)
    k_save = int(round(HYBRID_T_SAVE * 1e3))
    assert all(per_tick[k_save - 100:])  # saved well inside the per-tick phase
    fmu = fmu_build("BrakeController", fmi_version=fmi_version)
    names = ("getFMUstate", "setFMUstate", "freeFMUstate") if fmi_version == 2 else \
        ("getFMUState", "setFMUState", "freeFMUState")
    with (Instance(fmu, "CS") if fmi_version == 2 else Instance3(fmu, "CS")) as inst:
        inst.initialize(mode=2, shaft_speed=SPEED)
        before = cs_run(inst, HYBRID_T_SAVE, 1e-3, HYBRID_OUT, HYBRID_SCHEDULE)
        get, put, free = (getattr(inst.fmu, n) for n in names)
        state = get()
        later = [e for e in HYBRID_SCHEDULE if e[0] > HYBRID_T_SAVE + 1e-9]
        first = cs_run(inst, HYBRID_T_END, 1e-3, HYBRID_OUT, later)
        put(state)
        inst.time = HYBRID_T_SAVE
        inst.set(**HYBRID_SCHEDULE[k_save][1])  # the inputs in force when the state was saved
        second = cs_run(inst, HYBRID_T_END, 1e-3, HYBRID_OUT, later)
        free(state)
    c = np.concatenate([before["w2_correction_re"], first["w2_correction_re"][1:]]) + \
        1j * np.concatenate([before["w2_correction_im"], first["w2_correction_im"][1:]])
    assert np.max(np.abs(c[1:] - np.array(c_ref[:len(c) - 1]))) < 1e-9
    dc = np.abs(np.diff(c[k_save:]))
    assert np.count_nonzero(dc > 0.0) > 0.9 * len(dc)  # c moves on (nearly) every tick: per tick, not windows
    for name in HYBRID_OUT:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)
