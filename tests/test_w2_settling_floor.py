"""``benchmarks/w2_settling_floor.py``: a mode-1 run less its steady 1x and 2x, on a synthetic run whose
parts are known (a start transient, the w2 harmonics at 1x and 2x, nothing else)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import w2_cancellation as bench
import w2_settling_floor as floor

from smartbrake.controller.design import RPM_TO_RAD_S

OMEGA = 400 * RPM_TO_RAD_S


def test_what_is_left_of_a_run_without_its_harmonics_settles_as_the_transient_alone() -> None:
    # the start's transient alone (a mean level that settles) is the truth: the run with 150 and 20
    # kPa of 1x and 2x on top settles, less its fitted harmonics, as the transient does on its own,
    # against the same floor (the run's residual times CONVERGENCE_FLOOR: the transient ends below it)
    t = np.round(np.arange(0.0, 6.0 + 5e-4, 1e-3), 9)
    transient = 0.7e6 - 300e3 * np.exp(-t / 0.4)
    run = transient + 150e3 * np.cos(OMEGA * t + 0.4) + 20e3 * np.sin(2 * OMEGA * t - 1.0)
    settle, final, mode1 = floor.floor_settling(t, run, OMEGA, 3.0, bench.CONVERGENCE_FLOOR)
    truth, _ = bench.settling_time(t, transient, 0.0, bench.CONVERGENCE_FLOOR * bench.final_residual(t, run))
    assert mode1 == pytest.approx(bench.final_residual(t, run)) and mode1 > 300e3
    assert settle == pytest.approx(truth, abs=1e-9) and 0.2 < truth < 2.0  # (measured 0.35 s)
    assert final < 1e3  # the harmonics removed to the fit's rounding; the transient gone by 5 s
