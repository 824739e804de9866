"""The voltage bound of mode 2 (benchmarks/w2_voltage_bound.py) against the FMU itself.

Truths: HydraulicBrake.fmu stepped in open loop (its exact step, another implementation of
the same equations than the LP's matrix exponential and DFT), and the closed-form inverse of
the discrete transfer at the w2 frequency.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.plant_file import loop_plant
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
bound = importlib.import_module("w2_voltage_bound")
w2 = importlib.import_module("w2_cancellation")

#: A corner with the valve's headroom binding: k_pc, k_po, k_dc x 0.7 (mean 9.86 V at 0.7 MPa).
HEADROOM_CORNER = {"k_pc": K_PC * 0.7, "k_po": K_PO * 0.7, "k_dc": K_DC * 0.7}
#: The goal table's operating pressure (MPa) and metric: the last 1 s of 6 s.
METRIC = (w2.P_REF, w2.ADAPTIVE_DURATION, w2.WINDOW)


def test_the_periodic_model_is_the_fmu_response_to_a_random_voltage(fmu_dir: Path) -> None:
    # a corner with a constant input disturbance w1: every term of the model, at 400 rpm
    params = {**HEADROOM_CORNER, "k_dc": K_DC * 1.3, "w1": 0.3}
    model = bound.periodic_model(loop_plant(params), 400.0, params["w1"])
    # a random staircase (10-ms steps) within the valve's 7-10 V with w1
    u = np.repeat(np.random.default_rng(7).uniform(0.1, 2.6, model.n // 10), 10)
    _, p = bound.run_periodic(fmu_dir, params, model, u)
    expected = model.response(u)
    np.testing.assert_allclose(p, expected, rtol=0, atol=1e-9)  # MPa
    # both terms act: w2's response and the random input's (MPa)
    assert np.ptp(model.p_w) > 0.1 and np.ptp(expected - model.p_w) > 0.05
    # one sample off (the command's dead-time lead wrong by a tick) misses by far more
    assert np.abs(p - np.roll(expected, 1)).max() > 1e-3


def test_without_limits_the_bound_is_zero_with_the_analytic_inverse(fmu_dir: Path) -> None:
    model = bound.periodic_model(loop_plant({}), 400.0)
    free = bound.lp_bound(model, None, *METRIC)
    inverse = bound.analytic_inverse(model)
    assert free.pp < 1e-3  # Pa
    np.testing.assert_allclose(free.u, inverse, rtol=0, atol=1e-6)  # V
    # the inverse is a mean and a sinusoid at the w2 frequency, and it cancels w2 on the FMU
    spectrum = np.abs(np.fft.fft(inverse))
    assert np.all(spectrum[2:-1] < 1e-9 * spectrum[1])
    pp, p = bound.run_periodic(fmu_dir, {}, model, inverse)
    assert pp < 1.0  # Pa, of w2's 0.3 MPa p-p
    np.testing.assert_allclose(p, w2.P_REF, rtol=0, atol=1e-9)


def test_at_the_headroom_corner_the_fmu_gives_the_lp_bound(fmu_dir: Path) -> None:
    model = bound.periodic_model(loop_plant(HEADROOM_CORNER), 400.0)
    u_range = bound.valve_range(HEADROOM_CORNER)
    limited = bound.lp_bound(model, u_range, *METRIC)
    pp, p = bound.run_periodic(fmu_dir, HEADROOM_CORNER, model, limited.u)
    assert abs(pp - limited.pp) < 1.0  # Pa
    assert abs(np.mean(p) - w2.P_REF) < 1e-9  # MPa: the mean is held
    # the valve's top binds (exact cancellation needs 10.95 V there) and the bound is far from 0
    assert limited.u.max() > u_range[1] - 1e-9
    assert bound.analytic_inverse(model).max() > u_range[1]
    assert limited.pp > 0.5 * w2.W2_AMPLITUDE
    # a feasible voltage the LP could have chosen, the shrunk sine, is no better than the bound
    inverse = bound.analytic_inverse(model)
    mean = inverse.mean()
    shrunk = mean + (inverse - mean) * (u_range[1] - mean) / (inverse.max() - mean)
    assert bound.run_periodic(fmu_dir, HEADROOM_CORNER, model, shrunk)[0] >= limited.pp - 1.0


def harmonic_solution(parameters: dict[str, float], rpm: float, p_ref: float) -> tuple[float, float]:
    """u_v (V) of the continuous plant's steady state with p_c held at ``p_ref`` (MPa) under w2, by
    hand: dp_c/dt = 0 makes p_o = p_c - w2; p_o's equation gives the valve pressure v, the valve's
    the input u. Phasors: P_o = -W, V = P_o (j w + k_po + k_pc) / k_po,
    U = V (w_v^2 - w^2 + 2 j zeta w_v w) / (w_v^2 k_dc) (the first-order valve: U = V / k_dc)."""
    k_pc, k_po, k_dc = parameters["k_pc"], parameters["k_po"], parameters["k_dc"] / 1e6
    w = rpm * 2 * np.pi / 60
    V = -0.15 * (1j * w + k_po + k_pc) / k_po
    if parameters.get("valve_order") == 2:
        w_v, zeta = parameters["valve_omega"], (parameters["valve_zeta"] + parameters["valve_zeta_fall"]) / 2
        U = V * (w_v**2 - w**2 + 2j * zeta * w_v * w) / (w_v**2 * k_dc)
    else:
        U = V / k_dc
    mean = 7.0 + p_ref / k_dc
    return mean - abs(U), mean + abs(U)


@pytest.mark.parametrize("seed", [2, 7])
def test_the_needed_voltage_is_the_plants_harmonic_solution(seed: int) -> None:
    truth = hidden_plant(seed)  # a second-order valve with rising and falling damping
    for parameters, rpm, p_ref in ((truth, 400.0, 0.7), (HEADROOM_CORNER, 200.0, 0.6), ({}, 400.0, 0.5)):
        p = {"k_pc": K_PC, "k_po": K_PO, "k_dc": K_DC, **parameters}
        needed = bound.needed_voltage(parameters, rpm, p_ref)
        low, high = harmonic_solution(p, rpm, p_ref)
        # the design's ZOH at 1 ms against the continuous solution: within 1e-4 of the swing (~1 V)
        assert needed.low == pytest.approx(low, abs=2e-4) and needed.high == pytest.approx(high, abs=2e-4)
        assert needed.acting == (7.0, 10.0)


def test_reachable_is_exact_cancellation_within_the_acting_range() -> None:
    # the paper's plant at 0.7 MPa: 9.0 V +- 0.98 V fits
    assert bound.needed_voltage({}, 400.0, 0.7).label == "reachable"
    # the k_dc x 0.7 corner: its mean 9.86 V leaves no room for the swing at the top (10.95 V)
    top = bound.needed_voltage(HEADROOM_CORNER, 400.0, 0.7)
    assert top.label == "voltage-limited" and top.high > 10.0 > top.low > 7.0
    # at 0.1 MPa the swing dips below u_zero, where the valve does nothing
    bottom = bound.needed_voltage({}, 400.0, 0.1)
    assert bottom.label == "voltage-limited" and bottom.low < 7.0 < bottom.high < 10.0
    # a u_zero of 7.5 V moves the mean and the acting range up: the top no longer holds the swing
    shifted = bound.needed_voltage({"u_zero": 7.5}, 400.0, 0.7)
    assert shifted.acting == (7.5, 10.0) and shifted.label == "voltage-limited" and shifted.low > 7.5


def test_the_voltage_floor_of_a_second_order_valve_is_what_the_fmu_gives(fmu_dir: Path) -> None:
    # hidden plant 15 needs 11.0 V on its mean linearisation; made symmetric (its mean damping and
    # dead time both ways, the latter whole ticks: the voltage samples' lead) the FMU is that linear
    # model, so the LP's voltage must give its figure
    truth = hidden_plant(15)
    zeta, dead = (truth["valve_zeta"] + truth["valve_zeta_fall"]) / 2, round((truth["dead_time"] + truth["dead_time_fall"]) / 2, 3)
    symmetric = {**truth, "valve_zeta": zeta, "valve_zeta_fall": zeta, "dead_time": dead, "dead_time_fall": dead,
                 "dead_time_asymmetric": False}
    floor = bound.voltage_floor(truth, 400.0, *METRIC)
    assert floor == bound.voltage_floor(symmetric, 400.0, *METRIC) > 1e3  # Pa: the limit costs something
    model = bound.periodic_model(loop_plant(symmetric), 400.0)
    limited = bound.lp_bound(model, bound.valve_range(symmetric), *METRIC)
    assert limited.pp == floor
    pp, p = bound.run_periodic(fmu_dir, symmetric, model, limited.u)
    assert abs(pp - floor) < 1.0 and abs(np.mean(p) - 0.7) < 1e-9  # Pa, MPa
    assert bound.voltage_floor(hidden_plant(7), 400.0, *METRIC) == 0.0  # exact cancellation fits


def at(p_ref: float, lp: float, mode2: float, mean: float | None = None, at_mean: float | None = None):
    """A k_dc x 0.7 corner's figures at one pressure (Pa; mode 1 300 kPa), without a run."""
    (corner, *_) = bound.limited_corners()
    needed = bound.Needed(8.0, 9.9 if lp == 0 else 10.4, (7.0, 10.0))
    return bound.AtPressure(corner, p_ref, needed, 300e3, lp, mode2, (mean or p_ref) * 1e6, at_mean or lp)


