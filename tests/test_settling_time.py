"""Issue 15's convergence time (``benchmarks/w2_cancellation.settling_time``: the goal table's, and
``rig_to_design.py``'s table 1's): the time after a change from which the residual p_c peak to
peak, in sliding windows, stays within 2x its final value, on synthetic signals whose answer is
known from where their large part ends."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from w2_cancellation import SETTLING_STEP, SETTLING_WINDOW, settling_time

DT = 1e-3
#: The final oscillation: a 5-Hz cosine (its peaks on the 1-ms grid, no slope over the last 1 s), 10 kPa amplitude, about 0.7 MPa.
F, A, MEAN = 5.0, 10e3, 0.7e6


def signal(duration: float, large: list[tuple[float, float]], amplitude: float = A,
           large_amplitude: float = 20 * A) -> tuple[np.ndarray, np.ndarray]:
    """The final sine of ``amplitude``, with a residual of +-``large_amplitude`` from tick to tick
    over each of ``large``'s ``[start, end)`` (s)."""
    t = np.round(np.arange(0.0, duration + DT / 2, DT), 9)
    p = MEAN + amplitude * np.cos(2 * np.pi * F * t)  # even about every window's middle: no tilt
    for start, end in large:
        m = (t >= start - 1e-9) & (t < end - 1e-9)
        p[m] = MEAN + large_amplitude * np.where(np.arange(m.sum()) % 2, 1.0, -1.0)
    return t, p


def last_window_holding(t_large_end: float, t_change: float) -> float:
    """The end of the last sliding window that still holds a sample before ``t_large_end``: windows
    of SETTLING_WINDOW end at t_change + SETTLING_WINDOW + k SETTLING_STEP."""
    k = np.floor((t_large_end - DT - t_change) / SETTLING_STEP + 1e-9)
    return t_change + SETTLING_WINDOW + k * SETTLING_STEP


def test_the_residual_settles_when_the_last_window_with_the_large_part_ends() -> None:
    t, p = signal(6.0, [(0.0, 1.52)])
    settle, final = settling_time(t, p, 0.5, floor=0.0)
    assert final == pytest.approx(2 * A, rel=1e-3)  # the last 1 s's p-p (linear detrend over 5 periods)
    # the window [1.5, 1.8] still holds 1.5-1.519 s: the last bad one ends at 1.8, 1.3 s after the change at 0.5
    assert last_window_holding(1.52, 0.5) == pytest.approx(1.8)
    assert settle == pytest.approx(1.3)
    # the same from a change at 0 (the rig scenario's start): the window [1.5, 1.8] ends 1.8 s after it
    assert settling_time(t, p, 0.0, floor=0.0)[0] == pytest.approx(1.8)


def test_a_residual_that_leaves_the_bound_again_settles_after_its_last_excursion() -> None:
    t, p = signal(6.0, [(0.0, 0.6), (2.4, 2.45)])  # settled at 0.9 s, then a burst at 2.4 s
    assert settling_time(t, p, 0.0, floor=0.0)[0] == pytest.approx(2.7)  # the window [2.4, 2.7]


def test_a_residual_that_grows_to_the_end_counts_as_settled_at_once() -> None:
    # its final value is its largest, so every window is within 2x it: the time alone does not see a
    # growth, which is why a verdict also compares the final value with mode 1's (rig_to_design.Convergence)
    t, p = signal(6.0, [(5.9, 6.0)])
    settle, final = settling_time(t, p, 0.0, floor=0.0)
    assert settle == 0.0 and final == pytest.approx(40 * A, rel=1e-3)


def test_twice_the_final_value_is_the_bound_and_a_final_value_below_the_floor_counts_as_the_floor() -> None:
    # the final p-p is 2 A, the bound 4 A: a large part of p-p 5 A is outside it, one of 3 A inside
    for large, expected in ((2.5 * A, 1.8), (1.5 * A, 0.0)):
        t, p = signal(6.0, [(0.0, 1.52)], large_amplitude=large)
        assert settling_time(t, p, 0.0, floor=0.0)[0] == pytest.approx(expected)
    # a final value of nearly nothing (2 Pa p-p): every window before 1.52 s is outside 2x it, but
    # within 2x a floor of 2 A when its p-p is 3 A, and outside when 5 A
    for large, expected in ((2.5 * A, 1.8), (1.5 * A, 0.0)):
        t, p = signal(6.0, [(0.0, 1.52)], amplitude=1.0, large_amplitude=large)
        assert settling_time(t, p, 0.0, floor=0.0)[0] == pytest.approx(1.8)
        settle, final = settling_time(t, p, 0.0, floor=2 * A)
        assert final == pytest.approx(2.0, rel=1e-3) and settle == pytest.approx(expected)
