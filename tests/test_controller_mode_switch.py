"""A tunable change of the controller's mode in a running loop (any importer may set ``mode``
between steps): the estimator is handed over, so a loop resting at its equilibrium stays there."""

from __future__ import annotations

import numpy as np

from fmu_harness import Instance

MPA = 1e6
TS = 1e-3
RPM_400 = 400.0 * np.pi / 30.0


def _loop(fmu_build, switches: dict[int, int], n: int, w2_amplitude: float) -> tuple[np.ndarray, list[str]]:
    """p_c (Pa) of the closed loop at 0.7 MPa and 400 rpm, lock-step at Ts, ``mode`` set to
    ``switches[k]`` before step k; and the controller's log."""
    # the plant first: fmpy's logger proxy is one per process, and the last instance's log gets every message
    with Instance(fmu_build("HydraulicBrake"), name="plant") as plant, \
            Instance(fmu_build("BrakeController"), name="controller", logging_on=True) as ctrl:
        ctrl.initialize(mode=switches.get(0, 1))
        plant.initialize(w2_amplitude=w2_amplitude)
        p_c = np.zeros(n)
        for k in range(n):
            if k in switches and k > 0:
                ctrl.set(mode=switches[k])
            y = plant.get("p_c", "p_o")
            ctrl.set(p_ref=0.7 * MPA if k >= 200 else 0.0, p_c=y[0], p_o=y[1], shaft_speed=RPM_400)
            ctrl.fmu.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
            plant.set(u_v=ctrl.get("u_v")[0], shaft_speed=RPM_400)
            plant.fmu.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
            p_c[k] = y[0]
        return p_c, [m for _, _, m in ctrl.log.messages]


def test_a_mode_change_at_rest_leaves_the_loop_at_rest(fmu_build) -> None:
    # mode 1 at rest at 0.7 MPa with no w2, then mode 2 at 2 s and mode 1 again at 3.5 s: nothing to cancel,
    # nothing to correct, so p_c stays at the reference. Before the hand-over, mode 2 took mode 1's history
    # of whole inputs for the history of its cancelling part, and fed its estimator twice the input for a
    # dead time: p_c 0.682..0.733 MPa after the change
    p_c, log = _loop(fmu_build, {0: 1, 2000: 2, 3500: 1}, 4500, 0.0)
    assert np.max(np.abs(p_c[1900:] - 0.7 * MPA)) < 50.0  # Pa
    assert [m for m in log if "handed over" in m] == ["t = 2 s: mode 1 -> 2: the estimator handed over",
                                                      "t = 3.5 s: mode 2 -> 1: the estimator handed over"]
