"""A tunable change of the controller's mode in a running loop (any importer may set ``mode``
between steps): the estimator is handed over, so a loop resting at its equilibrium stays there."""

from __future__ import annotations

import numpy as np

from fmu_harness import Instance

MPA = 1e6
TS = 1e-3
RPM_400 = 400.0 * np.pi / 30.0


def _loop(fmu_build, switches: dict[int, int], n: int, w2_amplitude: float,
          **controller: float | int | bool) -> tuple[np.ndarray, list[str]]:
    """p_c (Pa) of the closed loop at 0.7 MPa and 400 rpm, lock-step at Ts, ``mode`` set to
    ``switches[k]`` before step k, the controller's other parameters ``controller``; and its log."""
    with Instance(fmu_build("HydraulicBrake"), name="plant") as plant, \
            Instance(fmu_build("BrakeController"), name="controller", logging_on=True) as ctrl:
        ctrl.initialize(mode=switches.get(0, 1), **controller)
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


def test_mode_2_entered_again_starts_as_it_did_the_first_time(fmu_build) -> None:
    # the AFC (w2_afc 2) adapts to w2 in mode 2 from the start, mode 1 takes over at 3 s, mode 2 again at
    # 6 s. The truth: a run in mode 1 until 6 s, whose mode 2 starts there for the first time. After 3 s
    # of mode 1 both loops are at mode 1's periodic state, so from 6 s on both must run the same. Before,
    # the second entry went on from the state mode 2 had left at 3 s: U_1 relative to a phase reference
    # that had stood still for 3 s while the shaft turned, p_c up to 129.8 kPa off
    again, log = _loop(fmu_build, {0: 2, 3000: 1, 6000: 2}, 7500, 0.15 * MPA, w2_afc=2)
    first, _ = _loop(fmu_build, {0: 1, 6000: 2}, 7500, 0.15 * MPA, w2_afc=2)
    assert np.max(np.abs(again[5500:6000] - first[5500:6000])) < 1.0  # Pa: the same mode 1 state at 6 s
    assert np.max(np.abs(again[6000:] - first[6000:])) < 1.0
    assert np.ptp(first[7000:]) < 0.5 * np.ptp(first[5500:6000])  # and mode 2 cancels there (about 0.33)
    assert [m for m in log if "handed over" in m] == ["t = 3 s: mode 2 -> 1: the estimator handed over",
                                                      "t = 6 s: mode 1 -> 2: the estimator handed over"]
