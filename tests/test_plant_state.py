"""FMU state: get/set, serialization into a fresh process, several instances, reset.

Every replay saves the state mid-step-response inside the 20 ms dead time (step at 0.1 s,
saved at 0.105 s), so the dead-time history must travel with the state."""

from __future__ import annotations


import numpy as np
import pytest

from fmu_harness import Instance, cs_run, me_euler_run, replay_in_fresh_process

OUT = ["p_c", "p_o", "w2", "u_eff", "valve_pressure"]
PARAMS = dict(valve_order=2, shaft_speed=25.0, w2_modulation=0.3)
SCHEDULE = [(0.1, {"u_v": 9.5})]
T_SAVE = 0.105


def _run(inst, t_end, schedule=()):
    if inst.kind == "CS":
        return cs_run(inst, t_end, 1e-3, OUT, schedule)
    return me_euler_run(inst, t_end, 1e-4, OUT, schedule)


def _assert_same(a, b):
    for name in ["time", *OUT]:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_get_set_fmu_state_replays_exactly_across_the_dead_time(plant_fmu, kind):
    with Instance(plant_fmu, kind) as inst:
        inst.initialize(**PARAMS)
        _run(inst, T_SAVE, SCHEDULE)
        assert inst.get("u_eff") == [0.0]  # inside the dead time
        state = inst.fmu.getFMUstate()
        t_saved, next_event = inst.time, getattr(inst, "_next_event", np.inf)
        first = _run(inst, 0.4)
        assert first["u_eff"][-1] == pytest.approx(2.5)
        assert first["p_c"][-1] > 0.5e6
        inst.fmu.setFMUstate(state)
        inst.time, inst._next_event = t_saved, next_event
        second = _run(inst, 0.4)
        _assert_same(first, second)
        inst.fmu.freeFMUstate(state)


def test_serialized_state_replays_exactly_in_a_fresh_process(plant_fmu):
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize(**PARAMS)
        cs_run(inst, T_SAVE, 1e-3, OUT, SCHEDULE)
        state = inst.fmu.getFMUstate()
        blob = inst.fmu.serializeFMUstate(state)
        inst.fmu.freeFMUstate(state)
        first = cs_run(inst, 0.4, 1e-3, OUT)
    second = replay_in_fresh_process(plant_fmu, blob, T_SAVE, 0.4, 1e-3, OUT)
    _assert_same(first, second)
    assert first["u_eff"][0] == 0.0 and first["u_eff"][-1] == pytest.approx(2.5)


def test_serialized_state_is_values_only(plant_fmu):
    """Two instances at the same point serialize to the same bytes: no pointers inside."""
    blobs = []
    for name in ("a", "bb"):
        with Instance(plant_fmu, "CS", name=name) as inst:
            inst.initialize(**PARAMS)
            cs_run(inst, T_SAVE, 1e-3, OUT, SCHEDULE)
            state = inst.fmu.getFMUstate()
            blobs.append(inst.fmu.serializeFMUstate(state))
            inst.fmu.freeFMUstate(state)
    assert blobs[0] == blobs[1]


# ---------------------------------------------------------------- instances and reset

def _solo(fmu, k_pc, u1):
    with Instance(fmu, "CS") as inst:
        inst.initialize(k_pc=k_pc)
        return cs_run(inst, 0.3, 1e-3, OUT, [(0.1, {"u_v": u1})])


def test_instances_with_different_parameters_do_not_interfere(plant_fmu):
    solo_a, solo_b = _solo(plant_fmu, 40.0, 9.0), _solo(plant_fmu, 15.0, 10.0)
    assert not np.allclose(solo_a["p_c"], solo_b["p_c"])
    a, b = Instance(plant_fmu, "CS", name="a"), Instance(plant_fmu, "CS", name="b")
    me = Instance(plant_fmu, "ME", name="me")
    try:
        a.initialize(k_pc=40.0)
        b.initialize(k_pc=15.0)
        me.initialize(k_pc=5.0, u_v=10.0)
        ra, rb = {k: [] for k in OUT}, {k: [] for k in OUT}
        for k in range(301):
            t = k * 1e-3
            if k == 100:
                a.set(u_v=9.0)
                b.set(u_v=10.0)
            for inst, rec in ((a, ra), (b, rb)):
                for name, value in zip(OUT, inst.get(*OUT)):
                    rec[name].append(value)
                if k < 300:
                    inst.fmu.doStep(t, 1e-3)
            me.fmu.setTime(t)  # the ME instance is poked in between
            me.get("p_c")
        for name in OUT:
            np.testing.assert_array_equal(ra[name], solo_a[name], err_msg=name)
            np.testing.assert_array_equal(rb[name], solo_b[name], err_msg=name)
    finally:
        a.free()
        b.free()
        me.free()


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_reset_gives_the_same_trajectory_again(plant_fmu, kind):
    with Instance(plant_fmu, kind) as inst:
        inst.initialize(**PARAMS)
        first = _run(inst, 0.3, SCHEDULE)
        inst.fmu.reset()
        inst.time = 0.0
        inst._next_event = np.inf
        # the reset also forgets the parameters: without setting them again the run differs
        inst.initialize()
        plain = _run(inst, 0.3, SCHEDULE)
        assert not np.array_equal(plain["w2"], first["w2"])
        inst.fmu.reset()
        inst.time = 0.0
        inst.initialize(**PARAMS)
        second = _run(inst, 0.3, SCHEDULE)
    _assert_same(first, second)
