"""Lock-step HIL: the closed loop over the emulated rig reproduces the plant-FMU closed loop.

Truth: the same closed loop with the plant FMU in the plant slot directly (no CAN). The
rig loop differs only by the DBC quantization of what crosses the bus: the valve
voltage (0.2 mV), the two pressures (25 Pa) and the shaft speed set point (0.01 rad/s,
chosen exactly representable here). A second truth, the plant FMU behind a slot that
quantizes exactly as the DBC does, must agree with the rig loop to rounding.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pytest

from smartbrake.hil.codec import quantize, resolution
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.recorder import Result
from smartbrake.master.slot import ParameterValue, Slot

STEP = 1e-3
DURATION = 0.8
SPEED = 20.94  # rad/s, about 200 rpm; a whole number of 0.01 rad/s quanta
SIGNALS = {
    "p_ref": lambda t: np.where(t >= 0.05, 0.4e6, 0.0) + np.where(t >= 0.45, 0.3e6, 0.0),
    "shaft_speed": lambda t: np.full_like(t, SPEED),
    "u_v_open_loop": lambda t: np.full_like(t, 7.0),
}
K_DC = 3.5e5  # Pa/V, the plant's static valve gain (HydraulicBrake default)
RES_P = resolution("RigFeedback", "CaliperPressure")
RES_U = resolution("ValveCommand", "ValveVoltage")
#: A few quanta: each pressure carries at most half a quantum of error per sample; the
#: controller's answer to it and the valve's answer to the command's own half quantum
#: (k_dc * RES_U / 2 = 35 Pa) stay within a few quanta in a stable loop.
TOL_P = 4 * RES_P + K_DC * RES_U
TOL_U = 4 * RES_U


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


@pytest.fixture(scope="module")
def fmu_loop(fmus: tuple[Path, Path]) -> Result:
    plant, controller = fmus
    return closed_loop(plant_fmu_slot(plant), controller_fmu_slot(controller), STEP).run(DURATION, SIGNALS)


class QuantizedPlant(Slot):
    """The plant FMU seen through the DBC: quantized command, set point and pressures.

    RigStatus values (shaft speed, brake torque) are not compared, so they are passed on.
    """

    def __init__(self, fmu: Path) -> None:
        self.inner: FMUSlot = plant_fmu_slot(fmu)
        super().__init__("plant", self.inner.input_names, self.inner.output_names,
                         self.inner.input_units, self.inner.output_units)
        self._out = np.zeros(len(self.output_names))

    def _start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        self.inner.start(start_ns, step_ns, parameters)
        self._quantize()

    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        self.inner.set_inputs([quantize("ValveCommand", "ValveVoltage", min(max(values[0], 0.0), 10.0)),
                               quantize("RigSetpoint", "ShaftSpeedSetpoint", values[1])])

    def do_step(self, t_ns: int, step_ns: int) -> None:
        self.inner.do_step(t_ns, step_ns)
        self._quantize()

    def _quantize(self) -> None:
        out = self.inner.get_outputs()
        self._out[:] = out
        self._out[0] = quantize("RigFeedback", "CaliperPressure", out[0])
        self._out[1] = quantize("RigFeedback", "OutletPressure", out[1])

    def get_outputs(self) -> np.ndarray:
        return self._out

    def _set_parameters(self, parameters: Mapping[str, ParameterValue]) -> None:
        self.inner.set_parameters(parameters)

    def _stop(self) -> None:
        self.inner.stop()


def rig_loop(fmus: tuple[Path, Path], transport: str, tmp_path: Path) -> tuple[Result, dict]:
    plant, controller = fmus
    opts = RigOptions(transport=transport, lockstep=True, plant_fmu=plant, can_log=tmp_path / "can.blf")
    with open_rig(opts, STEP) as rig:
        assert rig.pacer is None
        result = closed_loop(rig.slot, controller_fmu_slot(controller), STEP).run(
            DURATION, SIGNALS, stream=tmp_path / "run.csv")
        return result, rig.health()


def assert_agrees(rig: Result, fmu: Result) -> None:
    dp_c = np.max(np.abs(rig["plant.p_c"] - fmu["plant.p_c"]))
    dp_o = np.max(np.abs(rig["plant.p_o"] - fmu["plant.p_o"]))
    du = np.max(np.abs(rig["controller.u_v"] - fmu["controller.u_v"]))
    assert dp_c <= TOL_P and dp_o <= TOL_P, (dp_c, dp_o, TOL_P)
    assert du <= TOL_U, (du, TOL_U)
    assert dp_c > 0, "the rig loop is bit-identical to the FMU loop: no quantization crossed the bus?"
    # The comparison is sharp: the same run one period late is far outside the tolerance.
    assert np.max(np.abs(rig["plant.p_c"][1:] - fmu["plant.p_c"][:-1])) > 20 * TOL_P
    # It tracked at all: the comparison is not between two flat lines.
    assert fmu["plant.p_c"][-1] > 0.5e6


def test_virtual_lockstep_reproduces_the_plant_fmu_loop(fmus, fmu_loop: Result, tmp_path: Path) -> None:
    result, health = rig_loop(fmus, "virtual", tmp_path)
    assert_agrees(result, fmu_loop)
    n = round(DURATION / STEP)
    assert health["RigFeedback_valid"] == n + 1  # one answer per command, plus the reset's
    assert health["RigStatus_valid"] == n // 10 + 1
    for key in ("crc_errors", "counter_errors", "repeated", "timeouts", "range_errors", "lost_frames"):
        assert health[key] == 0, key
    assert np.all(np.isnan(result["plant.w2"]))
    # data age: the values after step k answer command k, sent one period before the step's end
    assert result["plant.feedback_age"][0] == 0.0
    np.testing.assert_allclose(result["plant.feedback_age"][1:], STEP, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["plant.loop_delay"][1:], STEP, rtol=0, atol=1e-12)
    # command k went out at its step's start (simulated time): row k + 1 holds it, from the first
    np.testing.assert_allclose(result["plant.command_sent"][1:], STEP * np.arange(n), rtol=0, atol=1e-12)
    assert health["late_frames"] == health["send_errors"] == health["stale_answers"] == 0
    # the measured shaft speed (RigStatus, from the first status after the set point) is the set point
    assert np.all(result["plant.shaft_speed"][1:] == pytest.approx(SPEED, abs=1e-9))


def test_rig_loop_equals_the_quantized_plant_loop_to_rounding(fmus, tmp_path: Path) -> None:
    plant, controller = fmus
    truth = closed_loop(QuantizedPlant(plant), controller_fmu_slot(controller), STEP).run(DURATION, SIGNALS)
    result, _ = rig_loop(fmus, "virtual", tmp_path)
    for column in ("plant.p_c", "plant.p_o", "controller.u_v"):
        np.testing.assert_allclose(result[column], truth[column], rtol=0, atol=1e-6, err_msg=column)


def test_lockstep_is_deterministic(fmus, tmp_path: Path) -> None:
    a, _ = rig_loop(fmus, "virtual", tmp_path / "a")
    b, _ = rig_loop(fmus, "virtual", tmp_path / "b")
    for column in a.columns:
        np.testing.assert_array_equal(a[column], b[column], err_msg=column)


def test_socketcand_lockstep_across_processes(fmus, fmu_loop: Result, tmp_path: Path) -> None:
    result, health = rig_loop(fmus, "socketcand", tmp_path)
    assert_agrees(result, fmu_loop)
    assert health["round_trip_p50"] > 0
    csv = (tmp_path / "run.csv").read_text().splitlines()
    assert len(csv) == round(DURATION / STEP) + 2  # header + every row