def test_the_restated_goals_table() -> None:
    corners = bound.limited_corners()
    assert len(corners) == 8 and all(c.plant["k_dc"] == K_DC * 0.7 for c in corners)
    assert {c.rpm for c in corners} == {200.0, 400.0}
    rows = [at(0.4, 0.0, 9e3), at(0.5, 30e3, 66e3), at(0.6, 90e3, 120e3, mean=0.58), at(0.7, 200e3, 250e3, 0.66, 150e3)]
    # within the goal where the bound allows it; a pass needs the mean p_c held (2 %)
    assert [r.verdict() for r in rows] == ["pass", "FAIL", "out of reach: the bound is 0.300", "out of reach: the bound is 0.667"]
    assert at(0.5, 30e3, 50e3, mean=0.485).verdict() == "FAIL, mean p_c 0.485 MPa"
    assert at(0.5, 30e3, 50e3, mean=0.491).verdict() == "pass"
    text = bound.restated(rows)
    assert "where the bound allows <= 0.2: mode 2 passes 1/2, worst 0.220" in text
    assert "at 0.7 MPa mode 2 is 1.25-1.25 x the bound (1 rows), 1.67-1.67 x the bound at its own mean p_c" in text
    (row,) = [line for line in text.splitlines() if "0.70MPa" in line]
    assert "voltage-limited" in row and "0.667" in row and "1.25" in row and "0.660MPa" in row and "1.67" in row


def test_bad_arguments_exit_2_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, message in ((["--pressures", "x"], "--pressures"), (["--pressures", "-1 MPa"], "must be > 0"),
                          (["--fmu-dir", str(tmp_path)], f"no HydraulicBrake.fmu or BrakeController.fmu in {tmp_path}")):
        assert bound.main(argv) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1 and err.startswith("w2_voltage_bound.py: ") and message in err
