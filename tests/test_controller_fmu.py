"""BrakeController.fmu against the Python reference of the controller and the design code."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from smartbrake.controller.design import design, load_default_design, rpm_to_rad_s
from smartbrake.controller.reference import ControllerReference
from smartbrake.errors import FMUError
from smartbrake.master.closed_loop import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, controller_fmu_slot

MPA = 1e6


@pytest.fixture(scope="module")
def controller_fmu(fmu_build) -> Path:
    return fmu_build("BrakeController")


def test_validates_clean(controller_fmu: Path) -> None:
    assert validate_fmu(str(controller_fmu)) == []
    md = fmpy.read_model_description(str(controller_fmu))
    assert md.coSimulation is not None and md.modelExchange is None
    names = {v.name for v in md.modelVariables}
    assert {*CONTROLLER_INPUTS, *CONTROLLER_OUTPUTS, "mode", "design_speed"} <= names
    assert all(v.name != "time" for v in md.modelVariables)
    assert all(v.type != "Enumeration" for v in md.modelVariables)
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"


def _inputs(n: int, seed: int = 1) -> np.ndarray:
    """Measurements that exercise every branch: steps, noise, saturation at both limits."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    p_ref = np.where(t < 0.2, 0.0, np.where(t < 0.6, 0.8, 0.3))
    p_c = 0.5 * (1 - np.exp(-t / 0.05)) + 0.01 * rng.standard_normal(n)
    p_o = p_c + 0.05 * np.sin(2 * np.pi * 6.7 * t) + 0.01 * rng.standard_normal(n)
    return np.column_stack([p_ref, p_c, p_o])


def _run_fmu(slot, inputs_mpa: np.ndarray, ticks_per_step: int = 1, parameters: dict | None = None) -> np.ndarray:
    step_ns = 1_000_000 * ticks_per_step
    slot.start(0, step_ns, parameters or {})
    rows = []
    try:
        for k, (r, pc, po) in enumerate(inputs_mpa):
            slot.set_inputs([r * MPA, pc * MPA, po * MPA, 0.0, 7.0])
            slot.do_step(k * step_ns, step_ns)
            rows.append(slot.get_outputs().copy())
    finally:
        slot.stop()
    return np.array(rows)


@pytest.mark.parametrize("delay", [False, True])
def test_ticks_equal_the_python_reference(controller_fmu: Path, delay: bool) -> None:
    x = _inputs(1000)
    out = _run_fmu(controller_fmu_slot(controller_fmu), x, parameters={"delay_estimator_input": delay})
    ref = ControllerReference(load_default_design(), delay_estimator_input=delay)
    expected = []
    for r, pc, po in x:
        u_v = ref.tick(r, pc, po)
        expected.append([u_v, ref.x_hat[0], ref.x_hat[1], ref.x_hat[2], ref.w1_filtered, ref.x_hat[3], ref.x_hat[4]])
    expected = np.array(expected)
    scale = np.array([1, MPA, MPA, 1, 1, MPA, MPA])
    # equal but for the rounding of the Pa <-> MPa conversion at the FMU boundary
    np.testing.assert_allclose(out, expected * scale, rtol=1e-9, atol=1e-6)
    # both saturation limits were reached, so the test covers them
    assert out[:, 0].max() == 10.0 and out[:, 0].min() == 7.0


def test_a_step_of_n_ts_runs_n_ticks(controller_fmu: Path) -> None:
    x = _inputs(200)[::5]
    out = _run_fmu(controller_fmu_slot(controller_fmu), x, ticks_per_step=5)
    ref = ControllerReference(load_default_design())
    for k, (r, pc, po) in enumerate(x):
        for _ in range(5):
            u_v = ref.tick(r, pc, po)
        assert out[k, 0] == pytest.approx(u_v, rel=1e-12, abs=1e-12)


def test_a_step_that_is_not_a_multiple_of_ts_is_an_error(controller_fmu: Path) -> None:
    slot = controller_fmu_slot(controller_fmu)
    slot.start(0, 1_500_000, {})
    try:
        with pytest.raises(FMUError, match="not a whole multiple of Ts"):
            slot.do_step(0, 1_500_000)
    finally:
        slot.stop()


