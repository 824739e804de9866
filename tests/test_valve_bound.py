"""The valve's bound (``smartbrake.scenarios.valve_bound``) and the goal table's second verdict beside it
(``benchmarks/w2_cancellation.py --adaptive``).

Truths: the paper's plant's phasor in closed form, where the only voltage in range is known (the mean
held at the valve's top leaves no swing), and the regulator equations on the case's plant as the goal
table states it (``w2_cancellation.valve_peak``), where exact cancellation fits in the range.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO, U_V_MAX, U_ZERO
from smartbrake.scenarios import metrics
from smartbrake.scenarios.valve_bound import TS, voltage_floor

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from w2_cancellation import (BOUND_MARGIN, P_REF, W2_AMPLITUDE, WINDOW, adaptive_cases, bound_verdict, case_voltage,
                             valve_peak)


@pytest.mark.parametrize(("rpm", "duration"), [(200.0, 6.0), (400.0, 4.0)])
def test_at_the_valves_top_the_bound_is_w2s_own_response_in_closed_form(rpm: float, duration: float) -> None:
    # p_ref = k_dc (u_v_max - u_zero): a mean at the valve's top, so the only voltage in range is the
    # top itself, constant, and the residual is w2's own through the plant (dp_c/dt = k_pc (p_o + w2 -
    # p_c), dp_o/dt = k_po (k_dc u - p_o) + k_pc (p_c - p_o)): the phasor P_c / W below, sampled
    # every tick over the metric's window (the last 1 s, linear detrend)
    top = K_DC / 1e6 * (U_V_MAX - U_ZERO)
    s = 1j * rpm * 2 * math.pi / 60
    P_c = K_PC * W2_AMPLITUDE * (s + K_PO + K_PC) / ((s + K_PC) * (s + K_PO + K_PC) - K_PC**2)
    t = np.arange(round(duration / TS) + 1) * TS
    m = metrics.window_mask(t, t[-1] - WINDOW, t[-1])
    truth = metrics.peak_to_peak(t[m], np.imag(P_c * np.exp(s * t[m])))
    assert voltage_floor({}, rpm, top, duration, WINDOW) == pytest.approx(truth, rel=1e-9)
    assert truth > 0.7 * W2_AMPLITUDE  # no controller cancels anything there


def test_the_goal_tables_bound_is_zero_where_exact_cancellation_fits() -> None:
    cases = adaptive_cases()
    fits = [c for c in cases if valve_peak(c) <= U_V_MAX]
    assert len(fits) == len(cases) - 8  # all but the k_dc x 0.7 corners at both speeds
    assert all(case_voltage(c).floor == 0.0 for c in fits)
    # one that does not (10.95 V at 400 rpm): the bound is far from 0, below mode 1's ~0.3 MPa
    (corner,) = [c for c in cases if c.rpm == 400.0 and c.plant.get("k_dc") == K_DC * 0.7
                 and c.plant["k_pc"] == K_PC * 0.7 and c.plant["k_po"] == K_PO * 0.7]
    assert valve_peak(corner) > U_V_MAX and 100e3 < case_voltage(corner).floor < 2 * W2_AMPLITUDE


def test_the_second_verdict_is_within_005_of_the_bound_with_the_mean_held() -> None:
    held = P_REF * 1e6
    assert BOUND_MARGIN == 0.05
    assert bound_verdict(0.63, 0.58, held) == "pass" and bound_verdict(0.64, 0.58, held) == "FAIL"  # <= 0.05 over
    assert bound_verdict(0.05, 0.0, held) == "pass" and bound_verdict(0.06, 0.0, held) == "FAIL"  # reachable: ~0
    assert bound_verdict(0.5, 0.58, 0.97 * held) == "FAIL, mean"  # below the bound around the wrong pressure
    assert bound_verdict(0.5, 0.58, 0.99 * held) == "pass"  # within the table's 2 %
    assert bound_verdict(0.1, math.nan, held) == "no bound"
