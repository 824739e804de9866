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

from smartbrake.controller.plant_file import loop_plant
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
bound = importlib.import_module("w2_voltage_bound")
w2 = importlib.import_module("w2_cancellation")

#: A corner with the valve's headroom binding: k_pc, k_po, k_dc x 0.7 (mean 9.86 V at 0.7 MPa).
HEADROOM_CORNER = {"k_pc": K_PC * 0.7, "k_po": K_PO * 0.7, "k_dc": K_DC * 0.7}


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
    free = bound.lp_bound(model, None)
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
    limited = bound.lp_bound(model, u_range)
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
