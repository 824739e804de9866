"""The dead-time history over long runs: a new valve command every step, for longer than the
history buffer holds commands, stays exact and warns of nothing (the history is pruned to
what the dead time still needs)."""

from __future__ import annotations

import numpy as np

from fmu_harness import Instance, Linear


def test_a_new_command_every_step_for_three_seconds_is_exact(plant_fmu) -> None:
    h, n, delay = 1e-3, 3000, 20  # 3000 commands > the 1024-entry buffer
    rng = np.random.default_rng(7)
    u_v = 7.0 + 3.0 * rng.random(n)  # a new command, above the dead zone, every step
    lin = Linear()
    x = np.zeros(2)
    expected = [x[0]]
    for k in range(n):
        u = u_v[k - delay] - 7.0 if k >= delay else 0.0  # acts one dead time (20 steps) later
        x = lin.zoh_step(x, u, h)
        expected.append(x[0])
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize(w2_amplitude=0.0)
        got = [inst.get("p_c")[0]]
        for k in range(n):
            inst.set(u_v=float(u_v[k]))
            inst.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            got.append(inst.get("p_c")[0])
        warnings = [m for s, _, m in inst.log.messages if s >= 1]
    assert warnings == []
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-3)  # Pa (1e-9 MPa): RK4 at 0.1 ms against expm
