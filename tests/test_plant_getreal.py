"""fmi2GetReal evaluates the derivatives in Model Exchange only: in Co-Simulation it neither
calls the derivative function nor changes what a step computes.

The derivative variables (``der(p_c)``, ...) are readable in both interfaces, which makes the
call observable from outside: in ME a read follows the state (and equals fmi2GetDerivatives
at that state, the second way to compute them); in CS, once the instance steps, a read
returns what the last evaluation left, however far the state has moved since.
"""

from __future__ import annotations

from ctypes import c_double

import numpy as np

from fmu_harness import Instance, cs_run

OUT = ["p_c", "p_o", "w2", "u_eff", "valve_pressure", "brake_torque"]
DERIVATIVES = ["der(p_c)", "der(p_o)", "der(theta)"]
PARAMS = dict(shaft_speed=30.0, w2_amplitude=0.1e6)
SCHEDULE = [(0.05, {"u_v": 9.0})]


def test_cs_get_real_leaves_the_steps_bit_for_bit(plant_fmu) -> None:
    """Reading every variable (derivatives too) three times between steps gives the rows of a run that reads only the outputs."""
    with Instance(plant_fmu, "CS") as plain:
        plain.initialize(**PARAMS)
        quiet = cs_run(plain, 0.3, 1e-3, OUT, SCHEDULE)
    with Instance(plant_fmu, "CS") as busy:
        busy.initialize(**PARAMS)
        names = [*OUT, *DERIVATIVES]
        reads: list[list[float]] = []
        rows = []
        for k in range(301):
            t = k * 1e-3
            if abs(t - 0.05) < 1e-12:
                busy.set(u_v=9.0)
            for _ in range(3):
                reads.append(busy.get(*names))
            rows.append(busy.get(*OUT))
            if k < 300:
                busy.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=1e-3)
    data = np.array(rows)
    for j, name in enumerate(OUT):
        assert data[:, j].tobytes() == quiet[name].tobytes(), name
    assert np.ptp(data[:, 0]) > 0.5e6  # the command step moved p_c by more than 0.5 MPa


def test_cs_derivatives_are_not_evaluated_after_a_step_me_ones_follow_the_state(plant_fmu) -> None:
    with Instance(plant_fmu, "CS") as cs:
        cs.initialize(**PARAMS)
        before = cs.get(*DERIVATIVES)  # not stepped yet: evaluated at the start
        run = cs_run(cs, 0.3, 1e-3, OUT, SCHEDULE)
        after = cs.get(*DERIVATIVES)
        state = cs.get("p_c", "p_o", "theta")
    assert run["p_c"][-1] - run["p_c"][0] > 0.5e6
    assert after == before  # the state moved; a derivative evaluation would have moved these
    with Instance(plant_fmu, "ME") as me:
        me.initialize(**PARAMS, u_v=9.0)
        order = [d.variable.name for d in me.md.derivatives]  # der(x) in the order of the state vector
        n = len(order)
        buffer = (c_double * n)()
        me.fmu.getContinuousStates(buffer, n)
        x = list(buffer)
        for name, value in zip(("p_c", "p_o", "theta"), state):
            x[order.index(f"der({name})")] = value  # the CS instance's state
        me.fmu.setContinuousStates((c_double * n)(*x), n)
        read = me.get(*DERIVATIVES)
        me.fmu.getDerivatives(buffer, n)
        computed = [buffer[order.index(name)] for name in DERIVATIVES]
    assert read == computed
    assert read != after
    assert read[2] == PARAMS["shaft_speed"]  # der(theta) is the shaft speed
