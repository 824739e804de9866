"""A tunable change of the controller's mode in a running loop (any importer may set ``mode``
between steps): the estimator is handed over, so a loop resting at its equilibrium stays there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

MPA = 1e6
TS = 1e-3
RPM_400 = 400.0 * np.pi / 30.0


def _slave(path: Path, name: str) -> tuple[FMU2Slave, dict[str, int]]:
    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), instanceName=name,
                  modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate(loggingOn=True)
    return s, {v.name: v.valueReference for v in md.modelVariables}


def _loop(fmu_build, switches: dict[int, int], n: int, w2_amplitude: float) -> np.ndarray:
    """p_c (Pa) of the closed loop at 0.7 MPa and 400 rpm, lock-step at Ts, ``mode`` set to
    ``switches[k]`` before step k."""
    ctrl, cv = _slave(fmu_build("BrakeController"), "controller")
    plant, pv = _slave(fmu_build("HydraulicBrake"), "plant")
    try:
        for s in (ctrl, plant):
            s.setupExperiment(startTime=0.0)
        plant.setReal([pv["w2_amplitude"]], [w2_amplitude])
        ctrl.setInteger([cv["mode"]], [switches.get(0, 1)])
        for s in (ctrl, plant):
            s.enterInitializationMode()
            s.exitInitializationMode()
        p_c = np.zeros(n)
        for k in range(n):
            if k in switches and k > 0:
                ctrl.setInteger([cv["mode"]], [switches[k]])
            y = plant.getReal([pv["p_c"], pv["p_o"]])
            ctrl.setReal([cv["p_ref"], cv["p_c"], cv["p_o"], cv["shaft_speed"]],
                         [0.7 * MPA if k >= 200 else 0.0, y[0], y[1], RPM_400])
            ctrl.doStep(k * TS, TS)
            plant.setReal([pv["u_v"], pv["shaft_speed"]], [ctrl.getReal([cv["u_v"]])[0], RPM_400])
            plant.doStep(k * TS, TS)
            p_c[k] = y[0]
    finally:
        for s in (ctrl, plant):
            s.terminate()
            s.freeInstance()
    return p_c


def test_a_mode_change_at_rest_leaves_the_loop_at_rest(fmu_build) -> None:
    # mode 1 at rest at 0.7 MPa with no w2, then mode 2 at 2 s and mode 1 again at 3.5 s: nothing to cancel,
    # nothing to correct, so p_c stays at the reference. Before the hand-over, mode 2 took mode 1's history
    # of whole inputs for the history of its cancelling part, and fed its estimator twice the input for a
    # dead time: p_c 0.682..0.733 MPa after the change
    p_c = _loop(fmu_build, {0: 1, 2000: 2, 3500: 1}, 4500, 0.0)
    assert np.max(np.abs(p_c[1900:] - 0.7 * MPA)) < 50.0  # Pa