@pytest.mark.parametrize("rpm", [200.0, 400.0, 555.0])
def test_design_speed_alone_gives_the_design_at_that_speed(controller_fmu: Path, rpm: float) -> None:
    speed = rpm_to_rad_s(rpm)
    x = _inputs(600, seed=3)
    out = _run_fmu(controller_fmu_slot(controller_fmu), x, parameters={"design_speed": speed})
    def w2_hat(ref: ControllerReference) -> np.ndarray:
        out = []
        for row in x:
            ref.tick(*row)
            out.append(ref.x_hat[3] * MPA)
        return np.array(out)

    expected = w2_hat(ControllerReference(design(design_speed=speed)))
    # the FMU interpolates a 10-rpm grid: equal to the exact design to interpolation accuracy
    tolerance = 1e-5 * np.max(np.abs(expected))
    np.testing.assert_allclose(out[:, 5], expected, rtol=0, atol=tolerance)
    # and far (100 tolerances) from the 0-rpm design, so the parameter did something
    at_zero = w2_hat(ControllerReference(load_default_design()))
    assert np.max(np.abs(out[:, 5] - at_zero)) > 100 * tolerance


def test_explicit_gains_override_design_speed(controller_fmu: Path) -> None:
    d = design(design_speed=rpm_to_rad_s(300.0), estimator_poles=[0.85 + 0.05j, 0.85 - 0.05j, 0.7, 0.6, 0.5])
    params: dict[str, float] = {"design_speed": rpm_to_rad_s(100.0)}
    for name, m in (("Phi", d.Phi), ("Gamma", d.Gamma), ("L_c", d.L_c)):
        for idx, value in np.ndenumerate(m):
            params[f"{name}[{','.join(str(i + 1) for i in idx)}]"] = float(value)
    x = _inputs(400, seed=5)
    out = _run_fmu(controller_fmu_slot(controller_fmu), x, parameters=params)
    ref = ControllerReference(d)
    np.testing.assert_allclose(out[:, 0], [ref.tick(*row) for row in x], rtol=1e-12, atol=1e-12)


def test_open_loop_passes_the_voltage_through_and_estimates(controller_fmu: Path) -> None:
    slot = controller_fmu_slot(controller_fmu)
    slot.start(0, 1_000_000, {"mode": 0})
    try:
        for k in range(300):
            slot.set_inputs([0.0, 0.35 * MPA, 0.35 * MPA, 0.0, 8.0])
            slot.do_step(k * 1_000_000, 1_000_000)
        u_v, p_c_hat, *_ = slot.get_outputs()
        w1_hat = slot.get(["w1_hat"])[0]
    finally:
        slot.stop()
    assert u_v == 8.0
    # steady state at 8 V: the model explains 0.35 MPa with u = 1 V, so w1_hat -> 0
    assert p_c_hat == pytest.approx(0.35 * MPA, rel=1e-3)
    assert abs(w1_hat) < 1e-3


def test_mode_2_starts_with_the_default_schedule(controller_fmu: Path) -> None:
    slot = controller_fmu_slot(controller_fmu)
    slot.start(0, 1_000_000, {"mode": 2})
    try:
        slot.set_inputs([0.7 * MPA, 0.0, 0.0, 20.0, 7.0])
        slot.do_step(0, 1_000_000)
        assert 7.0 <= slot.get_outputs()[0] <= 10.0
        assert slot.get(["w2_omega"])[0] == pytest.approx(20.0)
    finally:
        slot.stop()


def test_mode_2_refuses_a_schedule_that_is_not_increasing(controller_fmu: Path) -> None:
    slot = controller_fmu_slot(controller_fmu)
    with pytest.raises(FMUError, match="sched_omega"):
        slot.start(0, 1_000_000, {"mode": 2, "sched_omega[3]": 0.0})
    slot.stop()
