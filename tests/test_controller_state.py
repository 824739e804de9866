"""BrakeController's FMU state works as the plant's: get/set replays exactly, and a
serialized state replays exactly in a fresh process, in mode 2 (the richest state: the
estimator, the filters, the adaptation, the guard and the delay line)."""

from __future__ import annotations

import base64
import json
import math

import numpy as np
import pytest

from fmu_harness import Instance, cs_run, run_python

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
